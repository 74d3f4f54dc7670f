/*
 * minimal_obs.c - TEST PLUGIN, not for users.
 *
 * libminimal_obs.so: a pass-through observer (x = y) for the double
 * integrator (nx = 2, nu = 1, ny = 2, np = 1, no observer parameters) that
 * implements only the functions the cycle requires:
 *     createObserver, freeObserver, initObsContext, freeObsContext,
 *     getObsModelParameterCount, getObsModelStateCount,
 *     getObsModelInputCount, getObsModelOutputCount,
 *     getObsParameterCount, makeObsStep.
 * Every optional function is absent: getObsModelStateType, the five name
 * functions, getObsStepDetails, cloneObsContext, setObsParameter,
 * setObsModelParameter and setObsModelParameterUncertainty. A run with it
 * must work, with default names and the optional calls skipped.
 *
 * The code is the shared pass-through observer in pass_obs.h.
 */
#define DI_TEST_MINIMAL

#include "pass_obs.h"
