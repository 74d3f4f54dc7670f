/*
 * di_fault.h - fault injection for the double-integrator step functions.
 *
 * Test support, documented in README.md ("Fault injection (for tests)"). The
 * executive's fault tests use it to make the example plugins return error
 * codes, produce NaN/Inf, crash, hang or run late at a chosen call.
 *
 * Include this file from exactly one translation unit per library, after
 * defining _POSIX_C_SOURCE (for nanosleep and pause). Everything here is
 * static, so it adds no exported symbol. With EMB_FAULT unset or empty the
 * step functions behave exactly as without this file.
 *
 * Grammar of the environment variable EMB_FAULT (read once, at the first
 * call of a step function of the library, then cached):
 *
 *   EMB_FAULT := ENTRY { "," ENTRY }        (spaces around an ENTRY allowed)
 *   ENTRY     := FUNC "@" WHEN "=" KIND
 *   FUNC      := "makeOptStep" | "makeObsStep" | "makeSimStep" | "initSimApp"
 *              | "getTrueStates" | "getTrueParameters"
 *              | "getOptStepDetails" | "getObsStepDetails"
 *   WHEN      := N                 the call with 0-based index N
 *              | "%" M             every call i with i % M == M - 1 (M >= 1)
 *   KIND      := "rc:" CODE        return CODE (a decimal int, may be negative)
 *              | "nan:" IDX        write NaN into output element IDX, return 0
 *              | "inf:" IDX        write +Inf into output element IDX, return 0
 *              | "segv"            store through a NULL pointer
 *              | "bus"             raise(SIGBUS)
 *              | "fpe"             raise(SIGFPE)
 *              | "abort"           abort()
 *              | "hang"            for (;;) pause();
 *              | "sleep:" US       sleep US microseconds, then run normally
 *              | "spin:" US        busy-wait US microseconds on CLOCK_MONOTONIC (the
 *                                  CPU stays busy: only preemption can run another
 *                                  thread meanwhile), then run normally
 *              | "print"           print the call's input to stderr, then run normally:
 *                                  EMB_FAULT: makeSimStep call 21: ucur = 0.25
 *                                  (xcur for makeOptStep, ycur for makeObsStep, ucur
 *                                  for makeSimStep; each value with %.17g)
 *              | "past:" N         run normally, then write N values past the end of
 *                                  the output (1 <= N <= 64)
 *              | "input:" IDX      run normally, then write into element IDX of the
 *                                  const input (xcur, ycur, ucur; step functions only)
 *              | "munlockall"      munlockall(), then run normally
 *              | "sched_other"     switch the calling thread to SCHED_OTHER, then run
 *                                  normally
 *              | "exit:" CODE      exit(CODE) (runs the process's exit handlers)
 *              | "raise:term"      raise(SIGTERM) on the calling thread, then run normally
 *              | "kill:term"       kill(getpid(), SIGTERM), then run normally
 *
 * At most DI_FAULT_MAX_ENTRIES entries. A value that does not follow the
 * grammar (also an IDX outside the function's output) is ignored as a whole
 * and the library prints one line to stderr:
 *     EMB_FAULT: cannot parse '<value>'
 *
 * SPDX-License-Identifier: MIT
 */
#ifndef DI_FAULT_H
#define DI_FAULT_H

#include <errno.h>
#include <limits.h>
#include <math.h>
#include <sched.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <time.h>
#include <unistd.h>

#define DI_FAULT_MAX_ENTRIES 32

/* The instrumented functions; the value indexes the tables below. */
enum di_fault_func {
    DI_FAULT_OPT = 0,
    DI_FAULT_OBS = 1,
    DI_FAULT_SIM = 2,
    DI_FAULT_INIT_SIM = 3,
    DI_FAULT_TRUE_STATES = 4,
    DI_FAULT_TRUE_PARAMETERS = 5,
    DI_FAULT_OPT_DETAILS = 6,
    DI_FAULT_OBS_DETAILS = 7,
    DI_FAULT_NFUNC = 8
};

/* The most values past:N writes. */
#define DI_FAULT_PAST_MAX 64

/* What past: and input: write. */
#define DI_FAULT_MARK 7777.0

enum di_fault_kind {
    DI_FK_RC,
    DI_FK_NAN,
    DI_FK_INF,
    DI_FK_SEGV,
    DI_FK_BUS,
    DI_FK_FPE,
    DI_FK_ABORT,
    DI_FK_HANG,
    DI_FK_SLEEP,
    DI_FK_SPIN,
    DI_FK_PRINT,
    DI_FK_PAST,
    DI_FK_INPUT,
    DI_FK_MUNLOCKALL,
    DI_FK_SCHED_OTHER,
    DI_FK_EXIT,
    DI_FK_RAISE_TERM,
    DI_FK_KILL_TERM
};

