/* FMI-version-neutral instance logic shared by fmi3_glue.c and fmi2_glue.c: the instance state
 * machine, value access by value reference with the bounds of variables.py, error reporting. */
#ifndef PLANT_INSTANCE_H
#define PLANT_INSTANCE_H

#include <stdbool.h>
#include <stddef.h>

#include "model.h"

typedef enum { INST_OK = 0, INST_WARNING = 1, INST_ERROR = 3 } InstStatus;
/* The instance's FMI phase; one bit each, so that a set of phases is a mask. */
typedef enum {
    INST_INSTANTIATED = 1 << 0,
    INST_INITIALIZATION = 1 << 1,
    INST_STEP = 1 << 2,
    INST_TERMINATED = 1 << 3
} InstPhase;
#define INST_ANY_PHASE (INST_INSTANTIATED | INST_INITIALIZATION | INST_STEP | INST_TERMINATED)

/* Every call the glue makes, for the one table of where each is allowed (instance.c, INST_CALLS,
 * after the state machines of FMI 3.0 §4.3 / FMI 2.0 §4.2.4). */
typedef enum {
    INST_CALL_SETUP_EXPERIMENT,
    INST_CALL_ENTER_INITIALIZATION,
    INST_CALL_EXIT_INITIALIZATION,
    INST_CALL_DO_STEP,
    INST_CALL_TERMINATE,
    INST_CALL_RESET,
    INST_CALL_SET_PARAMETER,
    INST_CALL_SET_INPUT,
    INST_CALL_GET_VALUE,
    INST_CALL_GET_STATE,
    INST_CALL_SET_STATE,
    INST_CALL_SERIALIZE_STATE,
    INST_CALL_DESERIALIZE_STATE,
    INST_CALL_COUNT
} InstCall;

struct PlantInstance;
/* Forwards a finished message to the importer's logger (status, category, text). */
typedef void (*InstLogFn)(struct PlantInstance *inst, InstStatus status, const char *category,
                          const char *message);

typedef struct PlantInstance {
    Plant plant;
    InstPhase phase;
    bool logging_on;
    bool log_events;        /* category logEvents enabled */
    bool init_dirty;        /* parameters changed since the initial state was computed */
    bool outputs_dirty;     /* inputs changed since the outputs were computed */
    bool duty_warned;
    bool failed;            /* an fmiXXX call returned an error: only reset/free/terminate, getters
                             * (values for debugging) and setting a saved FMU state are allowed */
    char failure[200];      /* the first error since instantiation/reset/set state */
    InstLogFn log;
    void *env;              /* the importer's environment pointer */
    const void *callbacks;  /* FMI 2.0: the importer's callback struct */
    char name[128];
} PlantInstance;

void inst_init(PlantInstance *inst, const char *name, bool logging_on, InstLogFn log, void *env);
void inst_error(PlantInstance *inst, const char *fmt, ...);
/* Is `call` allowed in the present phase (and in the error state)? If not, logs why (naming
 * `subject`, e.g. the variable, when not NULL) and returns false. */
bool inst_allowed(PlantInstance *inst, InstCall call, const char *subject);
void inst_set_debug_logging(PlantInstance *inst, bool on, size_t n, const char *const cats[]);

/* A Float64 value within the variable's accepted range (variables.py); NaN/Inf never are. */
bool inst_value_in_bounds(const PlantVarInfo *vi, double x);
/* "must be in (0, 1]" and the like, for messages. */
void inst_describe_bounds(const PlantVarInfo *vi, char *buf, size_t n);

InstStatus inst_set_float64(PlantInstance *inst, const unsigned vr[], size_t n, const double x[]);
InstStatus inst_get_float64(PlantInstance *inst, const unsigned vr[], size_t n, double x[]);
InstStatus inst_set_boolean(PlantInstance *inst, const unsigned vr[], size_t n, const bool x[]);
InstStatus inst_get_boolean(PlantInstance *inst, const unsigned vr[], size_t n, bool x[]);
/* Refuses any value reference: for the types the plant has no variables of. */
InstStatus inst_no_such_type(PlantInstance *inst, const unsigned vr[], size_t n, const char *type);

/* FMU state: a snapshot of values, physics state and phase (heap; never taken in doStep). */
InstStatus inst_get_state(PlantInstance *inst, void **state);   /* *state NULL: allocate */
InstStatus inst_set_state(PlantInstance *inst, const void *state);
void inst_free_state(void **state);
size_t inst_serialized_size(void);
InstStatus inst_serialize_state(PlantInstance *inst, const void *state, unsigned char *buf,
                                size_t size);
InstStatus inst_deserialize_state(PlantInstance *inst, const unsigned char *buf, size_t size,
                                  void **state);

InstStatus inst_enter_initialization(PlantInstance *inst, double start_time);
InstStatus inst_exit_initialization(PlantInstance *inst);
InstStatus inst_do_step(PlantInstance *inst, double t, double h);
InstStatus inst_terminate(PlantInstance *inst);
InstStatus inst_reset(PlantInstance *inst);

#endif
