/* native_master.c: a small native FMI co-simulation master for grindfmu's FMUs, a host with no Python of its own.
 *
 * It loads two FMUs (unzipped) with dlopen, FMI 2.0 or 3.0 (read from each
 * modelDescription.xml) and either runtime: the C twins, which need no Python at
 * all, or the Python-backed FMUs, whose runtime finds and starts a libpython itself.
 * It connects them as build_tools/cosim/system.py does (controller.voltage -> plant.voltage,
 * plant.pressure -> controller.pressure, plant.force -> controller.force), and runs
 * the 40 N step (case 1 of Experiment 2, docs/model.md) in the Gauss-Seidel order of
 * build_tools/cosim/master.py: at each t_k the controller reads the plant's outputs at t_k
 * and steps, then the plant reads the new voltage and steps to t_k+1. So it gives the
 * same numbers as `grindfmu run --case step` with the same FMUs.
 *
 * Build (the FMI 2.0 and 3.0 headers ship with fmpy, in its folder c-code/), for this
 * machine or, with zig cc (pip install ziglang), for the others it runs on (Windows:
 * -target x86_64-windows-gnu, without -ldl; aarch64 Linux: -target aarch64-linux-gnu.2.17):
 *
 *     gcc -std=c99 -O2 -Wall -Wextra -I FMPY/c-code -o master native_master.c -ldl -lm -lpthread
 *
 * Run, with the FMUs unzipped into folders:
 *
 *     ./master GrindingController PneumaticPlant [stop_time_s [step_s [OPTION...]]]
 *
 * It loads each FMU's binary of the platform it was built for (binaries/win64/NAME.dll on
 * Windows, ...). The options:
 *   thread        the loop runs in a second host thread, one that the FMUs have never seen
 *                 (for a Python-backed FMU: a thread without a Python thread state);
 *   input=FILE    the experiment inputs of every step from FILE instead of the 40 N step:
 *                 a header line "force_ref angle surface_offset disturbance_force
 *                 valve_disturbance", then one line per communication step with the five
 *                 values as the 16 hex digits of their IEEE-754 bits (exact on every C library);
 *   series=FILE   write every step's row to FILE: the controller's voltage, pressure_ref and
 *                 cylinder_force_ref computed at t_k and the plant's pressure, force, position
 *                 and cylinder_force at t_k, each as the 16 hex digits of its bits, so that two
 *                 runs compare bit for bit with cmp;
 *   profile       for measuring the loop, not timing it: no clock is read inside the loop, a
 *                 line "master: first doStep" / "master: last doStep done" goes to stderr (one
 *                 write each, a marker for strace) around the loop, and if the process has an
 *                 allocation counter (grindfmu_allocations, build_tools/bench/alloc_counter.c,
 *                 LD_PRELOAD), the allocations between the markers are printed.
 * It prints the final contact force, the cost per step of the loop and of the controller's
 * calls alone (set inputs, doStep, get outputs), and whether libpython is mapped into the
 * process (never for the C twins; for the Python-backed FMUs their runtime loaded it).
 */
#define _XOPEN_SOURCE 700

#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#endif
#include <limits.h>
#include <pthread.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

/* the platform: its binaries' folders (FMI 2.0, FMI 3.0; "" where the standard names none) and loader */
#if defined(_WIN32)
#define PLATFORM2 "win64"
#define PLATFORM3 "x86_64-windows"
#define EXTENSION ".dll"
#elif defined(__APPLE__) && defined(__aarch64__)
#define PLATFORM2 "darwin64"
#define PLATFORM3 "aarch64-darwin"
#define EXTENSION ".dylib"
#elif defined(__APPLE__)
#define PLATFORM2 "darwin64"
#define PLATFORM3 "x86_64-darwin"
#define EXTENSION ".dylib"
#elif defined(__aarch64__)
#define PLATFORM2 ""
#define PLATFORM3 "aarch64-linux"
#define EXTENSION ".so"
#else
#define PLATFORM2 "linux64"
#define PLATFORM3 "x86_64-linux"
#define EXTENSION ".so"
#endif

