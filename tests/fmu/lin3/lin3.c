/*
 * lin3.c - an FMI 3.0 FMU (model exchange and co-simulation) of a linear system with a
 * structural parameter and arrays: n (UInt64, structural, default 2) states x[n],
 *     der(x) = A x + gain b u,   y = x,
 * with the tunable parameters A[n,n] (row-major), b[n] and gain and the input u. The defaults
 * (n = 2, A = [0 1; 0 0], b = [0 1], x = [1 0]) are the double integrator of
 * plugins/c-double-integrator with mass 1. Co-simulation integrates with 10 classical
 * Runge-Kutta steps per doStep (exact for the double integrator's polynomial solution).
 *
 * With TEST_EVENTS (model exchange, n >= 2): a time event at t = TIME_EVENT_S (0.255)
 * subtracts 0.2 from x[2], once; and a state event, the event indicator
 * z = x[2] - RESET_AT (0.505), whose crossing resets x[2] to 0.
 *
 * SPDX-License-Identifier: MIT
 */
#include <stdbool.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi3Instance;
typedef void *fmi3InstanceEnvironment;
typedef uint32_t fmi3ValueReference;
typedef enum { fmi3OK, fmi3Warning, fmi3Discard, fmi3Error, fmi3Fatal } fmi3Status;
typedef void (*fmi3LogMessageCallback)(fmi3InstanceEnvironment, fmi3Status, const char *,
                                       const char *);

#define EXPORT __attribute__((visibility("default")))
#define TOKEN "{lin3-0001}"
#define NMAX 16
#define TIME_EVENT_S 0.255
#define RESET_AT 0.505

enum { VR_TIME, VR_N, VR_X, VR_DX, VR_U, VR_Y, VR_A, VR_B, VR_GAIN, NVR };

typedef struct {
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
    uint64_t n;
    double time, u, gain;
    double x[NMAX], dx[NMAX], A[NMAX * NMAX], b[NMAX];
    bool configuring;
    bool kicked; /* TEST_EVENTS: the time event has happened */
} Inst;

static void say(Inst *s, fmi3Status st, const char *msg)
{
    if (s->log)
        s->log(s->env, st, "test", msg);
}

static void defaults(Inst *s)
{
    memset(s->x, 0, sizeof s->x);
    memset(s->A, 0, sizeof s->A);
    memset(s->b, 0, sizeof s->b);
    s->n = 2;
    s->x[0] = 1.0;
    s->A[1] = 1.0;
    s->b[1] = 1.0;
    s->time = 0;
    s->u = 0;
    s->gain = 1.0;
    s->kicked = false;
}

static void f(const Inst *s, const double *x, double *dx)
{
    size_t i, j, n = (size_t)s->n;
    for (i = 0; i < n; i++) {
        double acc = s->gain * s->b[i] * s->u;
        for (j = 0; j < n; j++)
            acc += s->A[i * n + j] * x[j];
        dx[i] = acc;
    }
}

/* Elements of variable vr. */
static size_t size_of(const Inst *s, fmi3ValueReference vr)
{
    size_t n = (size_t)s->n;
    switch (vr) {
    case VR_TIME: case VR_N: case VR_U: case VR_GAIN: return 1;
    case VR_X: case VR_DX: case VR_Y: case VR_B: return n;
    case VR_A: return n * n;
    default: return 0;
    }
}

static double *data_of(Inst *s, fmi3ValueReference vr)
{
    switch (vr) {
    case VR_TIME: return &s->time;
    case VR_U: return &s->u;
    case VR_GAIN: return &s->gain;
    case VR_X: case VR_Y: return s->x;
    case VR_DX: f(s, s->x, s->dx); return s->dx;
    case VR_A: return s->A;
    case VR_B: return s->b;
    default: return NULL;
    }
}

