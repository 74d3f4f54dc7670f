/*
 * EMBOCON_SimulationApplicationInterface.h - the SimulationApplication
 * interface (EMBOCON specification 5.5).
 *
 * The plant: a simulator or the connection to the real process. It takes the
 * controls and returns measurements and parameters. A simulator can also
 * report its true states and parameters, for judging the observer and the
 * optimizer.
 *
 * Conventions used below:
 *   np, nx   getSimParameterCount and getSimStateCount; they never change
 *            for the lifetime of the handle and must agree with the model's.
 *   nu, ny   the model's input and output counts: this interface has no
 *            count function for them, the caller sizes ucur and meascur from
 *            the model.
 *   int results  0 means success; any other value is an error code that the
 *            implementation defines, except where 1 is given a meaning below
 *            ("not available").
 *
 * SPDX-License-Identifier: MIT
 */
#ifndef EMBOCON_SIMULATIONAPPLICATIONINTERFACE_H_
#define EMBOCON_SIMULATIONAPPLICATIONINTERFACE_H_

#include "EMBOCON_DataTypes.h"
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/*
 * Creates a simulation or application instance and returns its handle
 * (NULL may be a valid handle). Declared with empty parentheses like the
 * GEMS-era header; the function takes no arguments.
 */
emb_simapp createSimApp();

/* Frees the instance and every resource it holds (once only). */
void freeSimApp(emb_simapp simapp);

/* Runs the initialisation of the simulation or application (its start state). */
void initSimApp(emb_simapp simapp);

/*
 * Applies the controls ucur[0..nu-1] for one sample, then writes the new
 * measurements into meascur[0..ny-1] and the observed parameters into
 * pcur[0..np-1]. Returns 0 on success.
 */
int makeSimStep(emb_simapp simapp, const double ucur[], double meascur[], double pcur[]);

/* Number of parameters of the simulated or real system (np). */
emb_size_type getSimParameterCount(emb_simapp simapp);

/* Number of states of the simulated or real system (nx). */
emb_size_type getSimStateCount(emb_simapp simapp);

/*
 * Writes the true (ideal) states into xtrue[0..nx-1], in the model's order.
 * Returns 0 on success, 1 if true states are not available (a real process
 * usually cannot provide them; this is not a failure), another value on
 * error.
 */
int getTrueStates(emb_simapp simapp, double xtrue[]);

/*
 * Writes the true parameter values into ptrue[0..np-1]. Returns 0 on
 * success, 1 if they are not available (not a failure), another value on
 * error.
 */
int getTrueParameters(emb_simapp simapp, double ptrue[]);

/*
 * Not part of the interface: the GEMS 0.32 header declares this function,
 * so it is declared here too for sources that define or call it. Supervisors
 * never look it up and a plugin need not define it.
 */
int testfct(int i);

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* EMBOCON_SIMULATIONAPPLICATIONINTERFACE_H_ */
