/*
 * public_crane_model.c - Model interface of the public EMBOCON crane example, the crane
 * that the public ACADO crane optimizer (libOptimizer_CraneExample_Acado) was generated for.
 *
 * The public repository's Model_CraneExample has this crane's counts but a getDerivatives
 * that writes nothing, and its plant needs an old SUNDIALS. This file writes the same
 * equations (those of the public example's plant, a laboratory crane with velocity-controlled
 * drives) so that, through libembocon_model_sim.so, it is also the plant of the ACADO run of
 * scripts/bench-baselines.sh. Built by scripts/build-acado-crane.sh; nothing else uses it.
 *
 *     states  x = [x_C, x_L, v_C, v_L, theta, omega, u_C, u_L]   (the optimizer's order)
 *             cart position m, cable length m, their velocities m/s, cable deflection rad,
 *             its rate rad/s, the cart and winch controller voltages V
 *     inputs  u = [u_CR, u_LR]   rates of the two voltages, V/s
 *     outputs y = x              (the public example measures every state), named x_C_meas ...
 *
 *     x_C' = v_C                 v_C' = -v_C / tau_C + A_C / tau_C * u_C
 *     x_L' = v_L                 v_L' = -v_L / tau_L + A_L / tau_L * u_L
 *     theta' = omega             omega' = -(g sin(theta) + v_C' cos(theta) + 2 v_L omega) / x_L
 *     u_C' = u_CR                u_L' = u_LR
 *
 * with A_C = 0.047418203070092 m/s/V, tau_C = 0.012790605943772 s, A_L = 0.034087337273386
 * m/s/V, tau_L = 0.024695192379264 s, g = 9.81 m/s^2 (the public plant's constants; its
 * damping is 0). The initial state is the public example's: cable 0.75 m, swing rate pi/4.
 *
 * SPDX-License-Identifier: MIT
 */
#include <math.h>
#include <stddef.h>

#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"

/* di_write_name and the return codes DI_OK, DI_ERR_*: the C example's helpers, all inline. */
#include "di_common.h"

#define PC_NX 8
#define PC_NU 2
#define PC_NY 8


static const double pc_g = 9.81;
static const double pc_a_c = 0.047418203070092;
static const double pc_tau_c = 0.012790605943772;
static const double pc_a_l = 0.034087337273386;
static const double pc_tau_l = 0.024695192379264;

static const char *const pc_state_names[PC_NX] = {"x_C", "x_L", "v_C", "v_L",
                                                  "theta", "omega", "u_C", "u_L"};
static const char *const pc_input_names[PC_NU] = {"u_CR", "u_LR"};
static const char *const pc_output_names[PC_NY] = {"x_C_meas", "x_L_meas", "v_C_meas",
                                                   "v_L_meas", "theta_meas", "omega_meas",
                                                   "u_C_meas", "u_L_meas"};

emb_model createModel(void)
{
    return NULL; /* a NULL handle is valid: the model has no per-instance data */
}

void freeModel(emb_model model)
{
    (void)model;
}

emb_size_type getParameterCount(emb_model model)
{
    (void)model;
    return 0;
}

emb_size_type getStateCount(emb_model model)
{
    (void)model;
    return PC_NX;
}

emb_size_type getInputCount(emb_model model)
{
    (void)model;
    return PC_NU;
}

emb_size_type getOutputCount(emb_model model)
{
    (void)model;
    return PC_NY;
}

int getStateType(emb_model model, int is_algebraic[])
{
    (void)model;
    if (is_algebraic == NULL)
        return DI_ERR_NULL;
    for (int i = 0; i < PC_NX; i++)
        is_algebraic[i] = 0;
    return DI_OK;
}

int setParameter(emb_model model, const double p[])
{
    (void)model;
    (void)p; /* no parameters */
    return DI_OK;
}

int getInitialInputs(emb_model model, double u0[])
{
    (void)model;
    if (u0 == NULL)
        return DI_ERR_NULL;
    u0[0] = 0.0;
    u0[1] = 0.0;
    return DI_OK;
}

int getInitialState(emb_model model, const double u[], const double y[], double x0[])
{
    (void)model;
    (void)u;
    (void)y;
    if (x0 == NULL)
        return DI_ERR_NULL;
    for (int i = 0; i < PC_NX; i++)
        x0[i] = 0.0;
    x0[1] = 0.75;                 /* x_L */
    x0[5] = 3.14159265359 / 4.0; /* omega */
    return DI_OK;
}

int getDerivatives(emb_model model, const double x[], const double u[], double deriv_resid[],
                   double *objective)
{
    (void)model;
    if (x == NULL || u == NULL || deriv_resid == NULL)
        return DI_ERR_NULL;
    if (!(x[1] > 0.0))
        return DI_ERR_VALUE; /* the cable length divides */
    double cart_acc = -x[2] / pc_tau_c + pc_a_c / pc_tau_c * x[6];
    deriv_resid[0] = x[2];
    deriv_resid[1] = x[3];
    deriv_resid[2] = cart_acc;
    deriv_resid[3] = -x[3] / pc_tau_l + pc_a_l / pc_tau_l * x[7];
    deriv_resid[4] = x[5];
    deriv_resid[5] = -(pc_g * sin(x[4]) + cart_acc * cos(x[4]) + 2.0 * x[3] * x[5]) / x[1];
    deriv_resid[6] = u[0];
    deriv_resid[7] = u[1];
    if (objective != NULL)
        *objective = 0.0;
    return DI_OK;
}

int getParameterName(emb_model model, int name_idx, char par_name[], size_t maxlen,
                     size_t *reqlen)
{
    (void)model;
    return di_write_name(NULL, 0, name_idx, par_name, maxlen, reqlen);
}

int getStateName(emb_model model, int name_idx, char x_name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(pc_state_names, PC_NX, name_idx, x_name, maxlen, reqlen);
}

int getInputName(emb_model model, int name_idx, char u_name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(pc_input_names, PC_NU, name_idx, u_name, maxlen, reqlen);
}

int getOutputName(emb_model model, int name_idx, char y_name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(pc_output_names, PC_NY, name_idx, y_name, maxlen, reqlen);
}
