/*
 * gems_era_fixture.c - TEST FIXTURE, not for users.
 *
 * Written the way GEMS-era plugins are (compare the public crane example):
 * it includes the data-types header and the interface headers with quotes,
 * relies on the interface headers for malloc/free and size_t, defines
 * createModel and createSimApp with empty parentheses, returns emb_size_type
 * counts, returns the model handle as its optimizer handle and walks names
 * character by character. It must compile unchanged against include/ as C99
 * (gcc -std=c99 -Wall -Werror -pedantic) and as C++ (g++ -x c++).
 */
#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"
#include "EMBOCON_OptimizerInterface.h"
#include "EMBOCON_ObserverInterface.h"
#include "EMBOCON_SimulationApplicationInterface.h"

/* A model with its data in a struct, allocated with the header's malloc. */
typedef struct {
    double gain;
} fixture_model;

emb_model createModel()
{
    fixture_model *m = (fixture_model *)malloc(sizeof(fixture_model));
    if (m != 0)
        m->gain = 1.0;
    return m;
}

void freeModel(emb_model model)
{
    free(model);
}

emb_size_type getParameterCount(emb_model model)
{
    return 1;
}

emb_size_type getStateCount(emb_model model)
{
    return 2;
}

emb_size_type getInputCount(emb_model model)
{
    return 1;
}

emb_size_type getOutputCount(emb_model model)
{
    return 2;
}

int setParameter(emb_model model, const double p[])
{
    ((fixture_model *)model)->gain = p[0];
    return 0;
}

int getStateName(emb_model model, int name_idx, char x_name[], size_t maxlen, size_t *reqlen)
{
    char stateNames[2][4] = {"x_1", "x_2"};
    unsigned int i = 0;
    while (stateNames[name_idx][i] != '\0')
    {
        i++;
    }
    *reqlen = i + 1;
    if (maxlen >= *reqlen)
    {
        for (i = 0; i < *reqlen; i++)
        {
            x_name[i] = stateNames[name_idx][i];
        }
    }
    else if (maxlen != 0)
    {
        for (i = 0; i < maxlen - 1; i++)
        {
            x_name[i] = stateNames[name_idx][i];
        }
        x_name[maxlen - 1] = '\0';
    }
    return 0;
}

/* An optimizer that hands back the model handle as its own handle. */
emb_optimizer createOptimizer(emb_model model)
{
    return model;
}

emb_size_type getOptModelStateCount(emb_optimizer optim)
{
    emb_size_type nx = getStateCount(optim);
    return nx;
}

int getOptModelStateType(emb_optimizer optim, int is_algebraic[])
{
    is_algebraic = 0;
    return 0;
}

int makeOptStep(emb_optimizer optim, emb_opt_context opt_context, const double xcur[], const double uprev[], double ucur[])
{
    unsigned int i;
    emb_size_type nx = getOptModelStateCount(optim);
    ucur[0] = 0;
    for (i = 0; i < nx; i++)
    {
        ucur[0] -= ((fixture_model *)optim)->gain * xcur[i];
    }
    return 0;
}

int getOptStepDetails(emb_optimizer optim, emb_opt_context opt_context, emb_size_type predHor, emb_size_type *actHor, double uPredict[], double yPredict[], double xPredict[])
{
    return 1; /* no extra details available */
}

/* An observer without a handle of its own. */
emb_observer createObserver(emb_model model)
{
    return model;
}

emb_size_type getObsParameterCount(emb_observer obs)
{
    return 0;
}

/* A simulation with no state at all. */
emb_simapp createSimApp()
{
    return 0;
}

emb_size_type getSimStateCount(emb_simapp simapp)
{
    return 2;
}

int getTrueStates(emb_simapp simapp, double xtrue[])
{
    return 1; /* not available */
}

int testfct(int i)
{
    return i;
}
