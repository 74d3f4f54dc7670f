/*
 * di_optimizer.c - Optimizer interface of the double-integrator example:
 * a linear state feedback
 *     force = -(kp * pos + kd * vel),   kp = 2, kd = 3 by default.
 *
 * GEMS-era style, libdi_opt.so is built from this file plus its own copy of
 * di_model.c, and asks that model copy for counts and names. The optimizer
 * owns the model handle passed to createOptimizer and frees it in
 * freeOptimizer (specification 5.3).
 *
 * makeOptStep supports the EMB_FAULT fault injection (di_fault.h, README.md).
 *
 * SPDX-License-Identifier: MIT
 */
#define _POSIX_C_SOURCE 200809L

#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"
#include "EMBOCON_OptimizerInterface.h"

#include <stdlib.h>

#include "di_common.h"
#include "di_fault.h"

#define DI_NOPTP 2 /* kp, kd */

static const char *const di_opt_parameter_names[DI_NOPTP] = {"kp", "kd"};

/* The optimizer instance. */
struct di_optimizer {
    emb_model model; /* owned: freed by freeOptimizer */
    double kp;
    double kd;
};

/* An optimizer context: what the last makeOptStep computed. */
struct di_opt_context {
    double u[DI_NU]; /* last controls returned */
    double x[DI_NX]; /* state they were computed from */
};

static emb_model di_opt_model(emb_optimizer optim)
{
    return optim != NULL ? ((struct di_optimizer *)optim)->model : NULL;
}

emb_optimizer createOptimizer(emb_model model)
{
    struct di_optimizer *o = malloc(sizeof *o);
    if (o == NULL) {
        freeModel(model); /* we own it, and nobody can free it through NULL */
        return NULL;
    }
    o->model = model;
    o->kp = DI_KP_DEFAULT;
    o->kd = DI_KD_DEFAULT;
    return o;
}

void freeOptimizer(emb_optimizer optim)
{
    struct di_optimizer *o = optim;
    if (o == NULL)
        return;
    freeModel(o->model);
    free(o);
}

emb_opt_context initOptContext(emb_optimizer optim)
{
    static const double y_zero[DI_NY] = {0.0, 0.0};
    struct di_opt_context *c = malloc(sizeof *c);
    if (c == NULL)
        return NULL;
    /* Before the first step the "last" values are the model's initial ones. */
    if (getInitialInputs(di_opt_model(optim), c->u) != 0 ||
        getInitialState(di_opt_model(optim), c->u, y_zero, c->x) != 0) {
        free(c);
        return NULL;
    }
    return c;
}

emb_opt_context cloneOptContext(emb_optimizer optim, emb_opt_context sourceContext)
{
    struct di_opt_context *c;
    (void)optim;
    if (sourceContext == NULL)
        return NULL;
    c = malloc(sizeof *c);
    if (c != NULL)
        *c = *(const struct di_opt_context *)sourceContext;
    return c;
}

void freeOptContext(emb_optimizer optim, emb_opt_context optContext)
{
    (void)optim;
    free(optContext);
}

emb_size_type getOptModelParameterCount(emb_optimizer optim)
{
    return getParameterCount(di_opt_model(optim));
}

emb_size_type getOptModelStateCount(emb_optimizer optim)
{
    return getStateCount(di_opt_model(optim));
}

emb_size_type getOptModelInputCount(emb_optimizer optim)
{
    return getInputCount(di_opt_model(optim));
}

emb_size_type getOptModelOutputCount(emb_optimizer optim)
{
    return getOutputCount(di_opt_model(optim));
}

int getOptModelStateType(emb_optimizer optim, int is_algebraic[])
{
    return getStateType(di_opt_model(optim), is_algebraic);
}

int setOptModelParameter(emb_optimizer optim, emb_opt_context opt_context, const double p[],
                         const int p_flag[])
{
    (void)opt_context;
    (void)p_flag; /* the feedback law does not estimate parameters */
    return setParameter(di_opt_model(optim), p);
}

int setOptModelParameterUncertainty(emb_optimizer optim, const int uncType[],
                                    const double lower[], const double upper[],
                                    const double cov[])
{
    (void)optim;
    (void)uncType;
    (void)lower;
    (void)upper;
    (void)cov;
    return DI_OK; /* accepted and ignored, as the specification allows */
}

