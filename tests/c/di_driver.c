/*
 * di_driver.c - TEST PROGRAM, not for users.
 *
 * Links the double-integrator example sources directly (no dlopen) and
 * prints what they compute, one fact per line, so that tests/tests/headers.rs
 * can compare it with values it computes on its own. Build (from the
 * repository root):
 *   gcc -std=c99 -Wall -Werror -pedantic -O2 -Iinclude -Iplugins/c-double-integrator \
 *       tests/c/di_driver.c plugins/c-double-integrator/di_model.c \
 *       plugins/c-double-integrator/di_optimizer.c \
 *       plugins/c-double-integrator/di_observer.c \
 *       plugins/c-double-integrator/di_simulation.c -o di_driver
 *
 * Modes:
 *   di_driver gems STEPS  GEMS 0.32's setup and order (opt -> sim -> obs,
 *                         x0 = getInitialState(u0, zeros)); one line
 *                         "row k x0 x1 y0 y1 u p" per step; a non-zero step
 *                         result prints "rc FUNC STEP CODE" and exits 3.
 *   di_driver names       the name functions under many maxlen/index cases.
 *   di_driver details     counts, parameters, step details, clones, the
 *                         simulation's true values and the model equations.
 * Doubles are printed with %.17g, so they round-trip exactly.
 */
#include "EMBOCON_DataTypes.h"
#include "EMBOCON_ModelInterface.h"
#include "EMBOCON_ObserverInterface.h"
#include "EMBOCON_OptimizerInterface.h"
#include "EMBOCON_SimulationApplicationInterface.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static int run_gems(int steps)
{
    static const double y_zero[2] = {0.0, 0.0};
    emb_model model = createModel();
    emb_optimizer opt = createOptimizer(createModel());
    emb_observer obs = createObserver(createModel());
    emb_opt_context octx = initOptContext(opt);
    emb_obs_context bctx = initObsContext(obs);
    emb_simapp sim = createSimApp();
    double u[1], uprev[1], x[2], xprev[2], y[2], p[1];
    int k, rc;

    initSimApp(sim);
    if (getInitialInputs(model, u) != 0 || getInitialState(model, u, y_zero, x) != 0) {
        printf("rc setup -1 1\n");
        return 3;
    }
    for (k = 0; k < steps; k++) {
        uprev[0] = u[0];
        rc = makeOptStep(opt, octx, x, uprev, u);
        if (rc != 0) {
            printf("rc makeOptStep %d %d\n", k, rc);
            return 3;
        }
        rc = makeSimStep(sim, u, y, p);
        if (rc != 0) {
            printf("rc makeSimStep %d %d\n", k, rc);
            return 3;
        }
        xprev[0] = x[0];
        xprev[1] = x[1];
        rc = makeObsStep(obs, bctx, u, y, xprev, x);
        if (rc != 0) {
            printf("rc makeObsStep %d %d\n", k, rc);
            return 3;
        }
        printf("row %d %.17g %.17g %.17g %.17g %.17g %.17g\n", k, x[0], x[1], y[0], y[1], u[0],
               p[0]);
    }
    /* Ownership as the specification says: the optimizer and the observer
     * free the models given to them; only the driver's own model is freed
     * here. */
    freeOptContext(opt, octx);
    freeObsContext(obs, bctx);
    freeOptimizer(opt);
    freeObserver(obs);
    freeSimApp(sim);
    freeModel(model);
    printf("done\n");
    return 0;
}

typedef int (*name_fn)(emb_handle h, int idx, char buf[], size_t maxlen, size_t *reqlen);

static void probe_name(const char *label, name_fn fn, emb_handle h)
{
    static const int idxs[] = {-1, 0, 1, 2};
    static const size_t maxlens[] = {0, 1, 3, 64};
    size_t a, b;
    for (a = 0; a < sizeof idxs / sizeof idxs[0]; a++) {
        for (b = 0; b < sizeof maxlens / sizeof maxlens[0]; b++) {
            unsigned char buf[16];
            size_t reqlen = 999;
            size_t i;
            int rc;
            memset(buf, '#', sizeof buf);
            rc = fn(h, idxs[a], (char *)buf, maxlens[b], &reqlen);
            printf("name %s %d %u %d %u ", label, idxs[a], (unsigned)maxlens[b], rc,
                   (unsigned)reqlen);
            for (i = 0; i < sizeof buf; i++)
                printf("%02x", buf[i]);
            printf("\n");
        }
    }
    {
        char buf[16];
        printf("namenullreqlen %s %d\n", label, fn(h, 0, buf, sizeof buf, NULL));
    }
}