struct di_fault_entry {
    int func;        /* enum di_fault_func */
    int every;       /* 0: fire at call index n; 1: fire when i % n == n - 1 */
    unsigned long n; /* call index, or the period M */
    int kind;        /* enum di_fault_kind */
    long arg;        /* CODE, IDX or US */
};

/* What the caller must do for the current call. */
struct di_fault_hit {
    int rc;             /* code to return if di_fault_enter returned 1 */
    unsigned n_poison;  /* number of output elements to overwrite */
    unsigned long idx[DI_FAULT_MAX_ENTRIES];
    double value[DI_FAULT_MAX_ENTRIES];
    unsigned long past;  /* values to write past the end of the output */
    unsigned n_input;    /* number of const-input elements to overwrite */
    unsigned long input_idx[DI_FAULT_MAX_ENTRIES];
};

static const char *const di_fault_func_names[DI_FAULT_NFUNC] = {
    "makeOptStep",   "makeObsStep",       "makeSimStep",       "initSimApp",
    "getTrueStates", "getTrueParameters", "getOptStepDetails", "getObsStepDetails"};
/* Length of the output array that nan:/inf: may write: ucur, xcur, meascur (0: none). */
static const unsigned long di_fault_out_len[DI_FAULT_NFUNC] = {1, 2, 2, 0, 0, 0, 0, 0};
/* The const input that print shows and input: writes, and its length: xcur, ycur, ucur
 * (initSimApp and the queries have none). */
static const char *const di_fault_in_names[DI_FAULT_NFUNC] = {
    "xcur", "ycur", "ucur", "nothing", "nothing", "nothing", "nothing", "nothing"};
static const unsigned long di_fault_in_len[DI_FAULT_NFUNC] = {2, 2, 1, 0, 0, 0, 0, 0};

static struct di_fault_entry di_fault_entries[DI_FAULT_MAX_ENTRIES];
static unsigned di_fault_nentries;
static int di_fault_loaded;
static unsigned long di_fault_calls[DI_FAULT_NFUNC];

static const char *di_fault_skip_blanks(const char *s)
{
    while (*s == ' ' || *s == '\t')
        s++;
    return s;
}

/* Parses a decimal number without sign; returns NULL if there is none or it overflows. */
static const char *di_fault_parse_ulong(const char *s, unsigned long max, unsigned long *out)
{
    unsigned long v = 0;
    if (*s < '0' || *s > '9')
        return NULL;
    while (*s >= '0' && *s <= '9') {
        unsigned long d = (unsigned long)(*s - '0');
        if (v > (max - d) / 10)
            return NULL;
        v = v * 10 + d;
        s++;
    }
    *out = v;
    return s;
}

/* 1 if s starts with word; then *rest points after it. */
static int di_fault_word(const char *s, const char *word, const char **rest)
{
    size_t n = strlen(word);
    if (strncmp(s, word, n) != 0)
        return 0;
    *rest = s + n;
    return 1;
}

