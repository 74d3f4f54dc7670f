/*
 * di2.c - an FMI 2.0 FMU (model exchange and co-simulation) of the double integrator of
 * plugins/c-double-integrator: states pos, vel; input force; outputs pos_meas, vel_meas
 * (y = x); tunable parameter mass. Co-simulation's fmi2DoStep integrates exactly with
 * the same C expression tree as di_simulation.c, so a closed loop gives the same trace.
 *
 * Test hooks: the start of parameter `fail_at` (default -1: never) makes the step at that
 * time index return fmi2Error after logging "forced failure at step N".
 *
 * SPDX-License-Identifier: MIT
 */
#include <math.h>

#include "fmi2_common.h"

#define GUID "{5b1c3a7e-di2-0001}"

enum { VR_POS, VR_VEL, VR_DPOS, VR_DVEL, VR_FORCE, VR_POS_MEAS, VR_VEL_MEAS, VR_MASS, VR_FAIL_AT, NVR };

typedef struct {
    fmi2CallbackFunctions cb;
    char name[64];
    fmi2Type type;
    double v[NVR];
    double time;
    long steps;
} Inst;

static void derive(Inst *s)
{
    s->v[VR_DPOS] = s->v[VR_VEL];
    s->v[VR_DVEL] = s->v[VR_FORCE] / s->v[VR_MASS];
    s->v[VR_POS_MEAS] = s->v[VR_POS];
    s->v[VR_VEL_MEAS] = s->v[VR_VEL];
}

FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                          fmi2String resources, const fmi2CallbackFunctions *cb,
                                          fmi2Boolean visible, fmi2Boolean logging)
{
    Inst *s;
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
    s->type = type;
    s->v[VR_POS] = 1.0;
    s->v[VR_MASS] = 1.0;
    s->v[VR_FAIL_AT] = -1.0;
    LOG(s, fmi2OK, "instantiated %s", type == fmi2CoSimulation ? "for co-simulation" : "for model exchange");
    return s;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Inst *s = c;
    if (s != NULL)
        s->cb.freeMemory(s);
}

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                                           fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop)
{
    Inst *s = c;
    (void)tolDefined;
    (void)tol;
    (void)stopDefined;
    (void)stop;
    s->time = start;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    Inst *s = c;
    if (!(s->v[VR_MASS] > 0)) {
        LOG(s, fmi2Error, "mass must be > 0, it is %g", s->v[VR_MASS]);
        return fmi2Error;
    }
    derive(s);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    Inst *s = c;
    memset(s->v, 0, sizeof s->v);
    s->v[VR_POS] = 1.0;
    s->v[VR_MASS] = 1.0;
    s->v[VR_FAIL_AT] = -1.0;
    s->time = 0;
    s->steps = 0;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                   const fmi2Real value[])
{
    Inst *s = c;
    size_t i;
    for (i = 0; i < n; i++) {
        if (vr[i] >= NVR)
            return fmi2Error;
        s->v[vr[i]] = value[i];
    }
    derive(s);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t n,
                                   fmi2Real value[])
{
    Inst *s = c;
    size_t i;
    derive(s);
    for (i = 0; i < n; i++) {
        if (vr[i] >= NVR)
            return fmi2Error;
        value[i] = s->v[vr[i]];
    }
    return fmi2OK;
}

#ifndef TEST_NO_DOSTEP
FMI2_EXPORT fmi2Status fmi2DoStep(fmi2Component c, fmi2Real t, fmi2Real dt, fmi2Boolean noSet)
{
    Inst *s = c;
    double a;
    (void)noSet;
    if (s->v[VR_FAIL_AT] >= 0 && s->steps == (long)s->v[VR_FAIL_AT]) {
        LOG(s, fmi2Error, "forced failure at step %ld", s->steps);
        return fmi2Error;
    }
    a = s->v[VR_FORCE] / s->v[VR_MASS];
    s->v[VR_POS] += s->v[VR_VEL] * dt + 0.5 * a * dt * dt;
    s->v[VR_VEL] += a * dt;
    s->time = t + dt;
    s->steps++;
    derive(s);
    return fmi2OK;
}
#endif

/* Model exchange. */
FMI2_EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    (void)c;
    memset(info, 0, sizeof *info);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet,
                                                   fmi2Boolean *enterEventMode,
                                                   fmi2Boolean *terminate)
{
    Inst *s = c;
    (void)noSet;
    *enterEventMode = 0;
    *terminate = 0;
    if (s->v[VR_FAIL_AT] >= 0 && s->time >= s->v[VR_FAIL_AT] * 0.01 - 1e-12) {
        LOG(s, fmi2Error, "forced failure at t = %g", s->time);
        return fmi2Error;
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t)
{
    ((Inst *)c)->time = t;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n)
{
    Inst *s = c;
    if (n != 2)
        return fmi2Error;
    s->v[VR_POS] = x[0];
    s->v[VR_VEL] = x[1];
    derive(s);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{
    Inst *s = c;
    if (n != 2)
        return fmi2Error;
    x[0] = s->v[VR_POS];
    x[1] = s->v[VR_VEL];
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n)
{
    Inst *s = c;
    if (n != 2)
        return fmi2Error;
    derive(s);
    dx[0] = s->v[VR_DPOS];
    dx[1] = s->v[VR_DVEL];
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n)
{
    (void)c;
    (void)z;
    return n == 0 ? fmi2OK : fmi2Error;
}
