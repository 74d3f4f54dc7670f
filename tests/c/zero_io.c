/*
 * zero_io.c - TEST PLUGIN, not for users.
 *
 * libzero_io.so: a double integrator whose model has ZERO OUTPUTS
 * (nx = 2 "pos","vel"; nu = 1 "force"; ny = 0; np = 1 "mass" = 1.0).
 *
 * The one library implements all four interfaces, so it can be given for
 * every role (model, optimizer, observer, simulation) and a whole run has no
 * measurements at all:
 *   model      getInitialInputs u0 = [0], getInitialState x0 = [1, 0],
 *              d pos = vel, d vel = force / mass, objective pos^2;
 *   optimizer  force = -(kp * pos + kd * vel), kp = 2, kd = 3;
 *   observer   open-loop prediction, no measurement to use:
 *              xcur = one exact step of dt = 0.01 from xprev with ucur;
 *   simulation the same plant from (1, 0); meascur is never written (it has
 *              0 elements), pcur = [mass].
 * Each library handle is resolved on its own (RTLD_LOCAL), so the shared
 * symbol names do not clash. The optimizer and the observer see the model
 * the same way; Z_MODEL_VIEW writes those functions once for both.
 */
#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ObserverInterface.h"
#include "EMBOCON_OptimizerInterface.h"
#include "EMBOCON_SimulationApplicationInterface.h"

#include <stdlib.h>
#include <string.h>

#include "../../plugins/c-double-integrator/di_common.h" /* di_write_name */

#define Z_NX 2
#define Z_NU 1
#define Z_NY 0
#define Z_NP 1
#define Z_DT 0.01

static const char *const z_state_names[Z_NX] = {"pos", "vel"};

static void z_step(double *pos, double *vel, double u, double mass)
{
    double a = u / mass;
    *pos += *vel * Z_DT + 0.5 * a * Z_DT * Z_DT;
    *vel += a * Z_DT;
}

/* ---- Model ------------------------------------------------------------ */

static double z_mass = 1.0;

#define MODEL_NP Z_NP
#define MODEL_NX Z_NX
#define MODEL_NU Z_NU
#define MODEL_NY Z_NY
#define MODEL_DI_START
#define MODEL_ODE
#include "const_model.h"

int setParameter(emb_model model, const double p[])
{
    (void)model;
    if (!(p[0] > 0.0))
        return 4;
    z_mass = p[0];
    return 0;
}

int getDerivatives(emb_model model, const double x[], const double u[], double deriv_resid[],
                   double *objective)
{
    (void)model;
    deriv_resid[0] = x[1];
    deriv_resid[1] = u[0] / z_mass;
    *objective = x[0] * x[0];
    return 0;
}

int getParameterName(emb_model model, int name_idx, char par_name[], size_t maxlen,
                     size_t *reqlen)
{
    static const char *const names[Z_NP] = {"mass"};
    (void)model;
    return di_write_name(names, Z_NP, name_idx, par_name, maxlen, reqlen);
}

int getStateName(emb_model model, int name_idx, char x_name[], size_t maxlen, size_t *reqlen)
{
    (void)model;
    return di_write_name(z_state_names, Z_NX, name_idx, x_name, maxlen, reqlen);
}

int getInputName(emb_model model, int name_idx, char u_name[], size_t maxlen, size_t *reqlen)
{
    static const char *const names[Z_NU] = {"force"};
    (void)model;
    return di_write_name(names, Z_NU, name_idx, u_name, maxlen, reqlen);
}

MODEL_NO_NAMES(getOutputName) /* there are no outputs: every index is out of range */

/* ---- The model as the optimizer and the observer see it --------------- */

/*
 * Z_MODEL_VIEW(P, H, C) defines, for the interface prefix P (Opt or Obs), its
 * handle type H and context type C, the functions the two interfaces share:
 * init/clone/free<P>Context (a NULL context), get<P>ModelParameterCount,
 * ...StateCount, ...InputCount, ...OutputCount, get<P>ModelStateType and the
 * four get<P>Model*Name (answered by the model functions above),
 * set<P>ModelParameter (sets the model's mass), set<P>ModelParameterUncertainty
 * (accepted, ignored) and get<P>StepDetails (not available).
 */
