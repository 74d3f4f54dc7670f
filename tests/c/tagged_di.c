/*
 * tagged_di.c - TEST PLUGIN, not for users.
 *
 * A double-integrator-shaped model, optimizer and observer (nx = 2 "pos",
 * "vel"; nu = 1 "force"; ny = 2 "pos_meas", "vel_meas"; np = 1 "mass")
 * whose optimizer and observer report which model instance they were given.
 * `tests/build.rs` compiles it twice, with different TAGGED_MASS:
 * libtagged_a.so (2) and libtagged_b.so (3).
 *
 *   model      each createModel allocates an instance; the n-th instance
 *              made by one library has mass n * TAGGED_MASS (so two
 *              instances of one library differ too). u0 = [0], x0 = [1, 0].
 *   optimizer  the model handle is its handle (GEMS-era style); makeOptStep
 *              writes ucur[0] = the mass of that model instance, read
 *              through the handle.
 *   observer   the same; makeObsStep writes xcur = [ycur[0], mass of its
 *              model instance].
 *
 * The instance layout is the same in both libraries, so a handle made by
 * one of them reads right in the other. A handle that is not an instance
 * (wrong magic) makes the step return 7.
 */
#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"
#include "EMBOCON_ObserverInterface.h"
#include "EMBOCON_OptimizerInterface.h"

#include <stdlib.h>

#include "../../plugins/c-double-integrator/di_common.h" /* DI_NX..., di_write_name */

/* The mass of this library's first model instance (build.rs sets it per library). */
#ifndef TAGGED_MASS
#define TAGGED_MASS 1
#endif

#define T_MAGIC 0x7a66u

/* A model instance. */
struct t_model {
    unsigned magic; /* T_MAGIC */
    double mass;
};

/* Instances made by this library so far. */
static unsigned t_instances;

static const char *const t_names[4][DI_NX] = {
    {"pos", "vel"}, {"force"}, {"pos_meas", "vel_meas"}, {"mass"}};

/* The mass of the instance behind `handle` into *mass: 0, or 7 if it is not one. */
static int t_mass(void *handle, double *mass)
{
    const struct t_model *m = handle;
    if (m == NULL || m->magic != T_MAGIC)
        return 7;
    *mass = m->mass;
    return 0;
}

/* ---- Model -------------------------------------------------------------- */

emb_model createModel(void)
{
    struct t_model *m = malloc(sizeof *m);
    if (m == NULL)
        return NULL;
    t_instances++;
    m->magic = T_MAGIC;
    m->mass = t_instances * (double)TAGGED_MASS;
    return m;
}

void freeModel(emb_model model) { free(model); }
emb_size_type getParameterCount(emb_model model) { (void)model; return DI_NP; }
emb_size_type getStateCount(emb_model model) { (void)model; return DI_NX; }
emb_size_type getInputCount(emb_model model) { (void)model; return DI_NU; }
emb_size_type getOutputCount(emb_model model) { (void)model; return DI_NY; }

/* u0 = [0], x0 = [1, 0], as the DI model. */
int getInitialInputs(emb_model model, double u0[]) { (void)model; u0[0] = 0.0; return 0; }
int getInitialState(emb_model model, const double u[], const double y[], double x0[])
{
    (void)model, (void)u, (void)y;
    x0[0] = 1.0, x0[1] = 0.0;
    return 0;
}

/* The names: kind 0 states, 1 inputs, 2 outputs, 3 parameters. */
#define T_NAME(Fn, kind, count)                                                               \
    int Fn(emb_model model, int idx, char buf[], size_t maxlen, size_t *reqlen)               \
    {                                                                                         \
        (void)model;                                                                          \
        return di_write_name(t_names[kind], count, idx, buf, maxlen, reqlen);                 \
    }
T_NAME(getStateName, 0, DI_NX)
T_NAME(getInputName, 1, DI_NU)
T_NAME(getOutputName, 2, DI_NY)
T_NAME(getParameterName, 3, DI_NP)

/*
 * The optimizer and the observer see the model the same way: its handle is
 * theirs (freed with them, specification 5.4), the context is NULL, and they
 * have no parameters of their own. T_VIEW(Opt, Optimizer) writes those
 * functions once for each (all handle types are emb_handle).
 */
#define T_VIEW(X, Role)                                                                       \
    emb_handle create##Role(emb_model model) { return model; }                                \
    void free##Role(emb_handle h) { free(h); }                                                \
    emb_handle init##X##Context(emb_handle h) { (void)h; return NULL; }                       \
    void free##X##Context(emb_handle h, emb_handle ctx) { (void)h, (void)ctx; }               \
    emb_size_type get##X##ModelParameterCount(emb_handle h) { (void)h; return DI_NP; }        \
    emb_size_type get##X##ModelStateCount(emb_handle h) { (void)h; return DI_NX; }            \
    emb_size_type get##X##ModelInputCount(emb_handle h) { (void)h; return DI_NU; }            \
    emb_size_type get##X##ModelOutputCount(emb_handle h) { (void)h; return DI_NY; }           \
    emb_size_type get##X##ParameterCount(emb_handle h) { (void)h; return 0; }

/* ---- Optimizer: force = the mass of its model instance ------------------ */

T_VIEW(Opt, Optimizer)

int makeOptStep(emb_optimizer optim, emb_opt_context opt_context, const double xcur[],
                const double uprev[], double ucur[])
{
    (void)opt_context;
    (void)xcur;
    (void)uprev;
    return t_mass(optim, &ucur[0]);
}

/* ---- Observer: vel estimate = the mass of its model instance ------------ */

T_VIEW(Obs, Observer)

int makeObsStep(emb_observer obs, emb_obs_context obs_context, const double ucur[],
                const double ycur[], const double xprev[], double xcur[])
{
    (void)obs_context;
    (void)ucur;
    (void)xprev;
    xcur[0] = ycur[0];
    return t_mass(obs, &xcur[1]);
}