static fmi3Instance make(const char *token, fmi3InstanceEnvironment env, fmi3LogMessageCallback log)
{
    Inst *s;
    if (token == NULL || strcmp(token, TOKEN) != 0) {
        if (log)
            log(env, fmi3Error, "test", "wrong instantiation token");
        return NULL;
    }
    s = calloc(1, sizeof *s);
    if (s == NULL)
        return NULL;
    s->env = env;
    s->log = log;
    defaults(s);
    say(s, fmi3OK, "instantiated");
    return s;
}

EXPORT const char *fmi3GetVersion(void) { return "3.0"; }

EXPORT fmi3Instance fmi3InstantiateModelExchange(const char *name, const char *token,
                                                 const char *res, bool visible, bool logging,
                                                 fmi3InstanceEnvironment env,
                                                 fmi3LogMessageCallback log)
{
    (void)name; (void)res; (void)visible; (void)logging;
    return make(token, env, log);
}

EXPORT fmi3Instance fmi3InstantiateCoSimulation(const char *name, const char *token,
                                                const char *res, bool visible, bool logging,
                                                bool eventMode, bool early,
                                                const fmi3ValueReference req[], size_t nreq,
                                                fmi3InstanceEnvironment env,
                                                fmi3LogMessageCallback log, void *update)
{
    (void)name; (void)res; (void)visible; (void)logging; (void)eventMode; (void)early;
    (void)req; (void)nreq; (void)update;
    return make(token, env, log);
}

EXPORT void fmi3FreeInstance(fmi3Instance i) { free(i); }

EXPORT fmi3Status fmi3EnterConfigurationMode(fmi3Instance i)
{
    ((Inst *)i)->configuring = true;
    return fmi3OK;
}

EXPORT fmi3Status fmi3ExitConfigurationMode(fmi3Instance i)
{
    ((Inst *)i)->configuring = false;
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterInitializationMode(fmi3Instance i, bool tolDefined, double tol,
                                              double start, bool stopDefined, double stop)
{
    (void)tolDefined; (void)tol; (void)stopDefined; (void)stop;
    ((Inst *)i)->time = start;
    return fmi3OK;
}

EXPORT fmi3Status fmi3ExitInitializationMode(fmi3Instance i) { (void)i; return fmi3OK; }
EXPORT fmi3Status fmi3Terminate(fmi3Instance i) { (void)i; return fmi3OK; }

EXPORT fmi3Status fmi3Reset(fmi3Instance i)
{
    defaults(i);
    return fmi3OK;
}

EXPORT fmi3Status fmi3SetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                                 const double v[], size_t nv)
{
    Inst *s = i;
    size_t k, used = 0;
    for (k = 0; k < nvr; k++) {
        size_t m = size_of(s, vr[k]);
        double *d = data_of(s, vr[k]);
        if (d == NULL || vr[k] == VR_DX || vr[k] == VR_Y || used + m > nv) {
            say(s, fmi3Error, "fmi3SetFloat64: bad value reference or too few values");
            return fmi3Error;
        }
        memcpy(d, v + used, m * sizeof *v);
        used += m;
    }
    return used == nv ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3GetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                                 double v[], size_t nv)
{
    Inst *s = i;
    size_t k, used = 0;
    for (k = 0; k < nvr; k++) {
        size_t m = size_of(s, vr[k]);
        double *d = data_of(s, vr[k]);
        if (d == NULL || used + m > nv) {
            say(s, fmi3Error, "fmi3GetFloat64: bad value reference or too few values");
            return fmi3Error;
        }
        memcpy(v + used, d, m * sizeof *v);
        used += m;
    }
    return used == nv ? fmi3OK : fmi3Error;
}

