/*
 * badcount_obs.c - TEST PLUGIN, not for users.
 *
 * libbadcount_obs.so: like the double-integrator pass-through observer
 * (nu = 1, ny = 2, np = 1, no observer parameters) but it reports 3 states
 * instead of 2. Setup must refuse it against the DI optimizer and model
 * (2 states), naming both plugins and both numbers.
 */
#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ObserverInterface.h"

#include <string.h>

#define BAD_NX 3

static int write_name(const char *name, char buf[], size_t maxlen, size_t *reqlen)
{
    size_t len = strlen(name);
    size_t n = len < maxlen ? len : maxlen - 1;
    if (reqlen != NULL)
        *reqlen = len + 1;
    if (maxlen == 0)
        return 0;
    memcpy(buf, name, n);
    buf[n] = '\0';
    return 0;
}

emb_observer createObserver(emb_model model)
{
    return model;
}

void freeObserver(emb_observer obs)
{
    (void)obs;
}

emb_obs_context initObsContext(emb_observer obs)
{
    (void)obs;
    return NULL;
}

emb_obs_context cloneObsContext(emb_observer obs, emb_obs_context sourceContext)
{
    (void)obs;
    return sourceContext;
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
    return BAD_NX; /* the deliberate mismatch */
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

int getObsModelStateType(emb_observer obs, int is_algebraic[])
{
    int i;
    (void)obs;
    for (i = 0; i < BAD_NX; i++)
        is_algebraic[i] = 0;
    return 0;
}

int setObsModelParameter(emb_observer obs, emb_obs_context obs_context, const double p[],
                         const int p_flag[])
{
    (void)obs;
    (void)obs_context;
    (void)p;
    (void)p_flag;
    return 0;
}

int setObsModelParameterUncertainty(emb_observer obs, const int uncType[],
                                    const double lower[], const double upper[],
                                    const double cov[])
{
    (void)obs;
    (void)uncType;
    (void)lower;
    (void)upper;
    (void)cov;
    return 0;
}

emb_size_type getObsParameterCount(emb_observer obs)
{
    (void)obs;
    return 0;
}

int setObsParameter(emb_observer obs, emb_obs_context obs_context, const double obsp[])
{
    (void)obs;
    (void)obs_context;
    (void)obsp;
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
    xcur[2] = 0.0; /* no measurement for the extra state */
    return 0;
}

int getObsStepDetails(emb_observer obs, emb_obs_context obs_context, emb_size_type pastHor,
                      emb_size_type *actHor, double uPast[], double yPast[], double xPast[])
{
    (void)obs;
    (void)obs_context;
    (void)pastHor;
    (void)uPast;
    (void)yPast;
    (void)xPast;
    *actHor = 0;
    return 1;
}

int getObsModelParameterName(emb_observer obs, int name_idx, char par_name[], size_t maxlen,
                             size_t *reqlen)
{
    (void)obs;
    return name_idx == 0 ? write_name("mass", par_name, maxlen, reqlen) : 3;
}

int getObsModelStateName(emb_observer obs, int name_idx, char x_name[], size_t maxlen,
                         size_t *reqlen)
{
    static const char *const names[BAD_NX] = {"pos", "vel", "extra"};
    (void)obs;
    if (name_idx < 0 || name_idx >= BAD_NX)
        return 3;
    return write_name(names[name_idx], x_name, maxlen, reqlen);
}

int getObsModelInputName(emb_observer obs, int name_idx, char u_name[], size_t maxlen,
                         size_t *reqlen)
{
    (void)obs;
    return name_idx == 0 ? write_name("force", u_name, maxlen, reqlen) : 3;
}

int getObsModelOutputName(emb_observer obs, int name_idx, char y_name[], size_t maxlen,
                          size_t *reqlen)
{
    (void)obs;
    if (name_idx == 0)
        return write_name("pos_meas", y_name, maxlen, reqlen);
    if (name_idx == 1)
        return write_name("vel_meas", y_name, maxlen, reqlen);
    return 3;
}

int getObsParameterName(emb_observer obs, int name_idx, char par_name[], size_t maxlen,
                        size_t *reqlen)
{
    (void)obs;
    (void)name_idx;
    (void)par_name;
    (void)maxlen;
    (void)reqlen;
    return 3;
}
