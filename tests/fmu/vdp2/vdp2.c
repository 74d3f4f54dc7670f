/*
 * vdp2.c - an FMI 2.0 FMU (model exchange and co-simulation) of the forced Van der Pol
 * oscillator
 *     x1' = x2,   x2' = mu (1 - x1^2) x2 - x1 + u,   y = x1 (output x1_meas),
 * with x(0) = (2, 0) and the tunable parameter mu = 1. Co-simulation's fmi2DoStep
 * integrates by the classic fourth-order Runge-Kutta method with VDP_SUBSTEPS equal steps
 * per communication step, inputs held.
 *
 * SPDX-License-Identifier: MIT
 */
#include "fmi2_common.h"

#define GUID "{6c2d4b8f-vdp2-0001}"
#define VDP_SUBSTEPS 20

enum { VR_X1, VR_X2, VR_DX1, VR_DX2, VR_U, VR_Y, VR_MU, NVR };
#define FMI2_NX 2
static const fmi2ValueReference state_vr[FMI2_NX] = {VR_X1, VR_X2};
static const fmi2ValueReference deriv_vr[FMI2_NX] = {VR_DX1, VR_DX2};

typedef struct {
    fmi2CallbackFunctions cb;
    char name[64];
    double v[NVR];
    double time;
    double x_offset[FMI2_NX];
} Inst;

static void rhs(double mu, double u, const double x[2], double dx[2])
{
    dx[0] = x[1];
    dx[1] = mu * (1.0 - x[0] * x[0]) * x[1] - x[0] + u;
}

static void derive(Inst *s)
{
    double dx[2];
    rhs(s->v[VR_MU], s->v[VR_U], &s->v[VR_X1], dx);
    s->v[VR_DX1] = dx[0];
    s->v[VR_DX2] = dx[1];
    s->v[VR_Y] = s->v[VR_X1];
}

#define FMI2_SKELETON
#include "fmi2_common.h"

static void start(Inst *s)
{
    memset(s->v, 0, sizeof s->v);
    memset(s->x_offset, 0, sizeof s->x_offset);
    s->v[VR_X1] = 2.0;
    s->v[VR_MU] = 1.0;
    s->time = 0;
    derive(s);
}

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                          fmi2String resources, const fmi2CallbackFunctions *cb,
                                          fmi2Boolean visible, fmi2Boolean logging)
{
    Inst *s;
    (void)type;
    (void)resources;
    (void)visible;
    (void)logging;
    if (cb == NULL || cb->allocateMemory == NULL)
        return NULL;
    if (guid == NULL || strcmp(guid, GUID) != 0) {
        cb->logger(cb->componentEnvironment, name, fmi2Error, "test", "wrong GUID %s",
                   guid ? guid : "(null)");
        return NULL;
    }
    s = cb->allocateMemory(1, sizeof *s);
    if (s == NULL)
        return NULL;
    s->cb = *cb;
    strncpy(s->name, name ? name : "", sizeof s->name - 1);
    start(s);
    return s;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Inst *s = c;
    if (s != NULL)
        s->cb.freeMemory(s);
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    derive(c);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    start(c);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real dt, fmi2Boolean noSet)
{
    Inst *s = c;
    double mu = s->v[VR_MU], u = s->v[VR_U], h = dt / VDP_SUBSTEPS;
    double *x = &s->v[VR_X1];
    int i, j;
    (void)noSet;
    for (i = 0; i < VDP_SUBSTEPS; i++) {
        double k1[2], k2[2], k3[2], k4[2], z[2];
        rhs(mu, u, x, k1);
        for (j = 0; j < 2; j++)
            z[j] = x[j] + 0.5 * h * k1[j];
        rhs(mu, u, z, k2);
        for (j = 0; j < 2; j++)
            z[j] = x[j] + 0.5 * h * k2[j];
        rhs(mu, u, z, k3);
        for (j = 0; j < 2; j++)
            z[j] = x[j] + h * k3[j];
        rhs(mu, u, z, k4);
        for (j = 0; j < 2; j++)
            x[j] += h / 6.0 * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j]);
    }
    s->time = t + dt;
    derive(s);
    return fmi2OK;
}

