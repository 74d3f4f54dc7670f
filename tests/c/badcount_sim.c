/*
 * badcount_sim.c - TEST PLUGIN, not for users.
 *
 * libbadcount_sim.so: like the double-integrator simulation (start (1, 0),
 * mass 1, dt 0.01, meascur = [pos, vel], pcur = [mass]) but
 * getSimStateCount returns 3 instead of 2. Setup must refuse it against the
 * DI model, naming both plugins and both numbers.
 */
#include "EMBOCON_DataTypes.h"
#include "EMBOCON_SimulationApplicationInterface.h"

#include <stdlib.h>

struct sim {
    double pos;
    double vel;
    double mass;
};

emb_simapp createSimApp(void)
{
    struct sim *s = malloc(sizeof *s);
    if (s != NULL) {
        s->pos = 1.0;
        s->vel = 0.0;
        s->mass = 1.0;
    }
    return s;
}

void freeSimApp(emb_simapp simapp)
{
    free(simapp);
}

void initSimApp(emb_simapp simapp)
{
    struct sim *s = simapp;
    if (s != NULL) {
        s->pos = 1.0;
        s->vel = 0.0;
        s->mass = 1.0;
    }
}

int makeSimStep(emb_simapp simapp, const double ucur[], double meascur[], double pcur[])
{
    struct sim *s = simapp;
    const double dt = 0.01;
    double a;
    if (s == NULL)
        return 5;
    a = ucur[0] / s->mass;
    s->pos += s->vel * dt + 0.5 * a * dt * dt;
    s->vel += a * dt;
    meascur[0] = s->pos;
    meascur[1] = s->vel;
    pcur[0] = s->mass;
    return 0;
}

emb_size_type getSimParameterCount(emb_simapp simapp)
{
    (void)simapp;
    return 1;
}

emb_size_type getSimStateCount(emb_simapp simapp)
{
    (void)simapp;
    return 3; /* the deliberate mismatch: the model has 2 states */
}

int getTrueStates(emb_simapp simapp, double xtrue[])
{
    const struct sim *s = simapp;
    if (s == NULL)
        return 5;
    xtrue[0] = s->pos;
    xtrue[1] = s->vel;
    xtrue[2] = 0.0;
    return 0;
}

int getTrueParameters(emb_simapp simapp, double ptrue[])
{
    const struct sim *s = simapp;
    if (s == NULL)
        return 5;
    ptrue[0] = s->mass;
    return 0;
}
