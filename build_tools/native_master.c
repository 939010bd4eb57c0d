/* native_master.c: a small native FMI 2.0 co-simulation master for grindfmu's FMUs, a host with no Python of its own.
 *
 * It loads two FMUs (unzipped) with dlopen, either runtime: the C twins, which need no
 * Python at all, or the Python-backed FMUs, whose runtime finds and starts a libpython
 * itself. It connects them as build_tools/system.py
 * does (controller.voltage -> plant.voltage, plant.pressure -> controller.pressure,
 * plant.force -> controller.force), and runs the 40 N step (SYSTEM.md section 8, case 1)
 * in the Gauss-Seidel order of build_tools/cosim.py: at each t_k the controller reads the
 * plant's outputs at t_k and steps, then the plant reads the new voltage and steps to t_k+1.
 * So it gives the same numbers as `grindfmu run --case step` with the same FMUs.
 *
 * Build (the FMI headers are in any grindfmu FMU's sources/ folder):
 *
 *     gcc -std=c99 -O2 -Wall -Wextra -I GrindingController/sources -o master native_master.c -ldl -lm -lpthread
 *
 * Run, with the FMUs unzipped into folders:
 *
 *     ./master GrindingController PneumaticPlant [stop_time_s [step_s [thread]]]
 *
 * With "thread" the loop runs in a second host thread, one that the FMUs have never
 * seen (for a Python-backed FMU: a thread without a Python thread state). It prints the
 * final contact force, the cost per step of the loop and of the controller's calls alone
 * (set inputs, doStep, get outputs), and whether libpython is mapped into the process
 * (never for the C twins; for the Python-backed FMUs their runtime loaded it).
 */
#define _XOPEN_SOURCE 700

#include <dlfcn.h>
#include <limits.h>
#include <pthread.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"

/* the FMI functions this master calls */
typedef struct {
    void *library;
    char guid[128];
    char identifier[128];
    char *xml;
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization_mode;
    fmi2ExitInitializationModeTYPE *exit_initialization_mode;
    fmi2TerminateTYPE *terminate;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2Component instance;
} Fmu;

