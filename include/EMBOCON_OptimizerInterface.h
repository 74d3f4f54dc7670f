/*
 * EMBOCON_OptimizerInterface.h - the Optimizer interface (EMBOCON
 * specification 5.3).
 *
 * An optimizer computes the controls u from the estimated state x (MPC, LQR,
 * a plain state feedback, ...). It works on a model handle that it receives
 * at creation, and keeps its internal state between steps in a context.
 *
 * Conventions used below:
 *   np, nx, nu, ny  counts of the optimizer's model (getOptModel...Count);
 *   noptp           number of intrinsic optimizer parameters
 *                   (getOptParameterCount). Counts never change for the
 *                   lifetime of the optimizer handle.
 *   int results     0 means success; any other value is an error code that
 *                   the implementation defines, except where 1 is given a
 *                   meaning below ("not available").
 *   arrays          owned by the caller and sized from the counts; matrices
 *                   are row-major one-dimensional arrays.
 *   name functions  follow the contract written in EMBOCON_ModelInterface.h:
 *                   index out of range is an error, maxlen 0 leaves the
 *                   buffer untouched, at most maxlen bytes including the NUL
 *                   are written (truncating), *reqlen = strlen(name) + 1.
 *
 * SPDX-License-Identifier: MIT
 */
#ifndef EMBOCON_OPTIMIZERINTERFACE_H_
#define EMBOCON_OPTIMIZERINTERFACE_H_

#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"
#include <stddef.h>
/* Included by the GEMS-era headers too; kept for sources that rely on it. */
#include <stdlib.h>

#ifdef __cplusplus
extern "C" {
#endif

/*
 * Creates an optimizer working on the given model and returns its handle
 * (NULL may be a valid handle). The optimizer takes ownership of the model:
 * freeOptimizer frees it.
 */
emb_optimizer createOptimizer(emb_model model);

/*
 * Frees the optimizer and everything it owns, including the model passed to
 * createOptimizer. Contexts must be freed before.
 */
void freeOptimizer(emb_optimizer optim);

/*
 * Creates a fresh optimizer context: the internal state that makeOptStep
 * reads and updates. NULL may be a valid context.
 */
emb_opt_context initOptContext(emb_optimizer optim);

/*
 * Returns an independent deep copy of sourceContext. Repeating the same
 * sequence of calls with the same arguments on the copy gives the same
 * outputs and return codes as on the original.
 */
emb_opt_context cloneOptContext(emb_optimizer optim, emb_opt_context sourceContext);

/* Frees a context created by initOptContext or cloneOptContext (once only). */
void freeOptContext(emb_optimizer optim, emb_opt_context optContext);

/* Number of parameters of the optimizer's model (np). */
emb_size_type getOptModelParameterCount(emb_optimizer optim);

/* Number of states of the optimizer's model (nx), differential plus algebraic. */
emb_size_type getOptModelStateCount(emb_optimizer optim);

/* Number of inputs (controls) of the optimizer's model (nu). */
emb_size_type getOptModelInputCount(emb_optimizer optim);

/* Number of outputs (measurements) of the optimizer's model (ny). */
emb_size_type getOptModelOutputCount(emb_optimizer optim);

/*
 * Writes 0 (differential) or 1 (algebraic) for each state into
 * is_algebraic[0..nx-1]. Returns 0 on success.
 */
int getOptModelStateType(emb_optimizer optim, int is_algebraic[]);

/*
 * Sets the model parameters p[0..np-1] used by the optimizer. p_flag[i] is
 * 0 if parameter i is fixed and 1 if the optimizer may change it (p_flag may
 * be ignored). Returns 0 on success.
 */
int setOptModelParameter(emb_optimizer optim, emb_opt_context opt_context,
                         const double p[], const int p_flag[]);

/*
 * Declares the uncertainty of the model parameters: uncType[i] is 0
 * (certain), 1 (bounded by lower[i]..upper[i]) or 2 (statistical, with the
 * row-major np x np covariance cov). lower/upper may be NULL if no parameter
 * is of type 1, cov may be NULL if none is of type 2. An optimizer may
 * ignore all of it and return 0. Returns 0 on success.
 */
int setOptModelParameterUncertainty(emb_optimizer optim, const int uncType[],
                                    const double lower[], const double upper[],
                                    const double cov[]);

/* Number of intrinsic optimizer parameters (noptp): gains, tolerances, ... */
emb_size_type getOptParameterCount(emb_optimizer optim);

/* Sets the intrinsic optimizer parameters optp[0..noptp-1]. Returns 0 on success. */
int setOptParameter(emb_optimizer optim, emb_opt_context opt_context, const double optp[]);

/*
 * One optimization step: from the current state xcur[0..nx-1] and the
 * previous controls uprev[0..nu-1], writes the new controls into
 * ucur[0..nu-1] and updates opt_context. Returns 0 on success.
 */
int makeOptStep(emb_optimizer optim, emb_opt_context opt_context, const double xcur[],
                const double uprev[], double ucur[]);

/*
 * Details of the last makeOptStep on opt_context: always writes the horizon
 * the optimizer can return into *actHor (actHor must not be NULL), then up to
 * min(*actHor, predHor) rows of predicted controls (uPredict, predHor x nu),
 * outputs (yPredict, predHor x ny) and states (xPredict, predHor x nx). Row 0
 * is the current sample, later rows lie later in time. A NULL array is
 * skipped. Returns 0 on success, 1 if a requested value is not available
 * ("not available" is not a failure), another value on error.
 */
int getOptStepDetails(emb_optimizer optim, emb_opt_context opt_context,
                      emb_size_type predHor, emb_size_type *actHor, double uPredict[],
                      double yPredict[], double xPredict[]);

/* Name of model parameter name_idx (name contract above). Returns 0 on success. */
int getOptModelParameterName(emb_optimizer optim, int name_idx, char par_name[],
                             size_t maxlen, size_t *reqlen);

/* Name of model state name_idx (name contract above). Returns 0 on success. */
int getOptModelStateName(emb_optimizer optim, int name_idx, char x_name[], size_t maxlen,
                         size_t *reqlen);

/* Name of model input name_idx (name contract above). Returns 0 on success. */
int getOptModelInputName(emb_optimizer optim, int name_idx, char u_name[], size_t maxlen,
                         size_t *reqlen);

/* Name of model output name_idx (name contract above). Returns 0 on success. */
int getOptModelOutputName(emb_optimizer optim, int name_idx, char y_name[], size_t maxlen,
                          size_t *reqlen);

/* Name of intrinsic optimizer parameter name_idx (name contract above). Returns 0 on success. */
int getOptParameterName(emb_optimizer optim, int name_idx, char par_name[], size_t maxlen,
                        size_t *reqlen);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* EMBOCON_OPTIMIZERINTERFACE_H_ */
