/*
 * di2.c - an FMI 2.0 FMU (model exchange and co-simulation) of the double integrator of
 * plugins/c-double-integrator: states pos, vel; input force; outputs pos_meas, vel_meas
 * (y = x); tunable parameter mass. Co-simulation's fmi2DoStep integrates exactly with
 * the same C expression tree as di_simulation.c, so a closed loop gives the same trace.
 *
 * Test hooks: the start of parameter `fail_at` (default -1: never) makes the step at that
 * time index return fmi2Error after logging "forced failure at step N". Variants for the
 * model-exchange event handling of the importer (build defines):
 *   TEST_TIME_EVENT  a time event at t = TIME_EVENT_S (0.255, inside a sample period):
 *                    fmi2NewDiscreteStates kicks the mass, vel += 1, once;
 *   TEST_STEP_EVENT  step events: fmi2CompletedIntegratorStep asks for event mode whenever
 *                    the state pos has moved more than 0.05 from its coordinate origin,
 *                    and fmi2NewDiscreteStates re-centres the state (x_offset), so the
 *                    importer must read the states again after the event. A request that
 *                    the importer ignores fails the next fmi2CompletedIntegratorStep.
 *
 * SPDX-License-Identifier: MIT
 */
#include <math.h>

#include "fmi2_common.h"

#define GUID "{5b1c3a7e-di2-0001}"
#define TIME_EVENT_S 0.255

enum { VR_POS, VR_VEL, VR_DPOS, VR_DVEL, VR_FORCE, VR_POS_MEAS, VR_VEL_MEAS, VR_MASS, VR_FAIL_AT, NVR };
#define FMI2_NX 2
static const fmi2ValueReference state_vr[FMI2_NX] = {VR_POS, VR_VEL};
static const fmi2ValueReference deriv_vr[FMI2_NX] = {VR_DPOS, VR_DVEL};

typedef struct {
    fmi2CallbackFunctions cb;
    char name[64];
    fmi2Type type;
    double v[NVR];
    double time;
    double x_offset[FMI2_NX];
    long steps;
    int kicked;        /* TEST_TIME_EVENT: the time event has happened */
    int event_pending; /* TEST_STEP_EVENT: a step event was asked for */
    long step_events;  /* TEST_STEP_EVENT: step events handled */
} Inst;

static void derive(Inst *s)
{
    s->v[VR_DPOS] = s->v[VR_VEL];
    s->v[VR_DVEL] = s->v[VR_FORCE] / s->v[VR_MASS];
    s->v[VR_POS_MEAS] = s->v[VR_POS];
    s->v[VR_VEL_MEAS] = s->v[VR_VEL];
}

#define FMI2_SKELETON
#include "fmi2_common.h"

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
    if (s == NULL)
        return;
#ifdef TEST_STEP_EVENT
    LOG(s, fmi2OK, "%ld step events", s->step_events);
#endif
    s->cb.freeMemory(s);
}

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

FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c)
{
    Inst *s = c;
    memset(s->v, 0, sizeof s->v);
    s->v[VR_POS] = 1.0;
    s->v[VR_MASS] = 1.0;
    s->v[VR_FAIL_AT] = -1.0;
    memset(s->x_offset, 0, sizeof s->x_offset);
    s->time = 0;
    s->steps = 0;
    s->kicked = 0;
    s->event_pending = 0;
    s->step_events = 0;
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
FMI2_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    Inst *s = c;
    memset(info, 0, sizeof *info);
#ifdef TEST_TIME_EVENT
    if (!s->kicked && s->time >= TIME_EVENT_S - 1e-12) {
        s->v[VR_VEL] += 1.0;
        s->kicked = 1;
        info->valuesOfContinuousStatesChanged = 1;
    }
    info->nextEventTimeDefined = !s->kicked;
    info->nextEventTime = TIME_EVENT_S;
#endif
#ifdef TEST_STEP_EVENT
    if (s->event_pending) {
        s->x_offset[0] = s->v[VR_POS];
        s->event_pending = 0;
        s->step_events++;
        info->valuesOfContinuousStatesChanged = 1;
    }
#endif
    (void)s;
    derive(s);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet,
                                                   fmi2Boolean *enterEventMode,
                                                   fmi2Boolean *terminate)
{
    Inst *s = c;
    (void)noSet;
    *enterEventMode = 0;
    *terminate = 0;
#ifdef TEST_STEP_EVENT
    if (s->event_pending) {
        LOG(s, fmi2Error, "the step event asked for at t <= %g was not handled", s->time);
        return fmi2Error;
    }
    if (fabs(s->v[VR_POS] - s->x_offset[0]) > 0.05) {
        s->event_pending = 1;
        *enterEventMode = 1;
    }
#endif
    if (s->v[VR_FAIL_AT] >= 0 && s->time >= s->v[VR_FAIL_AT] * 0.01 - 1e-12) {
        LOG(s, fmi2Error, "forced failure at t = %g", s->time);
        return fmi2Error;
    }
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n)
{
    (void)c;
    (void)z;
    return n == 0 ? fmi2OK : fmi2Error;
}
