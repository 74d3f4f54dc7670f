/*
 * fmi2_common.h - the FMI 2.0 types and the instance bookkeeping shared by the test
 * FMUs written in this project (declared here from the FMI 2.0 standard, so the test
 * build needs no FMI headers).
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
