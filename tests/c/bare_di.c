/*
 * bare_di.c - the double integrator's model and simulation with only the
 * functions the cycle requires (tests/c/README.md): no name functions, no
 * state type, no setParameter, no getDerivatives, no true states or
 * parameters. One library for the model role, the simulation role, or both,
 * next to the DI optimizer and observer: the counts are the DI's (nx 2, nu 1,
 * ny 2, np 1) and the plant is the DI's (same start, same integration), so a
 * run gives the DI's numbers under GEMS's default names (x_0, y_0, u_0, p_0)
 * and without true values.
 *
 * SPDX-License-Identifier: MIT
 */
#include "EMBOCON_DataTypes.h"
#include "EMBOCON_SimulationApplicationInterface.h"

#include <stdlib.h>

/* The double integrator's counts and constants (as plugins/c-double-integrator). */
#define DI_NX 2
#define DI_NU 1
#define DI_NY 2
#define DI_NP 1
#define DI_MASS 1.0
#define DI_DT 0.01

/* Model: no data; createModel's NULL is a valid handle. */
#define MODEL_NP DI_NP
#define MODEL_NX DI_NX
#define MODEL_NU DI_NU
#define MODEL_NY DI_NY
#define MODEL_DI_START
#include "const_model.h"

/* Simulation: the DI plant. */
struct bare_sim {
    double pos;
    double vel;
};

emb_simapp createSimApp(void) { return calloc(1, sizeof(struct bare_sim)); }
void freeSimApp(emb_simapp simapp) { free(simapp); }

void initSimApp(emb_simapp simapp)
{
    struct bare_sim *s = simapp;
    s->pos = 1.0;
    s->vel = 0.0;
}

int makeSimStep(emb_simapp simapp, const double ucur[], double meascur[], double pcur[])
{
    struct bare_sim *s = simapp;
    const double dt = DI_DT;
    const double a = ucur[0] / DI_MASS;
    s->pos += s->vel * dt + 0.5 * a * dt * dt;
    s->vel += a * dt;
    meascur[0] = s->pos;
    meascur[1] = s->vel;
    pcur[0] = DI_MASS;
    return 0;
}

emb_size_type getSimParameterCount(emb_simapp simapp) { (void)simapp; return DI_NP; }
emb_size_type getSimStateCount(emb_simapp simapp) { (void)simapp; return DI_NX; }
