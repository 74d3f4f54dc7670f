/*
 * badcount_obs.c - TEST PLUGIN, not for users.
 *
 * libbadcount_obs.so: like the double-integrator pass-through observer
 * (nu = 1, ny = 2, np = 1, no observer parameters) but it reports 3 states
 * instead of 2. Setup must refuse it against the DI optimizer and model
 * (2 states), naming both plugins and both numbers.
 *
 * The code is the shared pass-through observer in pass_obs.h.
 */
#define DI_TEST_OBS_STATES 3

#include "pass_obs.h"