EXPORT fmi3Status fmi3SetUInt64(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                                const uint64_t v[], size_t nv)
{
    Inst *s = i;
    if (nvr != 1 || nv != 1 || vr[0] != VR_N || !s->configuring) {
        say(s, fmi3Error, "n can only be set in configuration mode");
        return fmi3Error;
    }
    if (v[0] < 1 || v[0] > NMAX) {
        say(s, fmi3Error, "n must be from 1 to 16");
        return fmi3Error;
    }
    s->n = v[0];
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetUInt64(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr,
                                uint64_t v[], size_t nv)
{
    Inst *s = i;
    if (nvr != 1 || nv != 1 || vr[0] != VR_N)
        return fmi3Error;
    v[0] = s->n;
    return fmi3OK;
}

EXPORT fmi3Status fmi3DoStep(fmi3Instance i, double t, double h, bool noSet, bool *event,
                             bool *terminate, bool *early, double *last)
{
    Inst *s = i;
    double k1[NMAX], k2[NMAX], k3[NMAX], k4[NMAX], tmp[NMAX], dt = h / 10;
    size_t j, r, n = (size_t)s->n;
    (void)noSet;
    for (r = 0; r < 10; r++) {
        f(s, s->x, k1);
        for (j = 0; j < n; j++) tmp[j] = s->x[j] + 0.5 * dt * k1[j];
        f(s, tmp, k2);
        for (j = 0; j < n; j++) tmp[j] = s->x[j] + 0.5 * dt * k2[j];
        f(s, tmp, k3);
        for (j = 0; j < n; j++) tmp[j] = s->x[j] + dt * k3[j];
        f(s, tmp, k4);
        for (j = 0; j < n; j++) s->x[j] += dt / 6 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
    }
    s->time = t + h;
    *event = false;
    *terminate = false;
    *early = false;
    *last = s->time;
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterEventMode(fmi3Instance i) { (void)i; return fmi3OK; }

EXPORT fmi3Status fmi3UpdateDiscreteStates(fmi3Instance i, bool *again, bool *terminate,
                                           bool *nominals, bool *values, bool *defined,
                                           double *next)
{
    Inst *s = i;
    *again = *terminate = *nominals = *values = *defined = false;
    *next = 0;
#ifdef TEST_EVENTS
    if (!s->kicked && s->time >= TIME_EVENT_S - 1e-12) {
        s->x[1] -= 0.2;
        s->kicked = true;
        *values = true;
    }
    if (s->n >= 2 && s->x[1] >= RESET_AT - 1e-9) {
        s->x[1] = 0.0;
        *values = true;
    }
    *defined = !s->kicked;
    *next = TIME_EVENT_S;
#endif
    (void)s;
    return fmi3OK;
}

EXPORT fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance i) { (void)i; return fmi3OK; }

EXPORT fmi3Status fmi3CompletedIntegratorStep(fmi3Instance i, bool noSet, bool *event,
                                              bool *terminate)
{
    (void)i; (void)noSet;
    *event = *terminate = false;
    return fmi3OK;
}

EXPORT fmi3Status fmi3SetTime(fmi3Instance i, double t)
{
    ((Inst *)i)->time = t;
    return fmi3OK;
}

EXPORT fmi3Status fmi3SetContinuousStates(fmi3Instance i, const double x[], size_t n)
{
    Inst *s = i;
    if (n != s->n)
        return fmi3Error;
    memcpy(s->x, x, n * sizeof *x);
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetContinuousStates(fmi3Instance i, double x[], size_t n)
{
    Inst *s = i;
    if (n != s->n)
        return fmi3Error;
    memcpy(x, s->x, n * sizeof *x);
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance i, double dx[], size_t n)
{
    Inst *s = i;
    if (n != s->n)
        return fmi3Error;
    f(s, s->x, dx);
    return fmi3OK;
}

#ifdef TEST_EVENTS
#define NZ 1
#else
#define NZ 0
#endif

EXPORT fmi3Status fmi3GetEventIndicators(fmi3Instance i, double z[], size_t n)
{
    Inst *s = i;
    if (n != NZ)
        return fmi3Error;
    if (NZ > 0)
        z[0] = s->n >= 2 ? s->x[1] - RESET_AT : -1.0;
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance i, size_t *n)
{
    *n = (size_t)((Inst *)i)->n;
    return fmi3OK;
}

EXPORT fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance i, size_t *n)
{
    (void)i;
    *n = NZ;
    return fmi3OK;
}
