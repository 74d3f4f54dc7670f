/*
 * huge_model.c - TEST PLUGIN, not for users.
 *
 * libhuge_model.so: a model whose getStateCount returns 2,000,000 (nu = 1,
 * ny = 2, np = 0). Setup must refuse such an absurd count before it
 * allocates anything from it.
 */
#include <stdio.h>

#define HUGE_NX 2000000u

#define MODEL_NP 0
#define MODEL_NX HUGE_NX
#define MODEL_NU 1
#define MODEL_NY 2
#define MODEL_ODE
#include "const_model.h"

int setParameter(emb_model model, const double p[])
{
    (void)model;
    (void)p;
    return 0;
}

int getInitialInputs(emb_model model, double u0[])
{
    (void)model;
    u0[0] = 0.0;
    return 0;
}

int getInitialState(emb_model model, const double u[], const double y[], double x0[])
{
    emb_size_type i;
    (void)model;
    (void)u;
    (void)y;
    for (i = 0; i < HUGE_NX; i++)
        x0[i] = 0.0;
    return 0;
}

int getDerivatives(emb_model model, const double x[], const double u[], double deriv_resid[],
                   double *objective)
{
    emb_size_type i;
    (void)model;
    (void)x;
    (void)u;
    for (i = 0; i < HUGE_NX; i++)
        deriv_resid[i] = 0.0;
    *objective = 0.0;
    return 0;
}

MODEL_NO_NAMES(getParameterName) /* no parameters */

int getStateName(emb_model model, int name_idx, char x_name[], size_t maxlen, size_t *reqlen)
{
    char name[16];
    int len;
    (void)model;
    if (name_idx < 0 || (emb_size_type)name_idx >= HUGE_NX)
        return 3;
    len = sprintf(name, "s%d", name_idx);
    if (reqlen != NULL)
        *reqlen = (size_t)len + 1;
    if (maxlen > 0) {
        size_t n = (size_t)len < maxlen ? (size_t)len : maxlen - 1;
        size_t i;
        for (i = 0; i < n; i++)
            x_name[i] = name[i];
        x_name[n] = '\0';
    }
    return 0;
}

MODEL_NO_NAMES(getInputName) /* names are optional: fall back to defaults */

MODEL_NO_NAMES(getOutputName)