#ifdef _WIN32
static void *open_library(const char *path) { return (void *)LoadLibraryA(path); }
static void close_library(void *library) { FreeLibrary((HMODULE)library); }
static void *library_symbol(void *library, const char *name) {
    void *p;
    FARPROC f = GetProcAddress((HMODULE)library, name);
    memcpy(&p, &f, sizeof p);
    return p;
}
static const char *library_error(void) { return "LoadLibrary failed"; }
static void *process_symbol(const char *name) { return library_symbol(GetModuleHandleA(NULL), name); }
static int absolute_path(const char *path, char *out, size_t size) { return _fullpath(out, path, size) != NULL; }
#else
static void *open_library(const char *path) { return dlopen(path, RTLD_NOW | RTLD_LOCAL); }
static void close_library(void *library) { dlclose(library); }
static void *library_symbol(void *library, const char *name) { return dlsym(library, name); }
static const char *library_error(void) { return dlerror(); }
static void *process_symbol(const char *name) { return dlsym(RTLD_DEFAULT, name); }
static int absolute_path(const char *path, char *out, size_t size) {
    char resolved[PATH_MAX];
    if (realpath(path, resolved) == NULL) return 0;
    snprintf(out, size, "%s", resolved);
    return 1;
}
#endif

/* the FMI functions this master calls, in the version of the FMU */
typedef struct {
    int version;                /* 2 or 3 */
    void *library;
    char guid[128];
    char identifier[128];
    char *xml;
    void *instance;
    fmi2FreeInstanceTYPE *free2;
    fmi2SetupExperimentTYPE *setup_experiment2;
    fmi2EnterInitializationModeTYPE *enter_initialization2;
    fmi2ExitInitializationModeTYPE *exit_initialization2;
    fmi2TerminateTYPE *terminate2;
    fmi2SetRealTYPE *set_real2;
    fmi2GetRealTYPE *get_real2;
    fmi2DoStepTYPE *do_step2;
    fmi3FreeInstanceTYPE *free3;
    fmi3EnterInitializationModeTYPE *enter_initialization3;
    fmi3ExitInitializationModeTYPE *exit_initialization3;
    fmi3TerminateTYPE *terminate3;
    fmi3SetFloat64TYPE *set_real3;
    fmi3GetFloat64TYPE *get_real3;
    fmi3DoStepTYPE *do_step3;
} Fmu;

static const char *const LABELS[] = {"OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"};