#define Z_MODEL_VIEW(P, H, C)                                                                  \
    C init##P##Context(H h)                                                                    \
    {                                                                                          \
        (void)h;                                                                               \
        return NULL;                                                                           \
    }                                                                                          \
                                                                                               \
    C clone##P##Context(H h, C sourceContext)                                                  \
    {                                                                                          \
        (void)h;                                                                               \
        return sourceContext;                                                                  \
    }                                                                                          \
                                                                                               \
    void free##P##Context(H h, C context)                                                      \
    {                                                                                          \
        (void)h;                                                                               \
        (void)context;                                                                         \
    }                                                                                          \
                                                                                               \
    emb_size_type get##P##ModelParameterCount(H h)                                             \
    {                                                                                          \
        (void)h;                                                                               \
        return getParameterCount(NULL);                                                        \
    }                                                                                          \
                                                                                               \
    emb_size_type get##P##ModelStateCount(H h)                                                 \
    {                                                                                          \
        (void)h;                                                                               \
        return getStateCount(NULL);                                                            \
    }                                                                                          \
                                                                                               \
    emb_size_type get##P##ModelInputCount(H h)                                                 \
    {                                                                                          \
        (void)h;                                                                               \
        return getInputCount(NULL);                                                            \
    }                                                                                          \
                                                                                               \
    emb_size_type get##P##ModelOutputCount(H h)                                                \
    {                                                                                          \
        (void)h;                                                                               \
        return getOutputCount(NULL);                                                           \
    }                                                                                          \
                                                                                               \
    int get##P##ModelStateType(H h, int is_algebraic[])                                        \
    {                                                                                          \
        (void)h;                                                                               \
        return getStateType(NULL, is_algebraic);                                               \
    }                                                                                          \
                                                                                               \
    int set##P##ModelParameter(H h, C context, const double p[], const int p_flag[])           \
    {                                                                                          \
        (void)h;                                                                               \
        (void)context;                                                                         \
        (void)p_flag;                                                                          \
        return setParameter(NULL, p);                                                          \
    }                                                                                          \
                                                                                               \
    int set##P##ModelParameterUncertainty(H h, const int uncType[], const double lower[],      \
                                          const double upper[], const double cov[])            \
    {                                                                                          \
        (void)h;                                                                               \
        (void)uncType;                                                                         \
        (void)lower;                                                                           \
        (void)upper;                                                                           \
        (void)cov;                                                                             \
        return 0;                                                                              \
    }                                                                                          \
                                                                                               \
    int get##P##StepDetails(H h, C context, emb_size_type hor, emb_size_type *actHor,          \
                            double u[], double y[], double x[])                                \
    {                                                                                          \
        (void)h;                                                                               \
        (void)context;                                                                         \
        (void)hor;                                                                             \
        (void)u;                                                                               \
        (void)y;                                                                               \
        (void)x;                                                                               \
        *actHor = 0;                                                                           \
        return 1; /* not available */                                                          \
    }                                                                                          \
                                                                                               \
    int get##P##ModelParameterName(H h, int name_idx, char name[], size_t maxlen,              \
                                   size_t *reqlen)                                             \
    {                                                                                          \
        (void)h;                                                                               \
        return getParameterName(NULL, name_idx, name, maxlen, reqlen);                         \
    }                                                                                          \
                                                                                               \
    int get##P##ModelStateName(H h, int name_idx, char name[], size_t maxlen, size_t *reqlen)  \
    {                                                                                          \
        (void)h;                                                                               \
        return getStateName(NULL, name_idx, name, maxlen, reqlen);                             \
    }                                                                                          \
                                                                                               \
    int get##P##ModelInputName(H h, int name_idx, char name[], size_t maxlen, size_t *reqlen)  \
    {                                                                                          \
        (void)h;                                                                               \
        return getInputName(NULL, name_idx, name, maxlen, reqlen);                             \
    }                                                                                          \
                                                                                               \
    int get##P##ModelOutputName(H h, int name_idx, char name[], size_t maxlen, size_t *reqlen) \
    {                                                                                          \
        (void)h;                                                                               \
        return getOutputName(NULL, name_idx, name, maxlen, reqlen);                            \
    }

/* ---- Optimizer -------------------------------------------------------- */

struct z_opt {
    double kp;
    double kd;
};

emb_optimizer createOptimizer(emb_model model)
{
    struct z_opt *o = malloc(sizeof *o);
    freeModel(model); /* owned; the model keeps no per-instance data */
    if (o != NULL) {
        o->kp = 2.0;
        o->kd = 3.0;
    }
    return o;
}

