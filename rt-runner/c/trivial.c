/*
 * Trivial plugins for the benchmarks and the built-in no-op plugins of
 * `rt-runner bench` (compiled by rt-runner/build.rs): one library that implements all four
 * EMBOCON interfaces with a few arithmetic operations each, so that the benchmark
 * measures the supervisor and its logging, not the plugins. The plant is a
 * sawtooth that never decays (no subnormal numbers), and the values have up to
 * five decimals so that the trace formatting does real work.
 *
 * Model: 2 states, 1 input, 2 outputs, 1 parameter. Optimizer and observer have
 * no intrinsic parameters. Handles are NULL (valid in this ABI).
 *
 * SPDX-License-Identifier: MIT
 */
#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"
#include "EMBOCON_ObserverInterface.h"
#include "EMBOCON_OptimizerInterface.h"
#include "EMBOCON_SimulationApplicationInterface.h"

#include <string.h>

static unsigned long tick;

static int name(const char *s, char buf[], size_t maxlen, size_t *reqlen)
{
    size_t n = strlen(s);
    if (reqlen)
        *reqlen = n + 1;
    if (maxlen > 0) {
        size_t k = n < maxlen - 1 ? n : maxlen - 1;
        memcpy(buf, s, k);
        buf[k] = 0;
    }
    return 0;
}

/* Model */
emb_model createModel() { return NULL; }
void freeModel(emb_model m) { (void)m; }
emb_size_type getParameterCount(emb_model m) { (void)m; return 1; }
emb_size_type getStateCount(emb_model m) { (void)m; return 2; }
emb_size_type getInputCount(emb_model m) { (void)m; return 1; }
emb_size_type getOutputCount(emb_model m) { (void)m; return 2; }
int getStateType(emb_model m, int a[]) { (void)m; a[0] = a[1] = 0; return 0; }
int setParameter(emb_model m, const double p[]) { (void)m; (void)p; return 0; }
int getInitialInputs(emb_model m, double u0[]) { (void)m; u0[0] = 0.0; return 0; }
int getInitialState(emb_model m, const double u[], const double y[], double x0[])
{ (void)m; (void)u; (void)y; x0[0] = 0.5; x0[1] = -0.25; return 0; }
int getDerivatives(emb_model m, const double x[], const double u[], double d[], double *obj)
{ (void)m; d[0] = x[1]; d[1] = u[0]; *obj = x[0] * x[0]; return 0; }
int getParameterName(emb_model m, int i, char b[], size_t n, size_t *r) { (void)m; return i == 0 ? name("gain", b, n, r) : 1; }
int getStateName(emb_model m, int i, char b[], size_t n, size_t *r) { (void)m; return i < 2 ? name(i ? "rate" : "level", b, n, r) : 1; }
int getInputName(emb_model m, int i, char b[], size_t n, size_t *r) { (void)m; return i == 0 ? name("valve", b, n, r) : 1; }
int getOutputName(emb_model m, int i, char b[], size_t n, size_t *r) { (void)m; return i < 2 ? name(i ? "rate_meas" : "level_meas", b, n, r) : 1; }

/* Optimizer */
emb_optimizer createOptimizer(emb_model m) { (void)m; return NULL; }
void freeOptimizer(emb_optimizer o) { (void)o; }
emb_opt_context initOptContext(emb_optimizer o) { (void)o; return NULL; }
emb_opt_context cloneOptContext(emb_optimizer o, emb_opt_context c) { (void)o; return c; }
void freeOptContext(emb_optimizer o, emb_opt_context c) { (void)o; (void)c; }
emb_size_type getOptModelParameterCount(emb_optimizer o) { (void)o; return 1; }
emb_size_type getOptModelStateCount(emb_optimizer o) { (void)o; return 2; }
emb_size_type getOptModelInputCount(emb_optimizer o) { (void)o; return 1; }
emb_size_type getOptModelOutputCount(emb_optimizer o) { (void)o; return 2; }
int getOptModelStateType(emb_optimizer o, int a[]) { (void)o; a[0] = a[1] = 0; return 0; }
int setOptModelParameter(emb_optimizer o, emb_opt_context c, const double p[], const int f[]) { (void)o; (void)c; (void)p; (void)f; return 0; }
int setOptModelParameterUncertainty(emb_optimizer o, const int t[], const double l[], const double u[], const double c[]) { (void)o; (void)t; (void)l; (void)u; (void)c; return 0; }
emb_size_type getOptParameterCount(emb_optimizer o) { (void)o; return 0; }
int setOptParameter(emb_optimizer o, emb_opt_context c, const double p[]) { (void)o; (void)c; (void)p; return 0; }
int makeOptStep(emb_optimizer o, emb_opt_context c, const double x[], const double up[], double u[])
{ (void)o; (void)c; u[0] = -0.8 * x[0] - 0.1 * x[1] + 0.05 * up[0]; return 0; }
int getOptStepDetails(emb_optimizer o, emb_opt_context c, emb_size_type h, emb_size_type *a, double up[], double yp[], double xp[])
{ (void)o; (void)c; (void)h; (void)up; (void)yp; (void)xp; if (a) *a = 0; return 1; }
int getOptModelParameterName(emb_optimizer o, int i, char b[], size_t n, size_t *r) { return getParameterName(o, i, b, n, r); }
int getOptModelStateName(emb_optimizer o, int i, char b[], size_t n, size_t *r) { return getStateName(o, i, b, n, r); }
int getOptModelInputName(emb_optimizer o, int i, char b[], size_t n, size_t *r) { return getInputName(o, i, b, n, r); }
int getOptModelOutputName(emb_optimizer o, int i, char b[], size_t n, size_t *r) { return getOutputName(o, i, b, n, r); }
int getOptParameterName(emb_optimizer o, int i, char b[], size_t n, size_t *r) { (void)o; (void)i; (void)b; (void)n; (void)r; return 1; }