static int run_names(void)
{
    emb_optimizer opt = createOptimizer(createModel());
    emb_observer obs = createObserver(createModel());
    probe_name("getParameterName", getParameterName, NULL);
    probe_name("getStateName", getStateName, NULL);
    probe_name("getInputName", getInputName, NULL);
    probe_name("getOutputName", getOutputName, NULL);
    probe_name("getOptModelParameterName", getOptModelParameterName, opt);
    probe_name("getOptModelStateName", getOptModelStateName, opt);
    probe_name("getOptModelInputName", getOptModelInputName, opt);
    probe_name("getOptModelOutputName", getOptModelOutputName, opt);
    probe_name("getOptParameterName", getOptParameterName, opt);
    probe_name("getObsModelParameterName", getObsModelParameterName, obs);
    probe_name("getObsModelStateName", getObsModelStateName, obs);
    probe_name("getObsModelInputName", getObsModelInputName, obs);
    probe_name("getObsModelOutputName", getObsModelOutputName, obs);
    probe_name("getObsParameterName", getObsParameterName, obs);
    freeOptimizer(opt);
    freeObserver(obs);
    printf("done\n");
    return 0;
}

static int run_details(void)
{
    emb_optimizer opt = createOptimizer(createModel());
    emb_observer obs = createObserver(createModel());
    emb_simapp sim = createSimApp();
    emb_opt_context oc = initOptContext(opt);
    emb_opt_context oc2;
    emb_obs_context bc = initObsContext(obs);
    emb_obs_context bc2;
    emb_size_type act;
    double u[4], y[4], x[4], u2[4], y2[4], x2[4], v[4];
    int types[2] = {7, 7};
    int rc, rc2;

    /* Counts. */
    printf("optcounts %u %u %u %u %u\n", getOptModelParameterCount(opt),
           getOptModelStateCount(opt), getOptModelInputCount(opt), getOptModelOutputCount(opt),
           getOptParameterCount(opt));
    printf("obscounts %u %u %u %u %u\n", getObsModelParameterCount(obs),
           getObsModelStateCount(obs), getObsModelInputCount(obs), getObsModelOutputCount(obs),
           getObsParameterCount(obs));
    printf("modelcounts %u %u %u %u\n", getParameterCount(NULL), getStateCount(NULL),
           getInputCount(NULL), getOutputCount(NULL));
    printf("simcounts %u %u\n", getSimParameterCount(sim), getSimStateCount(sim));
    rc = getOptModelStateType(opt, types);
    printf("optstatetype %d %d %d\n", rc, types[0], types[1]);
    types[0] = types[1] = 7;
    rc = getObsModelStateType(obs, types);
    printf("obsstatetype %d %d %d\n", rc, types[0], types[1]);

    /* Optimizer: details before any step hold the model's initial values. */
    rc = getOptStepDetails(opt, oc, 1, &act, u, y, x);
    printf("optdetails0 %d %u %.17g %.17g %.17g %.17g %.17g\n", rc, act, u[0], y[0], y[1], x[0],
           x[1]);
    v[0] = 0.5;
    v[1] = -0.25;
    u[1] = 0.0;
    rc = makeOptStep(opt, oc, v, u + 1, u);
    printf("optstep1 %d %.17g\n", rc, u[0]);
    memset(u, 0, sizeof u);
    rc = getOptStepDetails(opt, oc, 3, &act, u, y, x);
    printf("optdetails1 %d %u %.17g %.17g %.17g %.17g %.17g %.17g\n", rc, act, u[0], u[1], y[0],
           y[1], x[0], x[1]);
    u[0] = 42.0;
    rc = getOptStepDetails(opt, oc, 0, &act, u, NULL, NULL);
    printf("optdetailsH0 %d %u %.17g\n", rc, act, u[0]);
    rc = getOptStepDetails(opt, oc, 1, NULL, u, y, x);
    printf("optdetailsnullact %d\n", rc);

    /* Clone: same calls on the original and on the clone give the same results. */
    oc2 = cloneOptContext(opt, oc);
    v[0] = 0.1;
    v[1] = 0.2;
    rc = makeOptStep(opt, oc, v, u, u);
    rc2 = makeOptStep(opt, oc2, v, u2, u2);
    printf("optclonestep %d %d %.17g %.17g\n", rc, rc2, u[0], u2[0]);
    rc = getOptStepDetails(opt, oc, 1, &act, u, y, x);
    rc2 = getOptStepDetails(opt, oc2, 1, &act, u2, y2, x2);
    printf("optclonedetails %d %d %d\n", rc, rc2,
           u[0] == u2[0] && x[0] == x2[0] && x[1] == x2[1] && y[0] == y2[0] && y[1] == y2[1]);
    /* Independence: a step on the clone does not change the original. */
    v[0] = 5.0;
    v[1] = 5.0;
    makeOptStep(opt, oc2, v, u2, u2);
    getOptStepDetails(opt, oc, 1, &act, u, y, x);
    printf("optcloneindependent %.17g %.17g %.17g\n", u[0], x[0], x[1]);
    freeOptContext(opt, oc2);

    /* Optimizer parameters and model parameters. */
    v[0] = 1.0;
    v[1] = 0.5;
    printf("setoptparam %d\n", setOptParameter(opt, oc, v));
    v[0] = 2.0;
    v[1] = 4.0;
    rc = makeOptStep(opt, oc, v, u, u);
    printf("optstepgains %d %.17g\n", rc, u[0]);
    v[0] = 2.0;
    printf("setoptmodelparam %d\n", setOptModelParameter(opt, oc, v, NULL));
    v[0] = 0.0;
    printf("setoptmodelparambad %d\n", setOptModelParameter(opt, oc, v, NULL));
    printf("setoptunc %d\n", setOptModelParameterUncertainty(opt, NULL, NULL, NULL, NULL));

    /* Observer. */
    rc = getObsStepDetails(obs, bc, 1, &act, u, y, x);
    printf("obsdetails0 %d %u %.17g %.17g %.17g %.17g %.17g\n", rc, act, u[0], y[0], y[1], x[0],
           x[1]);
    u2[0] = 0.7;
    y2[0] = 0.3;
    y2[1] = -0.4;
    x2[0] = 9.0;
    x2[1] = 9.0;
    rc = makeObsStep(obs, bc, u2, y2, x2, x);
    printf("obsstep %d %.17g %.17g\n", rc, x[0], x[1]);
    memset(u, 0, sizeof u);
    rc = getObsStepDetails(obs, bc, 2, &act, u, y, x);
    printf("obsdetails1 %d %u %.17g %.17g %.17g %.17g %.17g %.17g\n", rc, act, u[0], u[1], y[0],
           y[1], x[0], x[1]);
    printf("obsdetailsnullact %d\n", getObsStepDetails(obs, bc, 1, NULL, u, y, x));
    bc2 = cloneObsContext(obs, bc);
    y2[0] = 1.5;
    y2[1] = 2.5;
    rc = makeObsStep(obs, bc, u2, y2, x2, x);
    rc2 = makeObsStep(obs, bc2, u2, y2, x2, v);
    printf("obsclonestep %d %d %d\n", rc, rc2, x[0] == v[0] && x[1] == v[1]);
    freeObsContext(obs, bc2);
    printf("setobsparam %d\n", setObsParameter(obs, bc, NULL));
    v[0] = 3.0;
    printf("setobsmodelparam %d\n", setObsModelParameter(obs, bc, v, NULL));
    printf("setobsunc %d\n", setObsModelParameterUncertainty(obs, NULL, NULL, NULL, NULL));

    /* Simulation. */
    rc = getTrueStates(sim, x);
    rc2 = getTrueParameters(sim, v);
    printf("simtrue0 %d %d %.17g %.17g %.17g\n", rc, rc2, x[0], x[1], v[0]);
    u[0] = -2.0;
    rc = makeSimStep(sim, u, y, v);
    printf("simstep %d %.17g %.17g %.17g\n", rc, y[0], y[1], v[0]);
    rc = getTrueStates(sim, x);
    printf("simtrue1 %d %.17g %.17g\n", rc, x[0], x[1]);
    initSimApp(sim);
    rc = getTrueStates(sim, x);
    printf("simtrueinit %d %.17g %.17g\n", rc, x[0], x[1]);

    /* Model equations (the driver links one model copy, shared by all). */
    v[0] = 1.0;
    printf("setparam %d\n", setParameter(NULL, v));
    rc = getInitialInputs(NULL, u);
    printf("initialinputs %d %.17g\n", rc, u[0]);
    y[0] = 5.0;
    y[1] = 6.0;
    u[0] = 7.0;
    rc = getInitialState(NULL, u, y, x);
    printf("initialstate %d %.17g %.17g\n", rc, x[0], x[1]);
    x[0] = 0.5;
    x[1] = 2.0;
    u[0] = 3.0;
    rc = getDerivatives(NULL, x, u, y, v);
    printf("derivatives %d %.17g %.17g %.17g\n", rc, y[0], y[1], v[0]);
    v[0] = 2.0;
    setParameter(NULL, v);
    rc = getDerivatives(NULL, x, u, y, v);
    printf("derivativesmass2 %d %.17g %.17g %.17g\n", rc, y[0], y[1], v[0]);
    types[0] = types[1] = 7;
    rc = getStateType(NULL, types);
    printf("statetype %d %d %d\n", rc, types[0], types[1]);

    freeOptContext(opt, oc);
    freeObsContext(obs, bc);
    freeOptimizer(opt);
    freeObserver(obs);
    freeSimApp(sim);
    printf("done\n");
    return 0;
}

int main(int argc, char **argv)
{
    setvbuf(stdout, NULL, _IOLBF, 0); /* every line reaches the pipe before a crash */
    if (argc == 3 && strcmp(argv[1], "gems") == 0)
        return run_gems(atoi(argv[2]));
    if (argc == 2 && strcmp(argv[1], "names") == 0)
        return run_names();
    if (argc == 2 && strcmp(argv[1], "details") == 0)
        return run_details();
    fprintf(stderr, "usage: di_driver gems STEPS | names | details\n");
    return 2;
}