/* Parses one ENTRY at s; returns the position after it, or NULL on error. */
static const char *di_fault_parse_entry(const char *s, struct di_fault_entry *e)
{
    unsigned long v;
    const char *r;
    int f;

    e->func = -1;
    for (f = 0; f < DI_FAULT_NFUNC; f++) {
        if (di_fault_word(s, di_fault_func_names[f], &r) && *r == '@') {
            e->func = f;
            s = r + 1;
            break;
        }
    }
    if (e->func < 0)
        return NULL;

    e->every = 0;
    if (*s == '%') {
        e->every = 1;
        s++;
    }
    s = di_fault_parse_ulong(s, ULONG_MAX, &e->n);
    if (s == NULL || (e->every && e->n == 0) || *s != '=')
        return NULL;
    s++;

    e->arg = 0;
    if (di_fault_word(s, "rc:", &r) || di_fault_word(s, "exit:", &r)) {
        int negative = 0;
        e->kind = s[0] == 'r' ? DI_FK_RC : DI_FK_EXIT;
        if (*r == '-' || *r == '+') {
            negative = *r == '-';
            r++;
        }
        r = di_fault_parse_ulong(r, (unsigned long)INT_MAX + (negative ? 1UL : 0UL), &v);
        if (r == NULL)
            return NULL;
        e->arg = negative ? -(long)v : (long)v;
        return r;
    }
    if (di_fault_word(s, "nan:", &r) || di_fault_word(s, "inf:", &r)) {
        e->kind = s[0] == 'n' ? DI_FK_NAN : DI_FK_INF;
        r = di_fault_parse_ulong(r, ULONG_MAX, &v);
        if (r == NULL || v >= di_fault_out_len[e->func])
            return NULL;
        e->arg = (long)v;
        return r;
    }
    if (di_fault_word(s, "sleep:", &r) || di_fault_word(s, "spin:", &r)) {
        e->kind = s[1] == 'l' ? DI_FK_SLEEP : DI_FK_SPIN;
        r = di_fault_parse_ulong(r, (unsigned long)LONG_MAX, &v);
        if (r == NULL)
            return NULL;
        e->arg = (long)v;
        return r;
    }
    if (di_fault_word(s, "segv", &r)) {
        e->kind = DI_FK_SEGV;
        return r;
    }
    if (di_fault_word(s, "bus", &r)) {
        e->kind = DI_FK_BUS;
        return r;
    }
    if (di_fault_word(s, "fpe", &r)) {
        e->kind = DI_FK_FPE;
        return r;
    }
    if (di_fault_word(s, "abort", &r)) {
        e->kind = DI_FK_ABORT;
        return r;
    }
    if (di_fault_word(s, "hang", &r)) {
        e->kind = DI_FK_HANG;
        return r;
    }
    if (di_fault_word(s, "past:", &r)) {
        e->kind = DI_FK_PAST;
        r = di_fault_parse_ulong(r, ULONG_MAX, &v);
        if (r == NULL || v == 0 || v > DI_FAULT_PAST_MAX)
            return NULL;
        e->arg = (long)v;
        return r;
    }
    if (di_fault_word(s, "input:", &r)) {
        e->kind = DI_FK_INPUT;
        r = di_fault_parse_ulong(r, ULONG_MAX, &v);
        if (r == NULL || v >= di_fault_in_len[e->func])
            return NULL;
        e->arg = (long)v;
        return r;
    }
    if (di_fault_word(s, "munlockall", &r)) {
        e->kind = DI_FK_MUNLOCKALL;
        return r;
    }
    if (di_fault_word(s, "sched_other", &r)) {
        e->kind = DI_FK_SCHED_OTHER;
        return r;
    }
    if (di_fault_word(s, "print", &r)) {
        e->kind = DI_FK_PRINT;
        return r;
    }
    if (di_fault_word(s, "raise:term", &r)) {
        e->kind = DI_FK_RAISE_TERM;
        return r;
    }
    if (di_fault_word(s, "kill:term", &r)) {
        e->kind = DI_FK_KILL_TERM;
        return r;
    }
    return NULL;
}

/* Reads and parses EMB_FAULT into the entry table (empty on error). */
static void di_fault_load(void)
{
    const char *value = getenv("EMB_FAULT");
    const char *s;
    unsigned n = 0;

    di_fault_nentries = 0;
    if (value == NULL)
        return;
    s = di_fault_skip_blanks(value);
    if (*s == '\0')
        return; /* set but empty: no faults */
    for (;;) {
        if (n == DI_FAULT_MAX_ENTRIES)
            goto bad;
        s = di_fault_parse_entry(s, &di_fault_entries[n]);
        if (s == NULL)
            goto bad;
        n++;
        s = di_fault_skip_blanks(s);
        if (*s == '\0')
            break;
        if (*s != ',')
            goto bad;
        s = di_fault_skip_blanks(s + 1);
    }
    di_fault_nentries = n;
    return;
bad:
    fprintf(stderr, "EMB_FAULT: cannot parse '%s'\n", value);
    di_fault_nentries = 0;
}

static void di_fault_sleep_us(long us)
{
    struct timespec req;
    struct timespec rem;
    req.tv_sec = (time_t)(us / 1000000L);
    req.tv_nsec = (us % 1000000L) * 1000L;
    while (nanosleep(&req, &rem) != 0 && errno == EINTR)
        req = rem;
}

static void di_fault_spin_us(long us)
{
    struct timespec now;
    struct timespec start;
    clock_gettime(CLOCK_MONOTONIC, &start);
    do {
        clock_gettime(CLOCK_MONOTONIC, &now);
    } while ((now.tv_sec - start.tv_sec) * 1000000L + (now.tv_nsec - start.tv_nsec) / 1000L < us);
}