emb_size_type getOptParameterCount(emb_optimizer optim)
{
    (void)optim;
    return DI_NOPTP;
}

int setOptParameter(emb_optimizer optim, emb_opt_context opt_context, const double optp[])
{
    struct di_optimizer *o = optim;
    (void)opt_context; /* the gains belong to the optimizer, not to a context */
    if (o == NULL)
        return DI_ERR_HANDLE;
    if (optp == NULL)
        return DI_ERR_NULL;
    if (!isfinite(optp[0]) || !isfinite(optp[1]))
        return DI_ERR_VALUE;
    o->kp = optp[0];
    o->kd = optp[1];
    return DI_OK;
}

int makeOptStep(emb_optimizer optim, emb_opt_context opt_context, const double xcur[],
                const double uprev[], double ucur[])
{
    struct di_optimizer *o = optim;
    struct di_opt_context *c = opt_context;
    struct di_fault_hit hit;

    (void)uprev; /* a static feedback does not need the previous controls */
    if (di_fault_enter(DI_FAULT_OPT, xcur, &hit))
        return hit.rc;
    if (o == NULL)
        return DI_ERR_HANDLE;
    if (xcur == NULL || ucur == NULL)
        return DI_ERR_NULL;

    ucur[0] = -(o->kp * xcur[0] + o->kd * xcur[1]);
    di_fault_poison(&hit, ucur, DI_NU, xcur);

    if (c != NULL) {
        c->u[0] = ucur[0];
        c->x[0] = xcur[0];
        c->x[1] = xcur[1];
    }
    return DI_OK;
}

int getOptStepDetails(emb_optimizer optim, emb_opt_context opt_context, emb_size_type predHor,
                      emb_size_type *actHor, double uPredict[], double yPredict[],
                      double xPredict[])
{
    const struct di_opt_context *c = opt_context;
    struct di_fault_hit hit;
    (void)optim;
    if (di_fault_enter(DI_FAULT_OPT_DETAILS, NULL, &hit))
        return hit.rc;
    if (actHor == NULL)
        return DI_ERR_NULL;
    if (c == NULL) {
        *actHor = 0;
        return uPredict != NULL || yPredict != NULL || xPredict != NULL ? DI_NOT_AVAILABLE
                                                                         : DI_OK;
    }
    *actHor = 1; /* a static feedback predicts one sample: the current one */
    if (predHor == 0)
        return DI_OK;
    if (uPredict != NULL)
        uPredict[0] = c->u[0];
    if (yPredict != NULL) { /* y = x for this model */
        yPredict[0] = c->x[0];
        yPredict[1] = c->x[1];
    }
    if (xPredict != NULL) {
        xPredict[0] = c->x[0];
        xPredict[1] = c->x[1];
    }
    di_fault_poison(&hit, uPredict, (unsigned long)predHor * DI_NU, NULL);
    return DI_OK;
}

int getOptModelParameterName(emb_optimizer optim, int name_idx, char par_name[], size_t maxlen,
                             size_t *reqlen)
{
    return getParameterName(di_opt_model(optim), name_idx, par_name, maxlen, reqlen);
}

int getOptModelStateName(emb_optimizer optim, int name_idx, char x_name[], size_t maxlen,
                         size_t *reqlen)
{
    return getStateName(di_opt_model(optim), name_idx, x_name, maxlen, reqlen);
}

int getOptModelInputName(emb_optimizer optim, int name_idx, char u_name[], size_t maxlen,
                         size_t *reqlen)
{
    return getInputName(di_opt_model(optim), name_idx, u_name, maxlen, reqlen);
}

int getOptModelOutputName(emb_optimizer optim, int name_idx, char y_name[], size_t maxlen,
                          size_t *reqlen)
{
    return getOutputName(di_opt_model(optim), name_idx, y_name, maxlen, reqlen);
}

int getOptParameterName(emb_optimizer optim, int name_idx, char par_name[], size_t maxlen,
                        size_t *reqlen)
{
    (void)optim;
    return di_write_name(di_opt_parameter_names, DI_NOPTP, name_idx, par_name, maxlen, reqlen);
}
