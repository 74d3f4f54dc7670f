/*
 * EMBOCON_ModelInterface.h - the Model interface (EMBOCON specification 5.2).
 *
 * A model library describes a system: its equations, its dimensions and the
 * names of its variables. Optimizers and observers use it; the supervisor
 * asks it for the initial inputs and the initial state.
 *
 * Conventions used below:
 *   np, nx, nu, ny  the counts returned by getParameterCount, getStateCount,
 *                   getInputCount and getOutputCount. They never change for
 *                   the lifetime of a model handle.
 *   int results     0 means success; any other value is an error code that
 *                   the implementation defines.
 *   arrays          the caller owns every array and sizes it from the counts;
 *                   a callee must not keep a pointer to an input array after
 *                   it returns. Matrices are row-major one-dimensional arrays.
 *
 * Name functions (get...Name) share one contract:
 *   - name_idx selects the variable, 0 <= name_idx < count; an index out of
 *     range is an error (non-zero result);
 *   - if maxlen is 0 the name buffer is not touched at all;
 *   - otherwise at most maxlen bytes are written, including the terminating
 *     NUL; a longer name is truncated and still NUL-terminated, and
 *     truncation is not an error;
 *   - *reqlen receives strlen(name) + 1, the buffer size the full name needs,
 *     so a caller can detect truncation;
 *   - empty names are allowed.
 *
 * SPDX-License-Identifier: MIT
 */
#ifndef EMBOCON_MODELINTERFACE_H_
#define EMBOCON_MODELINTERFACE_H_

#include "EMBOCON_DataTypes.h"
#include <stddef.h>
/* The GEMS-era headers include stdlib.h; sources written against them may
 * use malloc/free without including it themselves. */
#include <stdlib.h>

#ifdef __cplusplus
extern "C" {
#endif

/*
 * Creates a model instance and returns its handle. The handle may be NULL
 * and still be valid (a model that keeps no per-instance data).
 *
 * Declared with empty parentheses, as in the GEMS-era headers, so that
 * existing definitions "emb_model createModel() { ... }" keep compiling;
 * the function takes no arguments.
 */
emb_model createModel();

/*
 * Releases every resource of the model instance. The handle must not be used
 * afterwards, and must be freed only once. A model passed to createOptimizer
 * or createObserver is freed by that optimizer or observer, not by its
 * creator.
 */
void freeModel(emb_model model);

/* Number of model parameters (np). */
emb_size_type getParameterCount(emb_model model);

/* Number of states (nx): differential plus algebraic states. */
emb_size_type getStateCount(emb_model model);

/* Number of inputs, i.e. controls (nu). */
emb_size_type getInputCount(emb_model model);

/* Number of outputs, i.e. measurements (ny). */
emb_size_type getOutputCount(emb_model model);

/*
 * Writes, for each of the nx states, 0 (differential) or 1 (algebraic) into
 * is_algebraic[0..nx-1]. Returns 0 on success.
 */
int getStateType(emb_model model, int is_algebraic[]);

/*
 * Replaces all np model parameters by p[0..np-1]. Returns 0 on success,
 * non-zero if the values are rejected.
 */
int setParameter(emb_model model, const double p[]);

/*
 * Writes the initial controls into u0[0..nu-1]. Returns 0 on success.
 */
int getInitialInputs(emb_model model, double u0[]);

/*
 * Writes the initial state into x0[0..nx-1], given the initial controls
 * u[0..nu-1] and the current measurements y[0..ny-1]; the model may use or
 * ignore u and y. Returns 0 on success.
 */
int getInitialState(emb_model model, const double u[], const double y[], double x0[]);

/*
 * Evaluates the model at state x[0..nx-1] and controls u[0..nu-1]: writes
 * the derivatives of the differential states and the residuals of the
 * algebraic states into deriv_resid[0..nx-1], and the objective value into
 * *objective. Returns 0 on success.
 */
int getDerivatives(emb_model model, const double x[], const double u[],
                   double deriv_resid[], double *objective);

/* Name of parameter name_idx (see "Name functions" above). Returns 0 on success. */
int getParameterName(emb_model model, int name_idx, char par_name[], size_t maxlen,
                     size_t *reqlen);

/* Name of state name_idx (see "Name functions" above). Returns 0 on success. */
int getStateName(emb_model model, int name_idx, char x_name[], size_t maxlen,
                 size_t *reqlen);

/* Name of input name_idx (see "Name functions" above). Returns 0 on success. */
int getInputName(emb_model model, int name_idx, char u_name[], size_t maxlen,
                 size_t *reqlen);

/* Name of output name_idx (see "Name functions" above). Returns 0 on success. */
int getOutputName(emb_model model, int name_idx, char y_name[], size_t maxlen,
                  size_t *reqlen);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* EMBOCON_MODELINTERFACE_H_ */