static void di_fault_segv(void)
{
    volatile int *volatile target = NULL;
    *target = 1;
    raise(SIGSEGV); /* only reached if the store did not fault */
}

/* Prints the call's input (di_fault_in_names) to stderr in one line. */
static void di_fault_print(int func, unsigned long call, const double in[])
{
    unsigned long i;
    fprintf(stderr, "EMB_FAULT: %s call %lu: %s =", di_fault_func_names[func], call,
            di_fault_in_names[func]);
    for (i = 0; in != NULL && i < di_fault_in_len[func]; i++)
        fprintf(stderr, " %.17g", in[i]);
    fprintf(stderr, "%s\n", in == NULL ? " NULL" : "");
}

/*
 * Called first thing by a step function with its input (di_fault_in_names,
 * for print). Counts the call, then applies the
 * entries that match it, in the order written: sleep and print go on;
 * segv/bus/fpe/abort/hang do not come back (unless a signal handler
 * returns); rc fills hit->rc and returns 1, and the caller must return that
 * code at once without changing any state; nan/inf are recorded in hit for
 * di_fault_poison. Returns 0 if the step must run normally.
 */
static int di_fault_enter(int func, const double in[], struct di_fault_hit *hit)
{
    unsigned long call;
    unsigned k;

    hit->rc = 0;
    hit->n_poison = 0;
    hit->past = 0;
    hit->n_input = 0;
    if (!di_fault_loaded) {
        di_fault_load();
        di_fault_loaded = 1;
    }
    call = di_fault_calls[func]++;
    for (k = 0; k < di_fault_nentries; k++) {
        const struct di_fault_entry *e = &di_fault_entries[k];
        if (e->func != func)
            continue;
        if (e->every ? call % e->n != e->n - 1 : call != e->n)
            continue;
        switch (e->kind) {
        case DI_FK_RC:
            hit->rc = (int)e->arg;
            return 1;
        case DI_FK_NAN:
        case DI_FK_INF:
            hit->idx[hit->n_poison] = (unsigned long)e->arg;
            hit->value[hit->n_poison] = e->kind == DI_FK_NAN ? NAN : INFINITY;
            hit->n_poison++;
            break;
        case DI_FK_SEGV:
            di_fault_segv();
            break;
        case DI_FK_BUS:
            raise(SIGBUS);
            break;
        case DI_FK_FPE:
            raise(SIGFPE);
            break;
        case DI_FK_ABORT:
            abort();
        case DI_FK_HANG:
            for (;;)
                pause();
        case DI_FK_SLEEP:
            di_fault_sleep_us(e->arg);
            break;
        case DI_FK_SPIN:
            di_fault_spin_us(e->arg);
            break;
        case DI_FK_PRINT:
            di_fault_print(func, call, in);
            break;
        case DI_FK_PAST:
            hit->past = (unsigned long)e->arg;
            break;
        case DI_FK_INPUT:
            hit->input_idx[hit->n_input++] = (unsigned long)e->arg;
            break;
        case DI_FK_MUNLOCKALL:
            munlockall();
            break;
        case DI_FK_SCHED_OTHER: {
            struct sched_param sp;
            memset(&sp, 0, sizeof sp);
            sched_setscheduler(0, SCHED_OTHER, &sp); /* 0: the calling thread */
            break;
        }
        case DI_FK_EXIT:
            exit((int)e->arg);
        case DI_FK_RAISE_TERM:
            raise(SIGTERM);
            break;
        case DI_FK_KILL_TERM:
            kill(getpid(), SIGTERM);
            break;
        default:
            break;
        }
    }
    return 0;
}

/*
 * Applies what di_fault_enter recorded to the output `out` of `len` values and to the
 * const input `in` (NULL for the queries): NaN/+Inf into output elements, DI_FAULT_MARK
 * past the end of the output and into input elements. NULL arrays are left alone.
 */
static void di_fault_poison(const struct di_fault_hit *hit, double out[], unsigned long len,
                            const double in[])
{
    unsigned k;
    unsigned long i;
    if (out != NULL) {
        for (k = 0; k < hit->n_poison; k++)
            out[hit->idx[k]] = hit->value[k];
        for (i = 0; i < hit->past; i++)
            out[len + i] = DI_FAULT_MARK;
    }
    if (in != NULL)
        for (k = 0; k < hit->n_input; k++)
            ((double *)in)[hit->input_idx[k]] = DI_FAULT_MARK; /* what a faulty plugin does */
}

#endif /* DI_FAULT_H */
