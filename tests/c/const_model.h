/*
 * const_model.h - TEST PLUGIN SOURCE, not for users.
 *
 * The Model interface's boilerplate of the test models that have no data of
 * their own: createModel returns NULL (a valid handle), freeModel frees
 * nothing, and the four counts are constants. As with pass_obs.h, each source
 * that includes it sets its numbers first and includes it once:
 *
 *   MODEL_NP, MODEL_NX, MODEL_NU, MODEL_NY  the counts (any C expression)
 *   MODEL_DI_START                          also define the double
 *                                           integrator's getInitialInputs
 *                                           (u0 = [0]) and getInitialState
 *                                           (x0 = [1, 0])
 *   MODEL_ODE                               also define getStateType: every
 *                                           state differential
 *
 * and MODEL_NO_NAMES(getInputName) writes a name function without names:
 * every index is out of range (3), so the executive uses its default names.
 *
 * Used by bare_di.c, huge_model.c, odd_model.c, unresolved_dep.c, zero_io.c.
 */
#ifndef CONST_MODEL_H
#define CONST_MODEL_H

#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"

#if !defined(MODEL_NP) || !defined(MODEL_NX) || !defined(MODEL_NU) || !defined(MODEL_NY)
#error "define MODEL_NP, MODEL_NX, MODEL_NU and MODEL_NY before including const_model.h"
#endif

emb_model createModel(void)
{
    return NULL;
}

void freeModel(emb_model model)
{
    (void)model;
}

emb_size_type getParameterCount(emb_model model)
{
    (void)model;
    return MODEL_NP;
}

emb_size_type getStateCount(emb_model model)
{
    (void)model;
    return MODEL_NX;
}

emb_size_type getInputCount(emb_model model)
{
    (void)model;
    return MODEL_NU;
}

emb_size_type getOutputCount(emb_model model)
{
    (void)model;
    return MODEL_NY;
}

#ifdef MODEL_DI_START
int getInitialInputs(emb_model model, double u0[])
{
    (void)model;
    u0[0] = 0.0;
    return 0;
}

int getInitialState(emb_model model, const double u[], const double y[], double x0[])
{
    (void)model;
    (void)u;
    (void)y; /* as the DI model: the initial state does not depend on u or y */
    x0[0] = 1.0;
    x0[1] = 0.0;
    return 0;
}
#endif

#ifdef MODEL_ODE
int getStateType(emb_model model, int is_algebraic[])
{
    emb_size_type i;
    (void)model;
    for (i = 0; i < (emb_size_type)(MODEL_NX); i++)
        is_algebraic[i] = 0;
    return 0;
}
#endif

/* No semicolon after it: a function definition (-pedantic refuses an extra ';'). */
#define MODEL_NO_NAMES(function)                                                         \
    int function(emb_model model, int name_idx, char name[], size_t maxlen, size_t *reqlen) \
    {                                                                                    \
        (void)model;                                                                     \
        (void)name_idx;                                                                  \
        (void)name;                                                                      \
        (void)maxlen;                                                                    \
        (void)reqlen;                                                                    \
        return 3;                                                                        \
    }

#endif /* CONST_MODEL_H */
