/* libm_probe.c: evaluates recorded calls (libm_trace.c's file) with this platform's C library.
 *
 *     libm_probe ARGUMENTS RESULTS
 *
 * Each line "<function index> <argument bits>" of ARGUMENTS gives a line "<function index>
 * <result bits>" in RESULTS (0 exp, 1 tanh, 2 cos, 3 sin, 4 log). Built with the FMUs'
 * compiler and flags for each platform, it shows where that platform's results differ.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

int main(int argc, char **argv) {
    FILE *in, *out;
    int function;
    unsigned long long bits;
    if (argc != 3 || (in = fopen(argv[1], "r")) == NULL || (out = fopen(argv[2], "w")) == NULL) return 2;
    while (fscanf(in, "%d %llx", &function, &bits) == 2) {
        double x, y;
        memcpy(&x, &bits, sizeof x);
        switch (function) {
            case 0: y = exp(x); break;
            case 1: y = tanh(x); break;
            case 2: y = cos(x); break;
            case 3: y = sin(x); break;
            default: y = log(x); break;
        }
        memcpy(&bits, &y, sizeof bits);
        fprintf(out, "%d %016llx\n", function, bits);
    }
    return fclose(out) != 0;
}