void freeOptimizer(emb_optimizer optim)
{
    free(optim);
}

Z_MODEL_VIEW(Opt, emb_optimizer, emb_opt_context)

emb_size_type getOptParameterCount(emb_optimizer optim)
{
    (void)optim;
    return 2;
}

int setOptParameter(emb_optimizer optim, emb_opt_context opt_context, const double optp[])
{
    struct z_opt *o = optim;
    (void)opt_context;
    if (o == NULL)
        return 5;
    o->kp = optp[0];
    o->kd = optp[1];
    return 0;
}

int makeOptStep(emb_optimizer optim, emb_opt_context opt_context, const double xcur[],
                const double uprev[], double ucur[])
{
    const struct z_opt *o = optim;
    (void)opt_context;
    (void)uprev;
    if (o == NULL)
        return 5;
    ucur[0] = -(o->kp * xcur[0] + o->kd * xcur[1]);
    return 0;
}

int getOptParameterName(emb_optimizer optim, int name_idx, char par_name[], size_t maxlen,
                        size_t *reqlen)
{
    static const char *const names[2] = {"kp", "kd"};
    (void)optim;
    return di_write_name(names, 2, name_idx, par_name, maxlen, reqlen);
}

/* ---- Observer --------------------------------------------------------- */

emb_observer createObserver(emb_model model)
{
    freeModel(model); /* owned; the observer keeps nothing of it */
    return NULL;      /* stateless: a NULL handle is valid */
}

void freeObserver(emb_observer obs)
{
    (void)obs;
}

Z_MODEL_VIEW(Obs, emb_observer, emb_obs_context)

emb_size_type getObsParameterCount(emb_observer obs)
{
    (void)obs;
    return 0;
}

int setObsParameter(emb_observer obs, emb_obs_context obs_context, const double obsp[])
{
    (void)obs;
    (void)obs_context;
    (void)obsp;
    return 0;
}

int makeObsStep(emb_observer obs, emb_obs_context obs_context, const double ucur[],
                const double ycur[], const double xprev[], double xcur[])
{
    double pos = xprev[0];
    double vel = xprev[1];
    (void)obs;
    (void)obs_context;
    (void)ycur; /* zero outputs: nothing to read */
    z_step(&pos, &vel, ucur[0], z_mass);
    xcur[0] = pos;
    xcur[1] = vel;
    return 0;
}

int getObsParameterName(emb_observer obs, int name_idx, char par_name[], size_t maxlen,
                        size_t *reqlen)
{
    (void)obs;
    (void)name_idx;
    (void)par_name;
    (void)maxlen;
    (void)reqlen;
    return 3; /* no observer parameters */
}

/* ---- SimulationApplication -------------------------------------------- */

struct z_sim {
    double pos;
    double vel;
    double mass;
};

emb_simapp createSimApp(void)
{
    struct z_sim *s = malloc(sizeof *s);
    initSimApp(s);
    return s;
}

void freeSimApp(emb_simapp simapp)
{
    free(simapp);
}

void initSimApp(emb_simapp simapp)
{
    struct z_sim *s = simapp;
    if (s != NULL) {
        s->pos = 1.0; /* the plant starts at (1, 0), like x0 of the model */
        s->vel = 0.0;
        s->mass = 1.0;
    }
}

int makeSimStep(emb_simapp simapp, const double ucur[], double meascur[], double pcur[])
{
    struct z_sim *s = simapp;
    (void)meascur; /* zero outputs: nothing is measured */
    if (s == NULL)
        return 5;
    z_step(&s->pos, &s->vel, ucur[0], s->mass);
    if (pcur != NULL)
        pcur[0] = s->mass;
    return 0;
}

emb_size_type getSimParameterCount(emb_simapp simapp)
{
    (void)simapp;
    return Z_NP;
}

emb_size_type getSimStateCount(emb_simapp simapp)
{
    (void)simapp;
    return Z_NX;
}

int getTrueStates(emb_simapp simapp, double xtrue[])
{
    const struct z_sim *s = simapp;
    if (s == NULL)
        return 5;
    xtrue[0] = s->pos;
    xtrue[1] = s->vel;
    return 0;
}

int getTrueParameters(emb_simapp simapp, double ptrue[])
{
    const struct z_sim *s = simapp;
    if (s == NULL)
        return 5;
    ptrue[0] = s->mass;
    return 0;
}
