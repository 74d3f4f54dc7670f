/*
 * di_simulation.c - SimulationApplication interface of the double-integrator
 * example: the plant.
 *
 * State (pos, vel) starts at (1, 0); mass 1.0; sample time dt = 0.01 s. Each
 * makeSimStep holds the force u constant over one sample and integrates
 * exactly:
 *     a    = u / mass
 *     pos += vel * dt + 0.5 * a * dt * dt     (uses the old vel)
 *     vel += a * dt
 * then measures meascur = [pos, vel] and pcur = [mass]. The true states and
 * parameters are available (getTrueStates, getTrueParameters return 0).
 *
 * makeSimStep and initSimApp support the EMB_FAULT fault injection (di_fault.h,
 * README.md).
 *
 * SPDX-License-Identifier: MIT
 */
#define _POSIX_C_SOURCE 200809L

#include "EMBOCON_DataTypes.h"
#include "EMBOCON_SimulationApplicationInterface.h"

#include <stdlib.h>

#include "di_common.h"
#include "di_fault.h"

/* The simulation instance. */
struct di_simapp {
    double pos;
    double vel;
    double mass;
};

static void di_sim_reset(struct di_simapp *s)
{
    s->pos = 1.0;
    s->vel = 0.0;
    s->mass = DI_MASS_DEFAULT;
}

emb_simapp createSimApp(void)
{
    struct di_simapp *s = malloc(sizeof *s);
    if (s != NULL)
        di_sim_reset(s);
    return s;
}

void freeSimApp(emb_simapp simapp)
{
    free(simapp);
}

void initSimApp(emb_simapp simapp)
{
    struct di_fault_hit hit;

    di_fault_enter(DI_FAULT_INIT_SIM, NULL, &hit);
    if (simapp != NULL)
        di_sim_reset(simapp);
}

int makeSimStep(emb_simapp simapp, const double ucur[], double meascur[], double pcur[])
{
    struct di_simapp *s = simapp;
    struct di_fault_hit hit;
    const double dt = DI_DT;
    double a;

    if (di_fault_enter(DI_FAULT_SIM, ucur, &hit))
        return hit.rc;
    if (s == NULL)
        return DI_ERR_HANDLE;
    if (ucur == NULL || meascur == NULL)
        return DI_ERR_NULL;

    a = ucur[0] / s->mass;
    s->pos += s->vel * dt + 0.5 * a * dt * dt;
    s->vel += a * dt;

    meascur[0] = s->pos;
    meascur[1] = s->vel;
    if (pcur != NULL)
        pcur[0] = s->mass;
    di_fault_poison(&hit, meascur, DI_NY, ucur);
    return DI_OK;
}

emb_size_type getSimParameterCount(emb_simapp simapp)
{
    (void)simapp;
    return DI_NP;
}

emb_size_type getSimStateCount(emb_simapp simapp)
{
    (void)simapp;
    return DI_NX;
}

int getTrueStates(emb_simapp simapp, double xtrue[])
{
    const struct di_simapp *s = simapp;
    struct di_fault_hit hit;
    if (di_fault_enter(DI_FAULT_TRUE_STATES, NULL, &hit))
        return hit.rc;
    if (s == NULL)
        return DI_ERR_HANDLE;
    if (xtrue == NULL)
        return DI_ERR_NULL;
    xtrue[0] = s->pos;
    xtrue[1] = s->vel;
    di_fault_poison(&hit, xtrue, DI_NX, NULL);
    return DI_OK;
}

int getTrueParameters(emb_simapp simapp, double ptrue[])
{
    const struct di_simapp *s = simapp;
    struct di_fault_hit hit;
    if (di_fault_enter(DI_FAULT_TRUE_PARAMETERS, NULL, &hit))
        return hit.rc;
    if (s == NULL)
        return DI_ERR_HANDLE;
    if (ptrue == NULL)
        return DI_ERR_NULL;
    ptrue[0] = s->mass;
    di_fault_poison(&hit, ptrue, DI_NP, NULL);
    return DI_OK;
}
