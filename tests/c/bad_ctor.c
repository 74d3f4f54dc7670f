/*
 * bad_ctor.c - a library whose constructor misbehaves, for the executive's
 * tests of faults while loading a library.
 *
 * The constructor reads EMB_CTOR_FAULT when the library is loaded:
 *   "segv"     store through a NULL pointer (SIGSEGV)
 *   "exit:N"   exit(N)
 * Anything else, or unset: nothing. The library exports no EMBOCON function,
 * so a load that survives the constructor fails at the first required symbol.
 *
 * SPDX-License-Identifier: MIT
 */
#define _POSIX_C_SOURCE 200809L
#include <signal.h>
#include <stdlib.h>
#include <string.h>

static void bad_ctor(void) __attribute__((constructor));

static void bad_ctor(void)
{
    const char *fault = getenv("EMB_CTOR_FAULT");
    if (fault == NULL)
        return;
    if (strcmp(fault, "segv") == 0) {
        volatile int *volatile target = NULL;
        *target = 1;
        raise(SIGSEGV);
    }
    if (strncmp(fault, "exit:", 5) == 0)
        exit(atoi(fault + 5));
}
