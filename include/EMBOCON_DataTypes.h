/*
 * EMBOCON_DataTypes.h - types shared by every EMBOCON plugin interface.
 *
 * Part of the C headers for plugin authors (see the other EMBOCON_*.h files
 * in this folder). The names and types are those of the EMBOCON
 * specification (section 5.1) and of the GEMS-era headers, so that existing
 * plugin sources compile against these files unchanged.
 *
 * SPDX-License-Identifier: MIT
 */
#ifndef EMBOCON_DATATYPES_H_
#define EMBOCON_DATATYPES_H_

/* size_t, used by the name functions of every interface. */
#include <stddef.h>

#ifdef __cplusplus
extern "C" {
#endif

/*
 * Return type of every count function (parameters, states, inputs, outputs).
 * A count is fixed for the lifetime of the handle it was asked of.
 */
typedef unsigned int emb_size_type;

/*
 * Opaque handle. Only the plugin that created a handle knows what it means;
 * it may point to a struct, index a table, or be NULL. A NULL handle is a
 * valid handle: callers must not treat it as a failure. Each handle is
 * released exactly once by its matching free function.
 */
typedef void *emb_handle;

/* A model instance (EMBOCON_ModelInterface.h). */
typedef emb_handle emb_model;

/* An optimizer instance and one of its contexts (EMBOCON_OptimizerInterface.h). */
typedef emb_handle emb_optimizer;
typedef emb_handle emb_opt_context;

/* An observer instance and one of its contexts (EMBOCON_ObserverInterface.h). */
typedef emb_handle emb_observer;
typedef emb_handle emb_obs_context;

/* A simulation or application instance (EMBOCON_SimulationApplicationInterface.h). */
typedef emb_handle emb_simapp;

#ifdef __cplusplus
} /* extern "C" */
#endif

#endif /* EMBOCON_DATATYPES_H_ */
