/* embedded_python_host.c: a C host with a Python interpreter of its own (it links libpython), which
 * finalizes that interpreter while an instance of a Python-backed FMU is alive, as a Python-scripted
 * simulator does when its script ends (tests/test_lifecycle.py).
 *
 *     embedded_python_host FMU_DIR MODE
 *
 * MODE: finalize   - Py_FinalizeEx, then every FMI call on the instance, then fmi2FreeInstance, then two
 *                    instantiations
 *       atexit     - the same calls from a C atexit handler, after Py_FinalizeEx and the end of main
 *       py_exit    - Py_Exit(0) (finalize, then exit()), the calls from the atexit handler
 *       never_free - Py_FinalizeEx and the end of main, without ever freeing the instance
 *       reinitialize - Py_FinalizeEx, Py_InitializeEx again: the old instance's doStep, then a new instance
 *                    of the same FMU stepped in the new interpreter
 * It prints the voltage after 50 samples and the status of each call afterwards.
 */
#include <Python.h>

#include "fmu2_host.h"

static Fmu fmu;
static Ports ports;

static void calls_after_finalization(void) {
    double voltage = -1.0, pressure = 1.0;
    fmi2FMUstate state = NULL;
    int k;
    printf("doStep %d\n", (int)fmu.do_step(fmu.instance, 0.05, 1e-3, fmi2True));
    printf("setReal %d\n", (int)fmu.set_real(fmu.instance, &ports.pressure, 1, &pressure));
    printf("getReal %d\n", (int)fmu.get_real(fmu.instance, &ports.voltage, 1, &voltage));
    printf("getFMUstate %d\n", (int)fmu.get_state(fmu.instance, &state));
    printf("reset %d\n", (int)fmu.reset(fmu.instance));
    printf("terminate %d\n", (int)fmu.terminate(fmu.instance));
    fmu.free_instance(fmu.instance);
    printf("freed\n");
    for (k = 0; k < 2; k++) {  /* a new instance is refused, and again: the refusal leaves nothing locked */
        fmi2Component late = fmu.instantiate("late", fmi2CoSimulation, fmu.guid, fmu.resources, &CALLBACKS,
                                             fmi2False, fmi2False);
        printf("instantiate %s\n", late == NULL ? "refused" : "made");
        if (late != NULL) fmu.free_instance(late);
    }
    fflush(stdout);
}

int main(int argc, char **argv) {
    const char *mode = argc > 2 ? argv[2] : "";
    if (argc < 3) die("usage: embedded_python_host FMU_DIR MODE");
    Py_InitializeEx(0);
    fmu_load(&fmu, argv[1], &ports);
    controller_start(&fmu, &ports, "embedded");
    printf("voltage %.17g\n", controller_steps(&fmu, &ports, 0, 50));
    fflush(stdout);
    if (strcmp(mode, "finalize") == 0) {
        if (Py_FinalizeEx() != 0) die("Py_FinalizeEx failed");
        calls_after_finalization();
    } else if (strcmp(mode, "atexit") == 0) {
        atexit(calls_after_finalization);
        if (Py_FinalizeEx() != 0) die("Py_FinalizeEx failed");
    } else if (strcmp(mode, "py_exit") == 0) {
        atexit(calls_after_finalization);
        Py_Exit(0);
    } else if (strcmp(mode, "never_free") == 0) {
        if (Py_FinalizeEx() != 0) die("Py_FinalizeEx failed");
    } else if (strcmp(mode, "reinitialize") == 0) {
        Fmu again = fmu;
        if (Py_FinalizeEx() != 0) die("Py_FinalizeEx failed");
        Py_InitializeEx(0);
        printf("doStep %d\n", (int)fmu.do_step(fmu.instance, 0.05, 1e-3, fmi2True));
        controller_start(&again, &ports, "again");
        printf("voltage %.17g\n", controller_steps(&again, &ports, 0, 50));
        again.free_instance(again.instance);
        fmu.free_instance(fmu.instance);
        if (Py_FinalizeEx() != 0) die("Py_FinalizeEx failed");
    } else {
        die("unknown mode");
    }
    return 0;
}
