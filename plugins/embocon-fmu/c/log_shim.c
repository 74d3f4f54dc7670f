/*
 * log_shim.c - the FMU logger callbacks of libembocon_fmu.so.
 *
 * FMI 2.0's fmi2CallbackLogger is C-variadic (printf-style), which stable Rust
 * cannot define, so both loggers live here. Each FMU instance gets one
 * emb_fmu_log, allocated by the adapter at create time and passed as the
 * componentEnvironment (FMI 2) or instanceEnvironment (FMI 3). While `printing`
 * is set (create and free) every message goes to stderr as one line naming the
 * FMU; otherwise (during steps) messages are only counted, and a message of
 * status warning or worse is formatted into the preallocated `last` buffer
 * (vsnprintf into a fixed buffer: no allocation), so that an error can name it.
 *
 * SPDX-License-Identifier: MIT
 */
#include <stdarg.h>
#include <stdbool.h>
#include <stdio.h>
#include <string.h>

/* Mirrored by `LogState` in src/log.rs: keep the two in step. */
typedef struct {
    int printing;
    int last_status;
    unsigned long count;
    char name[256];
    char last[1024];
} emb_fmu_log;

static const char *status_name(int status)
{
    switch (status) {
    case 0: return "ok";
    case 1: return "warning";
    case 2: return "discard";
    case 3: return "error";
    case 4: return "fatal";
    case 5: return "pending";
    default: return "unknown status";
    }
}

static void emit(emb_fmu_log *log, int status, const char *category)
{
    /* One line: the FMU's newlines become spaces. */
    for (char *c = log->last; *c; c++)
        if (*c == '\n' || *c == '\r')
            *c = ' ';
    fprintf(stderr, "embocon-fmu: %s: FMU log (%s, %s): %s\n", log->name, status_name(status),
            category ? category : "", log->last);
}

void emb_fmu_log2(void *env, const char *instance, int status, const char *category,
                  const char *message, ...)
{
    emb_fmu_log *log = env;
    va_list ap;

    (void)instance;
    if (log == NULL)
        return;
    log->count++;
    if (!log->printing && status < 1)
        return;
    va_start(ap, message);
    vsnprintf(log->last, sizeof log->last, message ? message : "", ap);
    va_end(ap);
    log->last_status = status;
    if (log->printing)
        emit(log, status, category);
}

void emb_fmu_log3(void *env, int status, const char *category, const char *message)
{
    emb_fmu_log *log = env;

    if (log == NULL)
        return;
    log->count++;
    if (!log->printing && status < 1)
        return;
    snprintf(log->last, sizeof log->last, "%s", message ? message : "");
    log->last_status = status;
    if (log->printing)
        emit(log, status, category);
}
