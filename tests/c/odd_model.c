/*
 * odd_model.c - a double-integrator-shaped model (nx 2, nu 1, ny 2, np 1) whose names and
 * initial values a test chooses through the environment variable ODD_MODEL, a list of
 * words read at each call:
 *
 *   names    names a careless plugin gives: a tab ("pos\tm"), a newline ("vel\nm/s"),
 *            a quote ("pos \"meas\""), a comma ("y,1"), invalid UTF-8 ("force\xff") and
 *            a tab in the parameter ("mass\t(kg)"); otherwise the double integrator's
 *   nan_u0   getInitialInputs writes NaN into u0[0]
 *   inf_x0   getInitialState writes +Inf into x0[1]
 *   dae      getStateType marks vel algebraic (a semi-explicit DAE)
 *
 * Everything else is the double integrator's model: u0 = [0], x0 = [1, 0].
 *
 * SPDX-License-Identifier: MIT
 */
#define _POSIX_C_SOURCE 200809L

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "../../plugins/c-double-integrator/di_common.h" /* DI_NX..., di_write_name */

#define MODEL_NP DI_NP
#define MODEL_NX DI_NX
#define MODEL_NU DI_NU
#define MODEL_NY DI_NY
#include "const_model.h"

static const char *const odd_parameter_names[2][DI_NP] = {{"mass"}, {"mass\t(kg)"}};
static const char *const odd_state_names[2][DI_NX] = {{"pos", "vel"}, {"pos\tm", "vel\nm/s"}};
static const char *const odd_input_names[2][DI_NU] = {{"force"}, {"force\xff"}};
static const char *const odd_output_names[2][DI_NY] = {{"pos_meas", "vel_meas"},
                                                       {"pos \"meas\"", "y,1"}};

/* 1 if ODD_MODEL holds `word`. */
static int odd(const char *word)
{
    const char *v = getenv("ODD_MODEL");
    return v != NULL && strstr(v, word) != NULL;
}

int getInitialInputs(emb_model model, double u0[])
{
    (void)model;
    u0[0] = odd("nan_u0") ? NAN : 0.0;
    return DI_OK;
}

int getInitialState(emb_model model, const double u[], const double y[], double x0[])
{
    (void)model;
    (void)u;
    (void)y;
    x0[0] = 1.0;
    x0[1] = odd("inf_x0") ? INFINITY : 0.0;
    return DI_OK;
}

int getStateType(emb_model model, int is_algebraic[])
{
    (void)model;
    is_algebraic[0] = 0;
    is_algebraic[1] = odd("dae");
    return DI_OK;
}

int getParameterName(emb_model model, int idx, char name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(odd_parameter_names[odd("names")], DI_NP, idx, name, maxlen, reqlen);
}

int getStateName(emb_model model, int idx, char name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(odd_state_names[odd("names")], DI_NX, idx, name, maxlen, reqlen);
}

int getInputName(emb_model model, int idx, char name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(odd_input_names[odd("names")], DI_NU, idx, name, maxlen, reqlen);
}

int getOutputName(emb_model model, int idx, char name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(odd_output_names[odd("names")], DI_NY, idx, name, maxlen, reqlen);
}
