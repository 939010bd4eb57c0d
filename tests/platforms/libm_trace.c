/* libm_trace.c: records the argument of every exp, tanh, cos, sin and log call of a process (LD_PRELOAD, Linux).
 *
 * Each call appends "<function index> <16 hex digits of the argument's bits>" to the file
 * $LIBM_TRACE, then returns what glibc returns. tests/test_platforms.py replays the arguments
 * through libm_probe.c built for another platform, to see which function gives other bits there.
 */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

static FILE *out;

static void record(int function, double x) {
    unsigned long long bits;
    memcpy(&bits, &x, sizeof bits);
    if (out == NULL) out = fopen(getenv("LIBM_TRACE"), "w");
    if (out != NULL) fprintf(out, "%d %016llx\n", function, bits);
}

#define TRACE(name, index)                                        \
    double name(double x) {                                       \
        static double (*real)(double);                            \
        if (real == NULL) *(void **)&real = dlsym(RTLD_NEXT, #name); \
        record(index, x);                                         \
        return real(x);                                           \
    }

TRACE(exp, 0)
TRACE(tanh, 1)
TRACE(cos, 2)
TRACE(sin, 3)
TRACE(log, 4)
