/* GENERATED trajectory tables (PLACEHOLDER until bench/trajectory/ writes the real
 * ones; firmware/brachiator/gen/make_placeholder.py). Format: traj.h. */
#ifndef BRA_TRAJ_TABLES_H
#define BRA_TRAJ_TABLES_H

#include "traj.h"

extern const bra_traj_t bra_traj_damper;

#endif /* BRA_TRAJ_TABLES_H */
