/*
 * faulty_opt.c - TEST PLUGIN, not for users.
 *
 * libfaulty_opt.so: the double-integrator optimizer (di_optimizer.c, with
 * its own copy of di_model.c) that misbehaves on entering the function
 * FAULTY_OPT names, for the tests of faults during setup:
 *     FAULTY_OPT=FUNC=segv     store through a NULL pointer (SIGSEGV)
 *     FAULTY_OPT=FUNC=exit:N   exit(N) (runs the process's exit handlers)
 * FUNC is createOptimizer, initOptContext or getOptParameterName. Unset, or
 * naming another function: the example optimizer.
 *
 * SPDX-License-Identifier: MIT
 */
#define _POSIX_C_SOURCE 200809L
#include "misbehave.h"

#include <stdlib.h>
#include <string.h>

/* The example's three functions under other names; this file defines the real ones. */
#define createOptimizer di_example_createOptimizer
#define initOptContext di_example_initOptContext
#define getOptParameterName di_example_getOptParameterName
#include "../../plugins/c-double-integrator/di_optimizer.c"
#undef createOptimizer
#undef initOptContext
#undef getOptParameterName

/* Misbehaves if FAULTY_OPT is "name=WHAT". */
static void faulty_opt_enter(const char *name)
{
    const char *fault = getenv("FAULTY_OPT");
    size_t n = strlen(name);
    if (fault != NULL && strncmp(fault, name, n) == 0 && fault[n] == '=')
        misbehave(fault + n + 1);
}

emb_optimizer createOptimizer(emb_model model);
emb_opt_context initOptContext(emb_optimizer optim);
int getOptParameterName(emb_optimizer optim, int name_idx, char par_name[], size_t maxlen,
                        size_t *reqlen);

emb_optimizer createOptimizer(emb_model model)
{
    faulty_opt_enter("createOptimizer");
    return di_example_createOptimizer(model);
}

emb_opt_context initOptContext(emb_optimizer optim)
{
    faulty_opt_enter("initOptContext");
    return di_example_initOptContext(optim);
}

int getOptParameterName(emb_optimizer optim, int name_idx, char par_name[], size_t maxlen,
                        size_t *reqlen)
{
    faulty_opt_enter("getOptParameterName");
    return di_example_getOptParameterName(optim, name_idx, par_name, maxlen, reqlen);
}
