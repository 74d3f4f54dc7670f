/*
 * EMBOCON_ObserverInterface.h - the Observer interface (EMBOCON
 * specification 5.4).
 *
 * An observer estimates the state x from the measured controls u and
 * outputs y (EKF, MHE, a pass-through, ...). It works on a model handle that
 * it receives at creation, and keeps its internal state between steps in a
 * context.
 *
 * Conventions used below:
 *   np, nx, nu, ny  counts of the observer's model (getObsModel...Count);
 *   nobsp           number of intrinsic observer parameters
 *                   (getObsParameterCount). Counts never change for the
 *                   lifetime of the observer handle.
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
#ifndef EMBOCON_OBSERVERINTERFACE_H_
#define EMBOCON_OBSERVERINTERFACE_H_

#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"
#include <stddef.h>
/* Included by the GEMS-era headers too; kept for sources that rely on it. */
#include <stdlib.h>

#ifdef __cplusplus
extern "C" {
#endif

/*
 * Creates an observer working on the given model and returns its handle
 * (NULL may be a valid handle). The observer takes ownership of the model:
 * freeObserver frees it.
 */
emb_observer createObserver(emb_model model);

/*
 * Frees the observer and everything it owns, including the model passed to
 * createObserver. Contexts must be freed before.
 */
void freeObserver(emb_observer obs);

/*
 * Creates a fresh observer context: the internal state that makeObsStep
 * reads and updates. NULL may be a valid context.
 */
emb_obs_context initObsContext(emb_observer obs);

/*
 * Returns an independent deep copy of sourceContext. Repeating the same
 * sequence of calls with the same arguments on the copy gives the same
 * outputs and return codes as on the original.
 */
emb_obs_context cloneObsContext(emb_observer obs, emb_obs_context sourceContext);

/* Frees a context created by initObsContext or cloneObsContext (once only). */
void freeObsContext(emb_observer obs, emb_obs_context obsContext);

/* Number of parameters of the observer's model (np). */
emb_size_type getObsModelParameterCount(emb_observer obs);

/* Number of states of the observer's model (nx), differential plus algebraic. */
emb_size_type getObsModelStateCount(emb_observer obs);

/* Number of inputs (controls) of the observer's model (nu). */
emb_size_type getObsModelInputCount(emb_observer obs);

/* Number of outputs (measurements) of the observer's model (ny). */
emb_size_type getObsModelOutputCount(emb_observer obs);

/*
 * Writes 0 (differential) or 1 (algebraic) for each state into
 * is_algebraic[0..nx-1]. Returns 0 on success.
 */
int getObsModelStateType(emb_observer obs, int is_algebraic[]);

/*
 * Sets the model parameters p[0..np-1] used by the observer. p_flag[i] is 0
 * if parameter i is fixed and 1 if the observer may change (estimate) it
 * (p_flag may be ignored). Returns 0 on success.
 */
int setObsModelParameter(emb_observer obs, emb_obs_context obs_context, const double p[],
                         const int p_flag[]);

/*
 * Declares the uncertainty of the model parameters: uncType[i] is 0
 * (certain), 1 (bounded by lower[i]..upper[i]) or 2 (statistical, with the
 * row-major np x np covariance cov). lower/upper may be NULL if no parameter
 * is of type 1, cov may be NULL if none is of type 2. An observer may ignore
 * all of it and return 0. Returns 0 on success.
 */
int setObsModelParameterUncertainty(emb_observer obs, const int uncType[],
                                    const double lower[], const double upper[],
                                    const double cov[]);

/* Number of intrinsic observer parameters (nobsp): tolerances, weights, ... */
emb_size_type getObsParameterCount(emb_observer obs);

/* Sets the intrinsic observer parameters obsp[0..nobsp-1]. Returns 0 on success. */
int setObsParameter(emb_observer obs, emb_obs_context obs_context, const double obsp[]);

/*
 * One observation step: from the current controls ucur[0..nu-1], the current
 * measurements ycur[0..ny-1] and the previous state xprev[0..nx-1], writes
 * the new state estimate into xcur[0..nx-1] and updates obs_context.
 * Returns 0 on success.
 */
int makeObsStep(emb_observer obs, emb_obs_context obs_context, const double ucur[],
                const double ycur[], const double xprev[], double xcur[]);

/*
 * Details of the last makeObsStep on obs_context: always writes the past
 * horizon the observer can return into *actHor (actHor must not be NULL),
 * then up to min(*actHor, pastHor) rows of estimated noise-free controls
 * (uPast, pastHor x nu), outputs (yPast, pastHor x ny) and states (xPast,
 * pastHor x nx). Row 0 is the current sample, row 1 the sample before, and
 * so on. A NULL array is skipped. Returns 0 on success, 1 if a requested
 * value is not available ("not available" is not a failure), another value
 * on error.
 */
int getObsStepDetails(emb_observer obs, emb_obs_context obs_context, emb_size_type pastHor,
                      emb_size_type *actHor, double uPast[], double yPast[], double xPast[]);

/* Name of model parameter name_idx (name contract above). Returns 0 on success. */
int getObsModelParameterName(emb_observer obs, int name_idx, char par_name[], size_t maxlen,
                             size_t *reqlen);

/* Name of model state name_idx (name contract above). Returns 0 on success. */
int getObsModelStateName(emb_observer obs, int name_idx, char x_name[], size_t maxlen,
                         size_t *reqlen);

/* Name of model input name_idx (name contract above). Returns 0 on success. */
int getObsModelInputName(emb_observer obs, int name_idx, char u_name[], size_t maxlen,
                         size_t *reqlen);

/* Name of model output name_idx (name contract above). Returns 0 on success. */
int getObsModelOutputName(emb_observer obs, int name_idx, char y_name[], size_t maxlen,
                          size_t *reqlen);

/* Name of intrinsic observer parameter name_idx (name contract above). Returns 0 on success. */
int getObsParameterName(emb_observer obs, int name_idx, char par_name[], size_t maxlen,
                        size_t *reqlen);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* EMBOCON_OBSERVERINTERFACE_H_ */