/* Model exchange: no events. */
FMI2_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    memset(info, 0, sizeof *info);
    derive(c);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet,
                                                   fmi2Boolean *enterEventMode,
                                                   fmi2Boolean *terminate)
{
    (void)c;
    (void)noSet;
    *enterEventMode = 0;
    *terminate = 0;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n)
{
    (void)c;
    (void)z;
    return n == 0 ? fmi2OK : fmi2Error;
}

/* The rest of the FMI 2.0 API, so that importers that resolve every function (FMPy) load
 * it: debug logging is accepted, the nominals are 1, everything else is unsupported. */
typedef void *fmi2FMUstate;
typedef unsigned char fmi2Byte;

FMI2_EXPORT fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean on, size_t n,
                                           const fmi2String categories[])
{
    (void)c;
    (void)on;
    (void)n;
    (void)categories;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{
    size_t i;
    (void)c;
    for (i = 0; i < n; i++)
        x[i] = 1.0;
    return fmi2OK;
}

#define UNSUPPORTED(name, params, uses)                                                       \
    FMI2_EXPORT fmi2Status name params                                                       \
    {                                                                                        \
        uses;                                                                                \
        return fmi2Error;                                                                    \
    }

UNSUPPORTED(fmi2GetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Integer v[]),
            (void)c; (void)vr; (void)n; (void)v)
UNSUPPORTED(fmi2GetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2Boolean v[]),
            (void)c; (void)vr; (void)n; (void)v)
UNSUPPORTED(fmi2GetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String v[]),
            (void)c; (void)vr; (void)n; (void)v)
UNSUPPORTED(fmi2SetInteger, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer v[]),
            (void)c; (void)vr; (void)n; (void)v)
UNSUPPORTED(fmi2SetBoolean, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Boolean v[]),
            (void)c; (void)vr; (void)n; (void)v)
UNSUPPORTED(fmi2SetString, (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String v[]),
            (void)c; (void)vr; (void)n; (void)v)
UNSUPPORTED(fmi2GetFMUstate, (fmi2Component c, fmi2FMUstate *s), (void)c; (void)s)
UNSUPPORTED(fmi2SetFMUstate, (fmi2Component c, fmi2FMUstate s), (void)c; (void)s)
UNSUPPORTED(fmi2FreeFMUstate, (fmi2Component c, fmi2FMUstate *s), (void)c; (void)s)
UNSUPPORTED(fmi2SerializedFMUstateSize, (fmi2Component c, fmi2FMUstate s, size_t *n),
            (void)c; (void)s; (void)n)
UNSUPPORTED(fmi2SerializeFMUstate, (fmi2Component c, fmi2FMUstate s, fmi2Byte b[], size_t n),
            (void)c; (void)s; (void)b; (void)n)
UNSUPPORTED(fmi2DeSerializeFMUstate, (fmi2Component c, const fmi2Byte b[], size_t n, fmi2FMUstate *s),
            (void)c; (void)b; (void)n; (void)s)
UNSUPPORTED(fmi2GetDirectionalDerivative,
            (fmi2Component c, const fmi2ValueReference u[], size_t nu, const fmi2ValueReference z[],
             size_t nz, const fmi2Real dv[], fmi2Real dz[]),
            (void)c; (void)u; (void)nu; (void)z; (void)nz; (void)dv; (void)dz)
UNSUPPORTED(fmi2SetRealInputDerivatives,
            (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
             const fmi2Real v[]),
            (void)c; (void)vr; (void)n; (void)order; (void)v)
UNSUPPORTED(fmi2GetRealOutputDerivatives,
            (fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
             fmi2Real v[]),
            (void)c; (void)vr; (void)n; (void)order; (void)v)
UNSUPPORTED(fmi2CancelStep, (fmi2Component c), (void)c)
UNSUPPORTED(fmi2GetStatus, (fmi2Component c, int kind, int *v), (void)c; (void)kind; (void)v)
UNSUPPORTED(fmi2GetRealStatus, (fmi2Component c, int kind, fmi2Real *v), (void)c; (void)kind; (void)v)
UNSUPPORTED(fmi2GetIntegerStatus, (fmi2Component c, int kind, fmi2Integer *v),
            (void)c; (void)kind; (void)v)
UNSUPPORTED(fmi2GetBooleanStatus, (fmi2Component c, int kind, fmi2Boolean *v),
            (void)c; (void)kind; (void)v)
UNSUPPORTED(fmi2GetStringStatus, (fmi2Component c, int kind, fmi2String *v),
            (void)c; (void)kind; (void)v)
