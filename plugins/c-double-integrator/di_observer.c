/*
 * di_observer.c - Observer interface of the double-integrator example:
 * a pass-through, the state estimate is the measurement, x = y.
 *
 * GEMS-era style, libdi_obs.so is built from this file plus its own copy of
 * di_model.c, and asks that model copy for counts and names. The observer
 * owns the model handle passed to createObserver and frees it in
 * freeObserver (specification 5.4). It has no intrinsic parameters.
 *
 * makeObsStep supports the EMB_FAULT fault injection (di_fault.h, README.md).
 *
 * SPDX-License-Identifier: MIT
 */
#define _POSIX_C_SOURCE 200809L

#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"
#include "EMBOCON_ObserverInterface.h"

#include <stdlib.h>

#include "di_common.h"
#include "di_fault.h"

/* The observer instance. */
struct di_observer {
    emb_model model; /* owned: freed by freeObserver */
};

/* An observer context: the data of the last makeObsStep. */
struct di_obs_context {
    double u[DI_NU]; /* controls measured */
    double y[DI_NY]; /* outputs measured */
    double x[DI_NX]; /* state estimated */
};

static emb_model di_obs_model(emb_observer obs)
{
    return obs != NULL ? ((struct di_observer *)obs)->model : NULL;
}

emb_observer createObserver(emb_model model)
{
    struct di_observer *o = malloc(sizeof *o);
    if (o == NULL) {
        freeModel(model); /* we own it, and nobody can free it through NULL */
        return NULL;
    }
    o->model = model;
    return o;
}

void freeObserver(emb_observer obs)
{
    struct di_observer *o = obs;
    if (o == NULL)
        return;
    freeModel(o->model);
    free(o);
}

emb_obs_context initObsContext(emb_observer obs)
{
    struct di_obs_context *c = malloc(sizeof *c);
    if (c == NULL)
        return NULL;
    /* Before the first step the "last" values are the model's initial ones
     * (and y = x for this model). */
    c->y[0] = 0.0;
    c->y[1] = 0.0;
    if (getInitialInputs(di_obs_model(obs), c->u) != 0 ||
        getInitialState(di_obs_model(obs), c->u, c->y, c->x) != 0) {
        free(c);
        return NULL;
    }
    c->y[0] = c->x[0];
    c->y[1] = c->x[1];
    return c;
}

emb_obs_context cloneObsContext(emb_observer obs, emb_obs_context sourceContext)
{
    struct di_obs_context *c;
    (void)obs;
    if (sourceContext == NULL)
        return NULL;
    c = malloc(sizeof *c);
    if (c != NULL)
        *c = *(const struct di_obs_context *)sourceContext;
    return c;
}

void freeObsContext(emb_observer obs, emb_obs_context obsContext)
{
    (void)obs;
    free(obsContext);
}

emb_size_type getObsModelParameterCount(emb_observer obs)
{
    return getParameterCount(di_obs_model(obs));
}

emb_size_type getObsModelStateCount(emb_observer obs)
{
    return getStateCount(di_obs_model(obs));
}

emb_size_type getObsModelInputCount(emb_observer obs)
{
    return getInputCount(di_obs_model(obs));
}

emb_size_type getObsModelOutputCount(emb_observer obs)
{
    return getOutputCount(di_obs_model(obs));
}

int getObsModelStateType(emb_observer obs, int is_algebraic[])
{
    return getStateType(di_obs_model(obs), is_algebraic);
}

int setObsModelParameter(emb_observer obs, emb_obs_context obs_context, const double p[],
                         const int p_flag[])
{
    (void)obs_context;
    (void)p_flag; /* the pass-through does not estimate parameters */
    return setParameter(di_obs_model(obs), p);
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
    return DI_OK; /* accepted and ignored, as the specification allows */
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
    return DI_OK; /* no parameters: nothing to set */
}

int makeObsStep(emb_observer obs, emb_obs_context obs_context, const double ucur[],
                const double ycur[], const double xprev[], double xcur[])
{
    struct di_obs_context *c = obs_context;
    struct di_fault_hit hit;
    emb_size_type nx;
    emb_size_type nu;
    emb_size_type ny;
    emb_size_type i;

    (void)xprev; /* a pass-through has no memory */
    if (di_fault_enter(DI_FAULT_OBS, ycur, &hit))
        return hit.rc;
    if (ucur == NULL || ycur == NULL || xcur == NULL)
        return DI_ERR_NULL;

    nx = getObsModelStateCount(obs);
    nu = getObsModelInputCount(obs);
    ny = getObsModelOutputCount(obs);
    for (i = 0; i < nx; i++)
        xcur[i] = ycur[i];
    di_fault_poison(&hit, xcur, DI_NX, ycur);

    if (c != NULL) {
        for (i = 0; i < nu; i++)
            c->u[i] = ucur[i];
        for (i = 0; i < ny; i++)
            c->y[i] = ycur[i];
        for (i = 0; i < nx; i++)
            c->x[i] = xcur[i];
    }
    return DI_OK;
}

int getObsStepDetails(emb_observer obs, emb_obs_context obs_context, emb_size_type pastHor,
                      emb_size_type *actHor, double uPast[], double yPast[], double xPast[])
{
    const struct di_obs_context *c = obs_context;
    struct di_fault_hit hit;
    (void)obs;
    if (di_fault_enter(DI_FAULT_OBS_DETAILS, NULL, &hit))
        return hit.rc;
    if (actHor == NULL)
        return DI_ERR_NULL;
    if (c == NULL) {
        *actHor = 0;
        return uPast != NULL || yPast != NULL || xPast != NULL ? DI_NOT_AVAILABLE : DI_OK;
    }
    *actHor = 1; /* only the current sample */
    if (pastHor == 0)
        return DI_OK;
    if (uPast != NULL)
        uPast[0] = c->u[0];
    if (yPast != NULL) {
        yPast[0] = c->y[0];
        yPast[1] = c->y[1];
    }
    if (xPast != NULL) {
        xPast[0] = c->x[0];
        xPast[1] = c->x[1];
    }
    di_fault_poison(&hit, uPast, (unsigned long)pastHor * DI_NU, NULL);
    return DI_OK;
}

int getObsModelParameterName(emb_observer obs, int name_idx, char par_name[], size_t maxlen,
                             size_t *reqlen)
{
    return getParameterName(di_obs_model(obs), name_idx, par_name, maxlen, reqlen);
}

int getObsModelStateName(emb_observer obs, int name_idx, char x_name[], size_t maxlen,
                         size_t *reqlen)
{
    return getStateName(di_obs_model(obs), name_idx, x_name, maxlen, reqlen);
}

int getObsModelInputName(emb_observer obs, int name_idx, char u_name[], size_t maxlen,
                         size_t *reqlen)
{
    return getInputName(di_obs_model(obs), name_idx, u_name, maxlen, reqlen);
}

int getObsModelOutputName(emb_observer obs, int name_idx, char y_name[], size_t maxlen,
                          size_t *reqlen)
{
    return getOutputName(di_obs_model(obs), name_idx, y_name, maxlen, reqlen);
}

int getObsParameterName(emb_observer obs, int name_idx, char par_name[], size_t maxlen,
                        size_t *reqlen)
{
    (void)obs;
    (void)par_name;
    (void)maxlen;
    (void)reqlen;
    (void)name_idx;
    return DI_ERR_INDEX; /* no observer parameters: every index is out of range */
}
