/*
 * bounce2.c - an FMI 2.0 model-exchange FMU with a state event: a bouncing ball.
 *     der(h) = v,  der(v) = force - g,  event indicator z = h;
 * when h falls through 0 the event update reverses the speed, v := -e v (e = 0.8); a
 * bounce slower than 1 cm/s puts the ball at rest on the floor (h = v = 0, no more
 * events), so the bounces do not pile up (Zeno).
 * Input force, outputs h_out, v_out, tunable parameter e, fixed parameter g = 9.81.
 *
 * SPDX-License-Identifier: MIT
 */
#include "fmi2_common.h"

#define GUID "{bounce2-0001}"

enum { VR_H, VR_V, VR_DH, VR_DV, VR_FORCE, VR_H_OUT, VR_V_OUT, VR_E, VR_G, NVR };
#define FMI2_NX 2
static const fmi2ValueReference state_vr[FMI2_NX] = {VR_H, VR_V};
static const fmi2ValueReference deriv_vr[FMI2_NX] = {VR_DH, VR_DV};

typedef struct {
    fmi2CallbackFunctions cb;
    char name[64];
    double v[NVR];
    double time;
    double x_offset[FMI2_NX];
    long bounces;
    int resting;
} Inst;

static void derive(Inst *s)
{
    s->v[VR_DH] = s->resting ? 0.0 : s->v[VR_V];
    s->v[VR_DV] = s->resting ? 0.0 : s->v[VR_FORCE] - s->v[VR_G];
    s->v[VR_H_OUT] = s->v[VR_H];
    s->v[VR_V_OUT] = s->v[VR_V];
}

#define FMI2_SKELETON
#include "fmi2_common.h"

static void defaults(Inst *s)
{
    memset(s->v, 0, sizeof s->v);
    s->v[VR_H] = 1.0;
    s->v[VR_E] = 0.8;
    s->v[VR_G] = 9.81;
    s->time = 0;
    s->bounces = 0;
    s->resting = 0;
}

FMI2_EXPORT fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid,
                                          fmi2String res, const fmi2CallbackFunctions *cb,
                                          fmi2Boolean visible, fmi2Boolean logging)
{
    Inst *s;
    (void)res;
    (void)visible;
    (void)logging;
    if (cb == NULL || type != fmi2ModelExchange || guid == NULL || strcmp(guid, GUID) != 0)
        return NULL;
    s = cb->allocateMemory(1, sizeof *s);
    if (s == NULL)
        return NULL;
    s->cb = *cb;
    strncpy(s->name, name ? name : "", sizeof s->name - 1);
    defaults(s);
    return s;
}

FMI2_EXPORT void fmi2FreeInstance(fmi2Component c)
{
    Inst *s = c;
    if (s != NULL) {
        LOG(s, fmi2OK, "%ld bounces", s->bounces);
        s->cb.freeMemory(s);
    }
}

FMI2_EXPORT fmi2Status fmi2ExitInitializationMode(fmi2Component c) { derive(c); return fmi2OK; }
FMI2_EXPORT fmi2Status fmi2Reset(fmi2Component c) { defaults(c); return fmi2OK; }

FMI2_EXPORT fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *info)
{
    Inst *s = c;
    memset(info, 0, sizeof *info);
    if (s->v[VR_H] <= 0 && s->v[VR_V] < 0) {
        s->v[VR_H] = 0;
        s->v[VR_V] = -s->v[VR_E] * s->v[VR_V];
        s->bounces++;
        if (s->v[VR_V] < 0.01) {
            s->v[VR_V] = 0;
            s->resting = 1;
        }
        info->valuesOfContinuousStatesChanged = 1;
    }
    derive(s);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSet,
                                                   fmi2Boolean *event, fmi2Boolean *stop)
{
    (void)c;
    (void)noSet;
    *event = 0;
    *stop = 0;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real z[], size_t n)
{
    Inst *s = c;
    if (n != 1)
        return fmi2Error;
    z[0] = s->resting ? 1.0 : s->v[VR_H];
    return fmi2OK;
}