static void logger(fmi2ComponentEnvironment environment, fmi2String instance_name, fmi2Status status,
                   fmi2String category, fmi2String message, ...) {
    static const char *const labels[] = {"OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"};
    va_list args;
    (void)environment;
    (void)category;
    fprintf(stderr, "[%s] %s: ", status <= fmi2Pending ? labels[status] : "?", instance_name);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void fail(const char *format, ...) {
    va_list args;
    va_start(args, format);
    fputs("master: ", stderr);
    vfprintf(stderr, format, args);
    fputc('\n', stderr);
    va_end(args);
    exit(1);
}

static void check(fmi2Status status, const char *what) {
    if (status > fmi2Warning) fail("%s returned status %d", what, (int)status);
}

static char *read_file(const char *path) {
    FILE *f = fopen(path, "rb");
    long size;
    char *text;
    if (f == NULL) fail("cannot open %s", path);
    fseek(f, 0, SEEK_END);
    size = ftell(f);
    fseek(f, 0, SEEK_SET);
    text = malloc((size_t)size + 1);
    if (text == NULL || fread(text, 1, (size_t)size, f) != (size_t)size) fail("cannot read %s", path);
    text[size] = '\0';
    fclose(f);
    return text;
}

/* the value of attribute `name` inside the element that starts at `element` */
static int attribute(const char *element, const char *name, char *out, size_t size) {
    const char *end = strchr(element, '>');
    char key[64];
    const char *p;
    size_t n;
    snprintf(key, sizeof key, " %s=\"", name);
    p = strstr(element, key);
    if (p == NULL || (end != NULL && p > end)) return 0;
    p += strlen(key);
    n = strcspn(p, "\"");
    if (n + 1 > size) return 0;
    memcpy(out, p, n);
    out[n] = '\0';
    return 1;
}

/* value reference of the variable called `name`, from modelDescription.xml */
static fmi2ValueReference value_reference(const Fmu *fmu, const char *name) {
    const char *p = fmu->xml;
    char text[128];
    while ((p = strstr(p, "<ScalarVariable")) != NULL) {
        if (attribute(p, "name", text, sizeof text) && strcmp(text, name) == 0) {
            if (!attribute(p, "valueReference", text, sizeof text)) break;
            return (fmi2ValueReference)strtoul(text, NULL, 10);
        }
        p++;
    }
    fail("%s has no variable %s", fmu->identifier, name);
    return 0;
}

static void *symbol(Fmu *fmu, const char *name) {
    void *f = dlsym(fmu->library, name);
    if (f == NULL) fail("%s does not export %s", fmu->identifier, name);
    return f;
}

static void load(Fmu *fmu, const char *folder, const fmi2CallbackFunctions *callbacks, const char *instance_name) {
    char path[4096], uri[4200], absolute[PATH_MAX];
    const char *cosimulation;
    snprintf(path, sizeof path, "%s/modelDescription.xml", folder);
    fmu->xml = read_file(path);
    if (!attribute(strstr(fmu->xml, "<fmiModelDescription"), "guid", fmu->guid, sizeof fmu->guid))
        fail("%s has no guid", path);
    cosimulation = strstr(fmu->xml, "<CoSimulation");
    if (cosimulation == NULL || !attribute(cosimulation, "modelIdentifier", fmu->identifier, sizeof fmu->identifier))
        fail("%s is not a co-simulation FMU", path);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", folder, fmu->identifier);
    fmu->library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (fmu->library == NULL) fail("cannot load %s: %s", path, dlerror());
    *(void **)&fmu->instantiate = symbol(fmu, "fmi2Instantiate");
    *(void **)&fmu->free_instance = symbol(fmu, "fmi2FreeInstance");
    *(void **)&fmu->setup_experiment = symbol(fmu, "fmi2SetupExperiment");
    *(void **)&fmu->enter_initialization_mode = symbol(fmu, "fmi2EnterInitializationMode");
    *(void **)&fmu->exit_initialization_mode = symbol(fmu, "fmi2ExitInitializationMode");
    *(void **)&fmu->terminate = symbol(fmu, "fmi2Terminate");
    *(void **)&fmu->set_real = symbol(fmu, "fmi2SetReal");
    *(void **)&fmu->get_real = symbol(fmu, "fmi2GetReal");
    *(void **)&fmu->do_step = symbol(fmu, "fmi2DoStep");
    if (realpath(folder, absolute) == NULL) fail("cannot resolve %s", folder);
    snprintf(uri, sizeof uri, "file://%s/resources", absolute);
    fmu->instance = fmu->instantiate(instance_name, fmi2CoSimulation, fmu->guid, uri, callbacks, fmi2False, fmi2False);
    if (fmu->instance == NULL) fail("fmi2Instantiate of %s failed", fmu->identifier);
}

static double force_ref_of(double t) { return t > 0.0 ? 40.0 : 0.0; }  /* build_tools.cases.step_force */

static int libpython_mapped(void) {
#ifdef __linux__
    FILE *maps = fopen("/proc/self/maps", "r");
    char line[4096];
    int found = 0;
    if (maps == NULL) return -1;
    while (fgets(line, sizeof line, maps))
        if (strstr(line, "libpython")) found = 1;
    fclose(maps);
    return found;
#else
    return -1;
#endif
}

static double seconds(const struct timespec *a, const struct timespec *b) {
    return (double)(b->tv_sec - a->tv_sec) + (double)(b->tv_nsec - a->tv_nsec) * 1e-9;
}

typedef struct {
    Fmu *controller, *plant;
    double stop_time, step;
    fmi2ValueReference c_in[4], c_out[3], p_in[5], p_out[4];
    double c_values[3], p_values[4];
    long n;
    double loop_s, controller_s;
} Run;

/* the Gauss-Seidel loop of build_tools/cosim.py, timed */
static void *run_loop(void *argument) {
    Run *r = (Run *)argument;
    Fmu *controller = r->controller, *plant = r->plant;
    double in[5];
    long k;
    struct timespec t0, t1, c0, c1;
    r->n = (long)nearbyint(r->stop_time / r->step) + 1;
    r->controller_s = 0.0;
    clock_gettime(CLOCK_MONOTONIC, &t0);
    for (k = 0; k < r->n; k++) {
        double t = (double)k * r->step;
        in[0] = force_ref_of(t); in[1] = 0.0; in[2] = r->p_values[0]; in[3] = r->p_values[1];
        clock_gettime(CLOCK_MONOTONIC, &c0);
        check(controller->set_real(controller->instance, r->c_in, 4, in), "controller setReal");
        check(controller->do_step(controller->instance, t, r->step, fmi2True), "controller doStep");
        check(controller->get_real(controller->instance, r->c_out, 3, r->c_values), "controller getReal");
        clock_gettime(CLOCK_MONOTONIC, &c1);
        r->controller_s += seconds(&c0, &c1);
        in[0] = 0.0; in[1] = 0.0; in[2] = 0.0; in[3] = 0.0; in[4] = r->c_values[0];
        check(plant->set_real(plant->instance, r->p_in, 5, in), "plant setReal");
        if (k < r->n - 1) {  /* the last row records the plant at stop_time without stepping past it */
            check(plant->do_step(plant->instance, t, r->step, fmi2True), "plant doStep");
            check(plant->get_real(plant->instance, r->p_out, 4, r->p_values), "plant getReal");
        }
    }
    clock_gettime(CLOCK_MONOTONIC, &t1);
    r->loop_s = seconds(&t0, &t1);
    return NULL;
}

int main(int argc, char **argv) {
    fmi2CallbackFunctions callbacks = {logger, calloc, free, NULL, NULL};
    Fmu controller = {0}, plant = {0};
    Run r = {0};
    int threaded = argc > 5 && strcmp(argv[5], "thread") == 0;
    double in[5];
    if (argc < 3) {
        fprintf(stderr, "usage: %s CONTROLLER_DIR PLANT_DIR [stop_time_s [step_s [thread]]]\n", argv[0]);
        return 2;
    }
    r.stop_time = argc > 3 ? atof(argv[3]) : 2.0;
    r.step = argc > 4 ? atof(argv[4]) : 1e-3;
    if (!(r.stop_time > 0.0) || !(r.step > 0.0)) fail("stop time and step must be positive");
    r.controller = &controller;
    r.plant = &plant;
    load(&controller, argv[1], &callbacks, "controller");
    load(&plant, argv[2], &callbacks, "plant");
    r.c_in[0] = value_reference(&controller, "force_ref");
    r.c_in[1] = value_reference(&controller, "angle");
    r.c_in[2] = value_reference(&controller, "pressure");
    r.c_in[3] = value_reference(&controller, "force");
    r.c_out[0] = value_reference(&controller, "voltage");
    r.c_out[1] = value_reference(&controller, "pressure_ref");
    r.c_out[2] = value_reference(&controller, "cylinder_force_ref");
    r.p_in[0] = value_reference(&plant, "angle");
    r.p_in[1] = value_reference(&plant, "surface_offset");
    r.p_in[2] = value_reference(&plant, "disturbance_force");
    r.p_in[3] = value_reference(&plant, "valve_disturbance");
    r.p_in[4] = value_reference(&plant, "voltage");
    r.p_out[0] = value_reference(&plant, "pressure");
    r.p_out[1] = value_reference(&plant, "force");
    r.p_out[2] = value_reference(&plant, "position");
    r.p_out[3] = value_reference(&plant, "cylinder_force");

    check(controller.setup_experiment(controller.instance, fmi2False, 0.0, 0.0, fmi2False, 0.0), "controller setup");
    check(controller.enter_initialization_mode(controller.instance), "controller enterInitializationMode");
    check(plant.setup_experiment(plant.instance, fmi2False, 0.0, 0.0, fmi2False, 0.0), "plant setup");
    check(plant.enter_initialization_mode(plant.instance), "plant enterInitializationMode");
    /* the plant initializes first; the controller then reads its initial outputs */
    in[0] = 0.0; in[1] = 0.0; in[2] = 0.0; in[3] = 0.0; in[4] = r.c_values[0];
    check(plant.set_real(plant.instance, r.p_in, 5, in), "plant setReal");
    check(plant.exit_initialization_mode(plant.instance), "plant exitInitializationMode");
    check(plant.get_real(plant.instance, r.p_out, 4, r.p_values), "plant getReal");
    in[0] = force_ref_of(0.0); in[1] = 0.0; in[2] = r.p_values[0]; in[3] = r.p_values[1];
    check(controller.set_real(controller.instance, r.c_in, 4, in), "controller setReal");
    check(controller.exit_initialization_mode(controller.instance), "controller exitInitializationMode");
    check(controller.get_real(controller.instance, r.c_out, 3, r.c_values), "controller getReal");

    if (threaded) {
        pthread_t thread;
        if (pthread_create(&thread, NULL, run_loop, &r) != 0) fail("cannot start a thread");
        pthread_join(thread, NULL);
    } else {
        run_loop(&r);
    }

    printf("40 N step, %g s at %g s, %ld steps%s\n", r.stop_time, r.step, r.n, threaded ? ", in a second thread" : "");
    printf("force = %.17g N\n", r.p_values[1]);
    printf("pressure = %.17g bar\n", r.p_values[0]);
    printf("voltage = %.17g V\n", r.c_values[0]);
    printf("us per step = %.4f\n", r.loop_s * 1e6 / (double)r.n);
    printf("controller us per step = %.4f\n", r.controller_s * 1e6 / (double)r.n);
    printf("libpython: %s\n", libpython_mapped() == 1 ? "loaded" : libpython_mapped() == 0 ? "not loaded" : "unknown");

    check(controller.terminate(controller.instance), "controller terminate");
    check(plant.terminate(plant.instance), "plant terminate");
    controller.free_instance(controller.instance);
    plant.free_instance(plant.instance);
    dlclose(controller.library);
    dlclose(plant.library);
    free(controller.xml);
    free(plant.xml);
    return 0;
}
