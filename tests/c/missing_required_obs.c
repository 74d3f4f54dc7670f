/*
 * missing_required_obs.c - TEST PLUGIN, not for users.
 *
 * libmissing_required_obs.so: a pass-through observer for the double
 * integrator (nx = 2, nu = 1, ny = 2, np = 1, no observer parameters) that
 * implements every function of the Observer interface except the required
 * makeObsStep. Loading it as an observer must fail and name that symbol.
 *
 * The code is the shared pass-through observer in pass_obs.h.
 */
#define DI_TEST_OMIT_MAKEOBSSTEP

#include "pass_obs.h"
