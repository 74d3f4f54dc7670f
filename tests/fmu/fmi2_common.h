/*
 * fmi2_common.h - the FMI 2.0 types and the instance bookkeeping shared by the test
 * FMUs written in this project (declared here from the FMI 2.0 standard, so the test
 * build needs no FMI headers).
 *
 * With FMI2_SKELETON defined, it also writes the functions that every test FMU has
 * alike: the version queries, fmi2SetupExperiment, fmi2EnterInitializationMode,
 * fmi2Terminate, fmi2SetReal / fmi2GetReal over the array `v` of all variables, the mode
 * changes without work (fmi2EnterEventMode, fmi2EnterContinuousTimeMode), fmi2SetTime
 * and the continuous states and derivatives by value reference. The FMU's source defines
 * first (as tests/c/pass_obs.h's users do):
 *   NVR, FMI2_NX                  the number of variables and of continuous states;
 *   Inst                          its instance type, with at least the fields
 *                                 `fmi2CallbackFunctions cb; char name[64]; double v[NVR];
 *                                 double time; double x_offset[FMI2_NX];`
 *                                 (the states are `v[state_vr[i]] - x_offset[i]`: an FMU
 *                                 that re-centres its state coordinates moves x_offset);
 *   state_vr[], deriv_vr[]        the value references of the states and derivatives;
 *   static void derive(Inst *s)   computes the derivatives and outputs in `v`.
 *
 * SPDX-License-Identifier: MIT
 */
#ifndef TEST_FMI2_COMMON_H
#define TEST_FMI2_COMMON_H

#include <stddef.h>
#include <stdlib.h>
#include <string.h>

typedef void *fmi2Component;
typedef void *fmi2ComponentEnvironment;
typedef unsigned int fmi2ValueReference;
typedef double fmi2Real;
typedef int fmi2Integer;
typedef int fmi2Boolean;
typedef const char *fmi2String;
typedef enum { fmi2OK, fmi2Warning, fmi2Discard, fmi2Error, fmi2Fatal, fmi2Pending } fmi2Status;
typedef enum { fmi2ModelExchange, fmi2CoSimulation } fmi2Type;
typedef struct {
    void (*logger)(fmi2ComponentEnvironment, fmi2String, fmi2Status, fmi2String, fmi2String, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(fmi2ComponentEnvironment, fmi2Status);
    fmi2ComponentEnvironment componentEnvironment;
} fmi2CallbackFunctions;
typedef struct {
    fmi2Boolean newDiscreteStatesNeeded;
    fmi2Boolean terminateSimulation;
    fmi2Boolean nominalsOfContinuousStatesChanged;
    fmi2Boolean valuesOfContinuousStatesChanged;
    fmi2Boolean nextEventTimeDefined;
    fmi2Real nextEventTime;
} fmi2EventInfo;

#define FMI2_EXPORT __attribute__((visibility("default")))

/* Logs through the importer's callback (with a printf format and one argument). */
#define LOG(inst, status, fmt, arg)                                                      \
    (inst)->cb.logger((inst)->cb.componentEnvironment, (inst)->name, (status), "test", \
                      (fmt), (arg))


#endif

/* The skeleton: included a second time, after Inst and derive(), with FMI2_SKELETON. */
#if defined(FMI2_SKELETON) && !defined(TEST_FMI2_SKELETON_DONE)
#define TEST_FMI2_SKELETON_DONE
FMI2_EXPORT const char *fmi2GetTypesPlatform(void) { return "default"; }
FMI2_EXPORT const char *fmi2GetVersion(void) { return "2.0"; }

FMI2_EXPORT fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol,
                                           fmi2Real start, fmi2Boolean stopDefined, fmi2Real stop)
{
    (void)tolDefined;
    (void)tol;
    (void)stopDefined;
    (void)stop;
    ((Inst *)c)->time = start;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2EnterInitializationMode(fmi2Component c) { (void)c; return fmi2OK; }
FMI2_EXPORT fmi2Status fmi2Terminate(fmi2Component c) { (void)c; return fmi2OK; }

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

/* Model exchange. */
FMI2_EXPORT fmi2Status fmi2EnterEventMode(fmi2Component c) { (void)c; return fmi2OK; }
FMI2_EXPORT fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) { (void)c; return fmi2OK; }

FMI2_EXPORT fmi2Status fmi2SetTime(fmi2Component c, fmi2Real t)
{
    ((Inst *)c)->time = t;
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t n)
{
    Inst *s = c;
    size_t i;
    if (n != FMI2_NX)
        return fmi2Error;
    for (i = 0; i < n; i++)
        s->v[state_vr[i]] = x[i] + s->x_offset[i];
    derive(s);
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t n)
{
    Inst *s = c;
    size_t i;
    if (n != FMI2_NX)
        return fmi2Error;
    for (i = 0; i < n; i++)
        x[i] = s->v[state_vr[i]] - s->x_offset[i];
    return fmi2OK;
}

FMI2_EXPORT fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real dx[], size_t n)
{
    Inst *s = c;
    size_t i;
    if (n != FMI2_NX)
        return fmi2Error;
    derive(s);
    for (i = 0; i < n; i++)
        dx[i] = s->v[deriv_vr[i]];
    return fmi2OK;
}
#endif /* FMI2_SKELETON */