static void logger2(fmi2ComponentEnvironment environment, fmi2String instance_name, fmi2Status status,
                    fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)environment;
    (void)category;
    fprintf(stderr, "[%s] %s: ", status <= fmi2Pending ? LABELS[status] : "?", instance_name);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static void logger3(fmi3InstanceEnvironment environment, fmi3Status status, fmi3String category, fmi3String message) {
    (void)category;
    fprintf(stderr, "[%s] %s: %s\n", status <= fmi3Fatal ? LABELS[status] : "?", (const char *)environment, message);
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

static void check(int status, const char *what) {
    if (status > 1) fail("%s returned status %d", what, status);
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

/* value reference of the variable called `name`, from modelDescription.xml (any FMI version's elements) */
static unsigned value_reference(const Fmu *fmu, const char *name) {
    const char *p = fmu->xml;
    char text[128];
    while ((p = strstr(p, " name=\"")) != NULL) {
        const char *element = p;
        while (element > fmu->xml && *element != '<') element--;
        if (attribute(element, "name", text, sizeof text) && strcmp(text, name) == 0
            && attribute(element, "valueReference", text, sizeof text))
            return (unsigned)strtoul(text, NULL, 10);
        p++;
    }
    fail("%s has no variable %s", fmu->identifier, name);
    return 0;
}

static void *symbol(Fmu *fmu, const char *name) {
    void *f = library_symbol(fmu->library, name);
    if (f == NULL) fail("%s does not export %s", fmu->identifier, name);
    return f;
}

#define LOAD(field, name) *(void **)&fmu->field = symbol(fmu, name)

static void load(Fmu *fmu, const char *folder, const fmi2CallbackFunctions *callbacks, const char *instance_name) {
    char path[4096], uri[4200], absolute[4096], version[16];
    const char *cosimulation, *root, *platform;
    size_t k;
    snprintf(path, sizeof path, "%s/modelDescription.xml", folder);
    fmu->xml = read_file(path);
    root = strstr(fmu->xml, "<fmiModelDescription");
    if (root == NULL || !attribute(root, "fmiVersion", version, sizeof version)) fail("%s is not a model description", path);
    fmu->version = version[0] == '3' ? 3 : 2;
    if (!attribute(root, fmu->version == 3 ? "instantiationToken" : "guid", fmu->guid, sizeof fmu->guid))
        fail("%s has no guid or instantiationToken", path);
    cosimulation = strstr(fmu->xml, "<CoSimulation");
    if (cosimulation == NULL || !attribute(cosimulation, "modelIdentifier", fmu->identifier, sizeof fmu->identifier))
        fail("%s is not a co-simulation FMU", path);
    platform = fmu->version == 3 ? PLATFORM3 : PLATFORM2;
    if (platform[0] == '\0') fail("FMI %d.0 names no platform for this machine", fmu->version);
    snprintf(path, sizeof path, "%s/binaries/%s/%s%s", folder, platform, fmu->identifier, EXTENSION);
    fmu->library = open_library(path);
    if (fmu->library == NULL) fail("cannot load %s: %s", path, library_error());
    if (!absolute_path(folder, absolute, sizeof absolute)) fail("cannot resolve %s", folder);
    for (k = 0; absolute[k] != '\0'; k++)
        if (absolute[k] == '\\') absolute[k] = '/';   /* Windows: C:/a/b, which both URIs and paths take */
    if (fmu->version == 2) {
        fmi2InstantiateTYPE *instantiate;
        *(void **)&instantiate = symbol(fmu, "fmi2Instantiate");
        LOAD(free2, "fmi2FreeInstance");
        LOAD(setup_experiment2, "fmi2SetupExperiment");
        LOAD(enter_initialization2, "fmi2EnterInitializationMode");
        LOAD(exit_initialization2, "fmi2ExitInitializationMode");
        LOAD(terminate2, "fmi2Terminate");
        LOAD(set_real2, "fmi2SetReal");
        LOAD(get_real2, "fmi2GetReal");
        LOAD(do_step2, "fmi2DoStep");
        snprintf(uri, sizeof uri, "file://%s%s/resources", absolute[0] == '/' ? "" : "/", absolute);
        fmu->instance = instantiate(instance_name, fmi2CoSimulation, fmu->guid, uri, callbacks, fmi2False, fmi2False);
    } else {
        fmi3InstantiateCoSimulationTYPE *instantiate;
        *(void **)&instantiate = symbol(fmu, "fmi3InstantiateCoSimulation");
        LOAD(free3, "fmi3FreeInstance");
        LOAD(enter_initialization3, "fmi3EnterInitializationMode");
        LOAD(exit_initialization3, "fmi3ExitInitializationMode");
        LOAD(terminate3, "fmi3Terminate");
        LOAD(set_real3, "fmi3SetFloat64");
        LOAD(get_real3, "fmi3GetFloat64");
        LOAD(do_step3, "fmi3DoStep");
        snprintf(uri, sizeof uri, "%s/resources/", absolute);  /* FMI 3.0: a path, with a trailing separator */
        fmu->instance = instantiate(instance_name, fmu->guid, uri, fmi3False, fmi3False, fmi3False, fmi3False,
                                    NULL, 0, (fmi3InstanceEnvironment)instance_name, logger3, NULL);
    }
    if (fmu->instance == NULL) fail("the instantiation of %s failed", fmu->identifier);
}

/* the calls of the loop, in the FMU's version */
static int set_real(Fmu *f, const unsigned *vr, size_t n, const double *values) {
    return f->version == 2 ? f->set_real2(f->instance, vr, n, values) : f->set_real3(f->instance, vr, n, values, n);
}

static int get_real(Fmu *f, const unsigned *vr, size_t n, double *values) {
    return f->version == 2 ? f->get_real2(f->instance, vr, n, values) : f->get_real3(f->instance, vr, n, values, n);
}

static int do_step(Fmu *f, double t, double h) {
    fmi3Boolean event, terminate, early;
    fmi3Float64 last;
    if (f->version == 2) return f->do_step2(f->instance, t, h, fmi2True);
    return f->do_step3(f->instance, t, h, fmi3True, &event, &terminate, &early, &last);
}

static void enter_initialization(Fmu *f) {
    if (f->version == 2) {
        check(f->setup_experiment2(f->instance, fmi2False, 0.0, 0.0, fmi2False, 0.0), "setupExperiment");
        check(f->enter_initialization2(f->instance), "enterInitializationMode");
    } else {
        check(f->enter_initialization3(f->instance, fmi3False, 0.0, 0.0, fmi3False, 0.0), "enterInitializationMode");
    }
}

static void exit_initialization(Fmu *f) {
    check(f->version == 2 ? f->exit_initialization2(f->instance) : f->exit_initialization3(f->instance),
          "exitInitializationMode");
}

static void finish(Fmu *f) {
    check(f->version == 2 ? f->terminate2(f->instance) : f->terminate3(f->instance), "terminate");
    if (f->version == 2) f->free2(f->instance);
    else f->free3(f->instance);
    close_library(f->library);
    free(f->xml);
}

static double force_ref_of(double t) { return t > 0.0 ? 40.0 : 0.0; }  /* build_tools.experiments.cases.step_force */

/* the experiment inputs of one step, in the order of the input file's header */
enum { FORCE_REF, ANGLE, SURFACE_OFFSET, DISTURBANCE_FORCE, VALVE_DISTURBANCE, N_EXPERIMENT };
static const char INPUT_HEADER[] = "force_ref angle surface_offset disturbance_force valve_disturbance";

static double from_bits(unsigned long long bits) {
    double x;
    memcpy(&x, &bits, sizeof x);
    return x;
}

static unsigned long long to_bits(double x) {
    unsigned long long bits;
    memcpy(&bits, &x, sizeof bits);
    return bits;
}

/* the input file: n rows of N_EXPERIMENT values (see the head of this file) */
static double *read_inputs(const char *path, long n) {
    FILE *f = fopen(path, "r");
    char header[256];
    double *rows;
    long k;
    int j;
    if (f == NULL) fail("cannot open the input file %s", path);
    if (fgets(header, sizeof header, f) == NULL || strncmp(header, INPUT_HEADER, strlen(INPUT_HEADER)) != 0)
        fail("%s does not start with the header \"%s\"", path, INPUT_HEADER);
    rows = malloc(sizeof(double) * N_EXPERIMENT * (size_t)n);
    if (rows == NULL) fail("out of memory");
    for (k = 0; k < n; k++) {
        for (j = 0; j < N_EXPERIMENT; j++) {
            unsigned long long bits;
            if (fscanf(f, "%llx", &bits) != 1) fail("%s has fewer than %ld rows of %d values", path, n, N_EXPERIMENT);
            rows[k * N_EXPERIMENT + j] = from_bits(bits);
        }
    }
    fclose(f);
    return rows;
}

/* the experiment inputs at step k: the file's row, or the 40 N step */
static void experiment(const double *rows, long k, double t, double *out) {
    int j;
    if (rows != NULL) {
        for (j = 0; j < N_EXPERIMENT; j++) out[j] = rows[k * N_EXPERIMENT + j];
        return;
    }
    for (j = 0; j < N_EXPERIMENT; j++) out[j] = 0.0;
    out[FORCE_REF] = force_ref_of(t);
}

/* the allocation counter of build_tools/bench/alloc_counter.c, if the process has one (LD_PRELOAD) */
typedef unsigned long long (*CounterFunction)(void);
static CounterFunction allocation_counter(void) {
    CounterFunction f;
    void *p = process_symbol("grindfmu_allocations");
    memcpy(&f, &p, sizeof f);
    return f;
}

static int libpython_mapped(void) {
#if defined(_WIN32)
    char name[32];
    int minor;
    if (GetModuleHandleA("python3.dll") != NULL) return 1;
    for (minor = 10; minor <= 14; minor++) {
        snprintf(name, sizeof name, "python3%d.dll", minor);
        if (GetModuleHandleA(name) != NULL) return 1;
    }
    return 0;
#elif defined(__linux__)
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
    unsigned c_in[4], c_out[3], p_in[5], p_out[4];
    double c_values[3], p_values[4];
    long n;
    double loop_s, controller_s;
    const double *inputs;           /* the input file's rows, or NULL: the 40 N step */
    unsigned long long *series;     /* 7 words per step, or NULL */
    int profile;
    unsigned long long allocations; /* between the markers (profile, with a counter) */
} Run;

static void now(const Run *r, struct timespec *t) {
    if (!r->profile) clock_gettime(CLOCK_MONOTONIC, t);
}

/* the plant's inputs: the experiment's and the controller's voltage */
static void plant_inputs(const double *x, double voltage, double *in) {
    in[0] = x[ANGLE]; in[1] = x[SURFACE_OFFSET]; in[2] = x[DISTURBANCE_FORCE]; in[3] = x[VALVE_DISTURBANCE];
    in[4] = voltage;
}

/* the Gauss-Seidel loop of build_tools/cosim/master.py, timed (not in profile mode) */
static void *run_loop(void *argument) {
    Run *r = (Run *)argument;
    Fmu *controller = r->controller, *plant = r->plant;
    double in[5], x[N_EXPERIMENT];
    long k;
    int j;
    struct timespec t0 = {0, 0}, t1 = {0, 0}, c0 = {0, 0}, c1 = {0, 0};
    CounterFunction counter = r->profile ? allocation_counter() : NULL;
    unsigned long long before = 0;
    r->controller_s = 0.0;
    if (r->profile) {
        if (counter != NULL) before = counter();
        fputs("master: first doStep\n", stderr);
    }
    now(r, &t0);
    for (k = 0; k < r->n; k++) {
        double t = (double)k * r->step;
        experiment(r->inputs, k, t, x);
        in[0] = x[FORCE_REF]; in[1] = x[ANGLE]; in[2] = r->p_values[0]; in[3] = r->p_values[1];
        now(r, &c0);
        check(set_real(controller, r->c_in, 4, in), "controller set");
        check(do_step(controller, t, r->step), "controller doStep");
        check(get_real(controller, r->c_out, 3, r->c_values), "controller get");
        now(r, &c1);
        r->controller_s += seconds(&c0, &c1);
        if (r->series != NULL) {
            for (j = 0; j < 3; j++) r->series[k * 7 + j] = to_bits(r->c_values[j]);
            for (j = 0; j < 4; j++) r->series[k * 7 + 3 + j] = to_bits(r->p_values[j]);
        }
        plant_inputs(x, r->c_values[0], in);
        check(set_real(plant, r->p_in, 5, in), "plant set");
        if (k < r->n - 1) {  /* the last row records the plant at stop_time without stepping past it */
            check(do_step(plant, t, r->step), "plant doStep");
            check(get_real(plant, r->p_out, 4, r->p_values), "plant get");
        }
    }
    now(r, &t1);
    if (r->profile) {
        fputs("master: last doStep done\n", stderr);
        if (counter != NULL) r->allocations = counter() - before;
    }
    r->loop_s = seconds(&t0, &t1);
    return NULL;
}

static void write_series(const char *path, const Run *r) {
    FILE *f = fopen(path, "w");
    long k;
    int j;
    if (f == NULL) fail("cannot write %s", path);
    fputs("voltage pressure_ref cylinder_force_ref pressure force position cylinder_force\n", f);
    for (k = 0; k < r->n; k++) {
        for (j = 0; j < 7; j++) fprintf(f, "%016llx%c", r->series[k * 7 + j], j < 6 ? ' ' : '\n');
    }
    if (fclose(f) != 0) fail("cannot write %s", path);
}

int main(int argc, char **argv) {
    fmi2CallbackFunctions callbacks = {logger2, calloc, free, NULL, NULL};
    Fmu controller = {0}, plant = {0};
    Run r = {0};
    int threaded = 0, a;
    const char *input = NULL, *series = NULL;
    double in[5], x[N_EXPERIMENT];
    if (argc < 3) {
        fprintf(stderr, "usage: %s CONTROLLER_DIR PLANT_DIR [stop_time_s [step_s [thread] [profile] [input=FILE] "
                "[series=FILE]]]\n", argv[0]);
        return 2;
    }
    r.stop_time = argc > 3 ? atof(argv[3]) : 2.0;
    r.step = argc > 4 ? atof(argv[4]) : 1e-3;
    if (!(r.stop_time > 0.0) || !(r.step > 0.0)) fail("stop time and step must be positive");
    for (a = 5; a < argc; a++) {
        if (strcmp(argv[a], "thread") == 0) threaded = 1;
        else if (strcmp(argv[a], "profile") == 0) r.profile = 1;
        else if (strncmp(argv[a], "input=", 6) == 0) input = argv[a] + 6;
        else if (strncmp(argv[a], "series=", 7) == 0) series = argv[a] + 7;
        else fail("unknown option %s", argv[a]);
    }
    r.n = (long)nearbyint(r.stop_time / r.step) + 1;
    if (input != NULL) r.inputs = read_inputs(input, r.n);
    if (series != NULL && (r.series = malloc(sizeof *r.series * 7 * (size_t)r.n)) == NULL) fail("out of memory");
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

    enter_initialization(&controller);
    enter_initialization(&plant);
    /* the plant initializes first; the controller then reads its initial outputs */
    experiment(r.inputs, 0, 0.0, x);
    plant_inputs(x, r.c_values[0], in);
    check(set_real(&plant, r.p_in, 5, in), "plant set");
    exit_initialization(&plant);
    check(get_real(&plant, r.p_out, 4, r.p_values), "plant get");
    in[0] = x[FORCE_REF]; in[1] = x[ANGLE]; in[2] = r.p_values[0]; in[3] = r.p_values[1];
    check(set_real(&controller, r.c_in, 4, in), "controller set");
    exit_initialization(&controller);
    check(get_real(&controller, r.c_out, 3, r.c_values), "controller get");

    if (threaded) {
        pthread_t thread;
        if (pthread_create(&thread, NULL, run_loop, &r) != 0) fail("cannot start a thread");
        pthread_join(thread, NULL);
    } else {
        run_loop(&r);
    }

    printf("%s, %g s at %g s, %ld steps, FMI %d.0 and %d.0%s\n", input != NULL ? input : "40 N step", r.stop_time,
           r.step, r.n, controller.version,
           plant.version, threaded ? ", in a second thread" : "");
    printf("force = %.17g N\n", r.p_values[1]);
    printf("pressure = %.17g bar\n", r.p_values[0]);
    printf("voltage = %.17g V\n", r.c_values[0]);
    printf("us per step = %.4f\n", r.loop_s * 1e6 / (double)r.n);
    printf("controller us per step = %.4f\n", r.controller_s * 1e6 / (double)r.n);
    printf("libpython: %s\n", libpython_mapped() == 1 ? "loaded" : libpython_mapped() == 0 ? "not loaded" : "unknown");
    if (r.profile && allocation_counter() != NULL) printf("allocations in the loop = %llu\n", r.allocations);
    if (series != NULL) write_series(series, &r);

    finish(&controller);
    finish(&plant);
    return 0;
}
