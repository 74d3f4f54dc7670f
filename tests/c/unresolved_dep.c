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
#define MODEL_ODE
#include "const_model.h"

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

MODEL_NO_NAMES(getParameterName)

MODEL_NO_NAMES(getStateName)

MODEL_NO_NAMES(getInputName)

MODEL_NO_NAMES(getOutputName)
