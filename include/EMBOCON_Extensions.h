/*
 * EMBOCON_Extensions.h - optional functions OUTSIDE the EMBOCON specification.
 *
 * The EMBOCON interfaces were written for optimizers and observers that embed
 * their own model code: they get only the model's opaque handle, and a host
 * loads every library RTLD_LOCAL, so they cannot call the model library. The
 * interfaces also have no getter for parameter values. The functions below
 * fill both gaps. Every one of them is optional: a plugin without them works
 * as the specification says, and a host that does not know them never calls
 * them. rt-runner calls them when a library exports them.
 *
 * SPDX-License-Identifier: MIT
 */
#ifndef EMBOCON_EXTENSIONS_H_
#define EMBOCON_EXTENSIONS_H_

#include "EMBOCON_DataTypes.h"
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/* ------------------------------------------------------------------------
 * Binding a model.
 *
 * The model library's functions, resolved by the host from that library's
 * own handle. A member is NULL when the model library does not export the
 * function. The table is valid only during the call of embocon_bind_model:
 * a plugin copies it (the function pointers themselves stay valid for the
 * life of the process, since the host never unloads a model library while
 * a plugin bound to it lives).
 * ---------------------------------------------------------------------- */

/* The value of EmbModelFns.version described here. */
#define EMB_MODEL_FNS_VERSION 1u

typedef struct EmbModelFns {
    /* EMB_MODEL_FNS_VERSION; later versions only append members. */
    unsigned int version;
    /* sizeof(EmbModelFns) as the host compiled it. */
    unsigned int size;
    void (*freeModel)(emb_model model);
    emb_size_type (*getParameterCount)(emb_model model);
    emb_size_type (*getStateCount)(emb_model model);
    emb_size_type (*getInputCount)(emb_model model);
    emb_size_type (*getOutputCount)(emb_model model);
    int (*getStateType)(emb_model model, int is_algebraic[]);
    int (*setParameter)(emb_model model, const double p[]);
    int (*getInitialInputs)(emb_model model, double u0[]);
    int (*getInitialState)(emb_model model, const double u[], const double y[], double x0[]);
    int (*getDerivatives)(emb_model model, const double x[], const double u[],
                          double deriv_resid[], double *objective);
    int (*getParameterName)(emb_model model, int name_idx, char name[], size_t maxlen, size_t *reqlen);
    int (*getStateName)(emb_model model, int name_idx, char name[], size_t maxlen, size_t *reqlen);
    int (*getInputName)(emb_model model, int name_idx, char name[], size_t maxlen, size_t *reqlen);
    int (*getOutputName)(emb_model model, int name_idx, char name[], size_t maxlen, size_t *reqlen);
    /* The model's getOutputs extension (below); NULL when it has none. */
    int (*getOutputs)(emb_model model, const double x[], const double u[], double y[]);
} EmbModelFns;

/*
 * Exported by an optimizer or an observer. The host calls it right after
 * createOptimizer / createObserver (before any count or context function),
 * with the function table of the library that made `model` and the very
 * handle it passed to the create function. The plugin then owns `model` as
 * the specification says, and frees it with fns->freeModel.
 * Returns 0 on success; a non-zero result fails the setup.
 */
int embocon_bind_model(emb_handle optimizer_or_observer, const EmbModelFns *fns, emb_model model);

/* ------------------------------------------------------------------------
 * The measurement model.
 *
 * Exported by a model: y = h(x, u), ny values. The specification says how
 * many outputs a model has but not how they depend on the state; an
 * observer for any model needs this function or a naming convention.
 * ---------------------------------------------------------------------- */
int getOutputs(emb_model model, const double x[], const double u[], double y[]);

/* ------------------------------------------------------------------------
 * Parameter defaults.
 *
 * Each writes the default value of every parameter of its vector (as many
 * as the matching count function says). A host that knows them lets a run
 * file set only the names it changes and fills in the rest; without them,
 * every value must be given.
 * ---------------------------------------------------------------------- */
int getOptParameterDefaults(emb_optimizer optimizer, double optp[]);
int getObsParameterDefaults(emb_observer observer, double obsp[]);
int getOptModelParameterDefaults(emb_optimizer optimizer, double p[]);
int getObsModelParameterDefaults(emb_observer observer, double p[]);

#ifdef __cplusplus
}
#endif

#endif /* EMBOCON_EXTENSIONS_H_ */
