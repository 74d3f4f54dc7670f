/*
 * di_model.c - Model interface of the double-integrator example.
 *
 * The plant is a point mass on a line pushed by a force:
 *     states  x = [pos, vel]       d pos/dt = vel
 *     input   u = [force]          d vel/dt = force / mass
 *     outputs y = [pos_meas, vel_meas] = x
 *     parameter p = [mass], default 1.0
 *     objective pos^2
 *
 * This file is compiled into libdi_model.so and, GEMS-era style, into the
 * optimizer (libdi_opt.so) and the observer (libdi_obs.so) as well, so each
 * of them carries its own copy of the model and asks it for counts and names.
 *
 * createModel returns NULL: that is a valid handle. The model has no
 * per-instance data except the mass, which lives in a static variable, so
 * every model instance of one loaded library shares one mass value.
 *
 * SPDX-License-Identifier: MIT
 */
#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"

#include "di_common.h"

static const char *const di_parameter_names[DI_NP] = {"mass"};
static const char *const di_state_names[DI_NX] = {"pos", "vel"};
static const char *const di_input_names[DI_NU] = {"force"};
static const char *const di_output_names[DI_NY] = {"pos_meas", "vel_meas"};

/* The model's only parameter, shared by all instances of this library copy. */
static double di_mass = DI_MASS_DEFAULT;

emb_model createModel(void)
{
    return NULL; /* a NULL handle is valid: no per-instance data */
}

void freeModel(emb_model model)
{
    (void)model; /* nothing was allocated */
}

emb_size_type getParameterCount(emb_model model)
{
    (void)model;
    return DI_NP;
}

emb_size_type getStateCount(emb_model model)
{
    (void)model;
    return DI_NX;
}

emb_size_type getInputCount(emb_model model)
{
    (void)model;
    return DI_NU;
}

emb_size_type getOutputCount(emb_model model)
{
    (void)model;
    return DI_NY;
}

int getStateType(emb_model model, int is_algebraic[])
{
    (void)model;
    if (is_algebraic == NULL)
        return DI_ERR_NULL;
    is_algebraic[0] = 0; /* pos: differential */
    is_algebraic[1] = 0; /* vel: differential */
    return DI_OK;
}

int setParameter(emb_model model, const double p[])
{
    (void)model;
    if (p == NULL)
        return DI_ERR_NULL;
    if (!isfinite(p[0]) || p[0] <= 0.0)
        return DI_ERR_VALUE; /* the mass must be finite and positive */
    di_mass = p[0];
    return DI_OK;
}

int getInitialInputs(emb_model model, double u0[])
{
    (void)model;
    if (u0 == NULL)
        return DI_ERR_NULL;
    u0[0] = 0.0;
    return DI_OK;
}

int getInitialState(emb_model model, const double u[], const double y[], double x0[])
{
    (void)model;
    (void)u; /* the initial state does not depend on u or y */
    (void)y;
    if (x0 == NULL)
        return DI_ERR_NULL;
    x0[0] = 1.0;
    x0[1] = 0.0;
    return DI_OK;
}

int getDerivatives(emb_model model, const double x[], const double u[], double deriv_resid[],
                   double *objective)
{
    (void)model;
    if (x == NULL || u == NULL || deriv_resid == NULL)
        return DI_ERR_NULL;
    deriv_resid[0] = x[1];
    deriv_resid[1] = u[0] / di_mass;
    if (objective != NULL)
        *objective = x[0] * x[0];
    return DI_OK;
}

int getParameterName(emb_model model, int name_idx, char par_name[], size_t maxlen,
                     size_t *reqlen)
{
    (void)model;
    return di_write_name(di_parameter_names, DI_NP, name_idx, par_name, maxlen, reqlen);
}

int getStateName(emb_model model, int name_idx, char x_name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(di_state_names, DI_NX, name_idx, x_name, maxlen, reqlen);
}

int getInputName(emb_model model, int name_idx, char u_name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(di_input_names, DI_NU, name_idx, u_name, maxlen, reqlen);
}

int getOutputName(emb_model model, int name_idx, char y_name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(di_output_names, DI_NY, name_idx, y_name, maxlen, reqlen);
}
