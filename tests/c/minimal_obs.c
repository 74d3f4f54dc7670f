/*
 * minimal_obs.c - TEST PLUGIN, not for users.
 *
 * libminimal_obs.so: a pass-through observer (x = y) for the double
 * integrator (nx = 2, nu = 1, ny = 2, np = 1, no observer parameters) that
 * implements only the functions the cycle requires:
 *     createObserver, freeObserver, initObsContext, freeObsContext,
 *     getObsModelParameterCount, getObsModelStateCount,
 *     getObsModelInputCount, getObsModelOutputCount,
 *     getObsParameterCount, makeObsStep.
 * Every optional function is absent: getObsModelStateType, the five name
 * functions, getObsStepDetails, cloneObsContext, setObsParameter,
 * setObsModelParameter and setObsModelParameterUncertainty. A run with it
 * must work, with default names and the optional calls skipped.
 */
#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ObserverInterface.h"

emb_observer createObserver(emb_model model)
{
    return model; /* no data of its own; the model handle is NULL here */
}

void freeObserver(emb_observer obs)
{
    (void)obs;
}

emb_obs_context initObsContext(emb_observer obs)
{
    (void)obs;
    return NULL; /* stateless: a NULL context is valid */
}

void freeObsContext(emb_observer obs, emb_obs_context obsContext)
{
    (void)obs;
    (void)obsContext;
}

emb_size_type getObsModelParameterCount(emb_observer obs)
{
    (void)obs;
    return 1;
}

emb_size_type getObsModelStateCount(emb_observer obs)
{
    (void)obs;
    return 2;
}

emb_size_type getObsModelInputCount(emb_observer obs)
{
    (void)obs;
    return 1;
}

emb_size_type getObsModelOutputCount(emb_observer obs)
{
    (void)obs;
    return 2;
}

emb_size_type getObsParameterCount(emb_observer obs)
{
    (void)obs;
    return 0;
}

int makeObsStep(emb_observer obs, emb_obs_context obs_context, const double ucur[],
                const double ycur[], const double xprev[], double xcur[])
{
    (void)obs;
    (void)obs_context;
    (void)ucur;
    (void)xprev;
    xcur[0] = ycur[0];
    xcur[1] = ycur[1];
    return 0;
}