/* Observer */
emb_observer createObserver(emb_model m) { (void)m; return NULL; }
void freeObserver(emb_observer o) { (void)o; }
emb_obs_context initObsContext(emb_observer o) { (void)o; return NULL; }
emb_obs_context cloneObsContext(emb_observer o, emb_obs_context c) { (void)o; return c; }
void freeObsContext(emb_observer o, emb_obs_context c) { (void)o; (void)c; }
emb_size_type getObsModelParameterCount(emb_observer o) { (void)o; return 1; }
emb_size_type getObsModelStateCount(emb_observer o) { (void)o; return 2; }
emb_size_type getObsModelInputCount(emb_observer o) { (void)o; return 1; }
emb_size_type getObsModelOutputCount(emb_observer o) { (void)o; return 2; }
int getObsModelStateType(emb_observer o, int a[]) { (void)o; a[0] = a[1] = 0; return 0; }
int setObsModelParameter(emb_observer o, emb_obs_context c, const double p[], const int f[]) { (void)o; (void)c; (void)p; (void)f; return 0; }
int setObsModelParameterUncertainty(emb_observer o, const int t[], const double l[], const double u[], const double c[]) { (void)o; (void)t; (void)l; (void)u; (void)c; return 0; }
emb_size_type getObsParameterCount(emb_observer o) { (void)o; return 0; }
int setObsParameter(emb_observer o, emb_obs_context c, const double p[]) { (void)o; (void)c; (void)p; return 0; }
int makeObsStep(emb_observer o, emb_obs_context c, const double u[], const double y[], const double xp[], double x[])
{ (void)o; (void)c; (void)u; x[0] = 0.9 * y[0] + 0.1 * xp[0]; x[1] = y[1]; return 0; }
int getObsStepDetails(emb_observer o, emb_obs_context c, emb_size_type h, emb_size_type *a, double up[], double yp[], double xp[])
{ (void)o; (void)c; (void)h; (void)up; (void)yp; (void)xp; if (a) *a = 0; return 1; }
int getObsModelParameterName(emb_observer o, int i, char b[], size_t n, size_t *r) { return getParameterName(o, i, b, n, r); }
int getObsModelStateName(emb_observer o, int i, char b[], size_t n, size_t *r) { return getStateName(o, i, b, n, r); }
int getObsModelInputName(emb_observer o, int i, char b[], size_t n, size_t *r) { return getInputName(o, i, b, n, r); }
int getObsModelOutputName(emb_observer o, int i, char b[], size_t n, size_t *r) { return getOutputName(o, i, b, n, r); }
int getObsParameterName(emb_observer o, int i, char b[], size_t n, size_t *r) { (void)o; (void)i; (void)b; (void)n; (void)r; return 1; }

/* Simulation: a sawtooth level in [0, 1) with 1e-5 resolution, and its rate. */
emb_simapp createSimApp() { return NULL; }
void freeSimApp(emb_simapp s) { (void)s; }
void initSimApp(emb_simapp s) { (void)s; tick = 0; }
int makeSimStep(emb_simapp s, const double u[], double y[], double p[])
{
    (void)s;
    tick++;
    y[0] = (double)(tick % 100000) * 1e-5;
    y[1] = 0.125 + 0.001 * u[0];
    p[0] = 1.5;
    return 0;
}
emb_size_type getSimParameterCount(emb_simapp s) { (void)s; return 1; }
emb_size_type getSimStateCount(emb_simapp s) { (void)s; return 2; }
int getTrueStates(emb_simapp s, double x[]) { (void)s; (void)x; return 1; }
int getTrueParameters(emb_simapp s, double p[]) { (void)s; (void)p; return 1; }
