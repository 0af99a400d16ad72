/* FMI-version-neutral instance logic shared by fmi3_glue.c and fmi2_glue.c: the instance state
 * machine, value access by value reference with the bounds of variables.py, error reporting. */
#ifndef PLANT_INSTANCE_H
#define PLANT_INSTANCE_H

#include <stdbool.h>
#include <stddef.h>

#include "model.h"

typedef enum { ST_OK = 0, ST_WARNING = 1, ST_ERROR = 3 } InstStatus;
typedef enum { IS_INSTANTIATED, IS_INITIALIZATION, IS_STEP, IS_TERMINATED } InstPhase;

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
/* In the error state: logs why `fn` is refused and returns true. */
bool inst_refuse_if_failed(PlantInstance *inst, const char *fn);
void inst_set_debug_logging(PlantInstance *inst, bool on, size_t n, const char *const cats[]);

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
