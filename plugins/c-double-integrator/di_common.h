/*
 * di_common.h - constants and helpers shared by the double-integrator
 * example plugins (model, optimizer, observer, simulation).
 *
 * Everything here is a macro or a static inline function, so including this
 * header adds no exported symbol to a library.
 *
 * SPDX-License-Identifier: MIT
 */
#ifndef DI_COMMON_H
#define DI_COMMON_H

#include <math.h> /* isfinite, NAN, INFINITY: macros, no libm needed */
#include <stddef.h>
#include <string.h>

/* Dimensions of the double integrator. */
#define DI_NX 2 /* states: pos, vel */
#define DI_NU 1 /* inputs: force */
#define DI_NY 2 /* outputs: pos_meas, vel_meas (y = x) */
#define DI_NP 1 /* model parameters: mass */

/* Defaults. */
#define DI_MASS_DEFAULT 1.0
#define DI_KP_DEFAULT 2.0
#define DI_KD_DEFAULT 3.0
#define DI_DT 0.01 /* sample time of the simulation, seconds */

/* Return codes of all DI functions. */
#define DI_OK 0            /* success */
#define DI_NOT_AVAILABLE 1 /* the requested data does not exist (spec: "not available") */
#define DI_ERR_NULL 2      /* a required pointer argument is NULL */
#define DI_ERR_INDEX 3     /* a name index is out of range */
#define DI_ERR_VALUE 4     /* a parameter value is rejected (not finite, mass <= 0) */
#define DI_ERR_HANDLE 5    /* the handle is NULL because its creation failed */

/*
 * Writes names[idx] into buf following specification 5.2: an index outside
 * 0..count-1 returns DI_ERR_INDEX and touches nothing; otherwise *reqlen (if
 * reqlen is not NULL) receives strlen + 1; maxlen 0 leaves buf untouched;
 * else at most maxlen bytes including the NUL are written, truncating.
 */
static inline int di_write_name(const char *const names[], size_t count, int idx, char buf[],
                                size_t maxlen, size_t *reqlen)
{
    size_t len;
    size_t n;

    if (idx < 0 || (size_t)idx >= count)
        return DI_ERR_INDEX;
    len = strlen(names[idx]);
    if (reqlen != NULL)
        *reqlen = len + 1;
    if (maxlen == 0)
        return DI_OK;
    if (buf == NULL)
        return DI_ERR_NULL;
    n = len < maxlen - 1 ? len : maxlen - 1;
    memcpy(buf, names[idx], n);
    buf[n] = '\0';
    return DI_OK;
}

#endif /* DI_COMMON_H */
