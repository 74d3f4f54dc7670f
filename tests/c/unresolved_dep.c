/*
 * unresolved_dep.c - TEST PLUGIN, not for users.
 *
 * libunresolved_dep.so: a complete double-integrator-shaped model whose
 * library has a DT_NEEDED entry on libgone_dep.so, a library that is not
 * installed anywhere the loader looks. dlopen must fail ("cannot open shared
 * object file") and the executive must report it as a load error.
 */
#include "EMBOCON_DataTypes.h"

/* Defined in libgone_dep.so (gone_dep.c). */
int gone_dep_state_count(void);

#define MODEL_NP 1
#define MODEL_NX ((emb_size_type)gone_dep_state_count())
#define MODEL_NU 1
#define MODEL_NY 2
#define MODEL_DI_START
#include "const_model.h"

int getStateType(emb_model model, int is_algebraic[])
{
    (void)model;
    is_algebraic[0] = 0;
    is_algebraic[1] = 0;
    return 0;
}

int setParameter(emb_model model, const double p[])
{
    (void)model;
    (void)p;
    return 0;
}

int getDerivatives(emb_model model, const double x[], const double u[], double deriv_resid[],
                   double *objective)
{
    (void)model;
    deriv_resid[0] = x[1];
    deriv_resid[1] = u[0];
    *objective = x[0] * x[0];
    return 0;
}

int getParameterName(emb_model model, int name_idx, char par_name[], size_t maxlen,
                     size_t *reqlen)
{
    (void)model;
    (void)name_idx;
    (void)par_name;
    (void)maxlen;
    (void)reqlen;
    return 3;
}

int getStateName(emb_model model, int name_idx, char x_name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    (void)name_idx;
    (void)x_name;
    (void)maxlen;
    (void)reqlen;
    return 3;
}

int getInputName(emb_model model, int name_idx, char u_name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    (void)name_idx;
    (void)u_name;
    (void)maxlen;
    (void)reqlen;
    return 3;
}

int getOutputName(emb_model model, int name_idx, char y_name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    (void)name_idx;
    (void)y_name;
    (void)maxlen;
    (void)reqlen;
    return 3;
}
