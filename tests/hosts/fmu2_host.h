/* fmu2_host.h: the smallest FMI 2.0 co-simulation host, shared by the test hosts of tests/test_lifecycle.py.
 *
 * It loads one unzipped FMU (dlopen), instantiates it, runs the controller's 40 N step for a few
 * samples and reports every status, so that a test can check what each call of a lifecycle returns.
 * Compile with the FMI headers of fmpy (-I fmpy/c-code) and -ldl.
 */
#ifndef FMU2_HOST_H
#define FMU2_HOST_H

#include <dlfcn.h>
#include <limits.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2FunctionTypes.h"

typedef struct {
    void *library;
    fmi2Component instance;
    char guid[128], identifier[128], resources[PATH_MAX + 32];
    fmi2InstantiateTYPE *instantiate;
    fmi2FreeInstanceTYPE *free_instance;
    fmi2SetupExperimentTYPE *setup_experiment;
    fmi2EnterInitializationModeTYPE *enter_initialization;
    fmi2ExitInitializationModeTYPE *exit_initialization;
    fmi2TerminateTYPE *terminate;
    fmi2ResetTYPE *reset;
    fmi2SetRealTYPE *set_real;
    fmi2GetRealTYPE *get_real;
    fmi2DoStepTYPE *do_step;
    fmi2GetFMUstateTYPE *get_state;
} Fmu;

/* the controller's value references (GrindingController's modelDescription.xml) */
typedef struct { unsigned force_ref, pressure, voltage; } Ports;

static void host_logger(fmi2ComponentEnvironment environment, fmi2String instance_name, fmi2Status status,
                        fmi2String category, fmi2String message, ...) {
    va_list args;
    (void)environment;
    fprintf(stderr, "[log %d %s %s] ", (int)status, instance_name, category);
    va_start(args, message);
    vfprintf(stderr, message, args);
    va_end(args);
    fputc('\n', stderr);
}

static const fmi2CallbackFunctions CALLBACKS = {host_logger, calloc, free, NULL, NULL};

static void die(const char *what) {
    fprintf(stderr, "host: %s\n", what);
    exit(2);
}

static char *slurp(const char *path) {
    FILE *f = fopen(path, "rb");
    long size;
    char *text;
    if (f == NULL) die(path);
    fseek(f, 0, SEEK_END);
    size = ftell(f);
    fseek(f, 0, SEEK_SET);
    text = (char *)malloc((size_t)size + 1);
    if (text == NULL || fread(text, 1, (size_t)size, f) != (size_t)size) die(path);
    text[size] = '\0';
    fclose(f);
    return text;
}

/* the value of ` key="..."` after `from` in text */
static void attribute(const char *text, const char *from, const char *key, char *out, size_t size) {
    char pattern[64];
    const char *p = strstr(text, from);
    size_t n;
    snprintf(pattern, sizeof pattern, " %s=\"", key);
    if (p == NULL || (p = strstr(p, pattern)) == NULL) die(key);
    p += strlen(pattern);
    n = strcspn(p, "\"");
    if (n + 1 > size) die(key);
    memcpy(out, p, n);
    out[n] = '\0';
}

static unsigned value_reference(const char *xml, const char *name) {
    char element[128], vr[32];
    snprintf(element, sizeof element, "name=\"%s\"", name);
    attribute(xml, element, "valueReference", vr, sizeof vr);
    return (unsigned)strtoul(vr, NULL, 10);
}

#define SYMBOL(field, name) *(void **)&f->field = dlsym(f->library, name); if (f->field == NULL) die(name)

/* dlopen the FMU unzipped in folder and resolve its functions; its controller ports into ports (may be NULL) */
static void fmu_load(Fmu *f, const char *folder, Ports *ports) {
    char path[PATH_MAX + 64], absolute[PATH_MAX];
    char *xml;
    snprintf(path, sizeof path, "%s/modelDescription.xml", folder);
    xml = slurp(path);
    attribute(xml, "<fmiModelDescription", "guid", f->guid, sizeof f->guid);
    attribute(xml, "<CoSimulation", "modelIdentifier", f->identifier, sizeof f->identifier);
    if (ports != NULL) {
        ports->force_ref = value_reference(xml, "force_ref");
        ports->pressure = value_reference(xml, "pressure");
        ports->voltage = value_reference(xml, "voltage");
    }
    free(xml);
    if (realpath(folder, absolute) == NULL) die(folder);
    snprintf(f->resources, sizeof f->resources, "file://%s/resources", absolute);
    snprintf(path, sizeof path, "%s/binaries/linux64/%s.so", folder, f->identifier);
    f->library = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (f->library == NULL) die(dlerror());
    SYMBOL(instantiate, "fmi2Instantiate");
    SYMBOL(free_instance, "fmi2FreeInstance");
    SYMBOL(setup_experiment, "fmi2SetupExperiment");
    SYMBOL(enter_initialization, "fmi2EnterInitializationMode");
    SYMBOL(exit_initialization, "fmi2ExitInitializationMode");
    SYMBOL(terminate, "fmi2Terminate");
    SYMBOL(reset, "fmi2Reset");
    SYMBOL(set_real, "fmi2SetReal");
    SYMBOL(get_real, "fmi2GetReal");
    SYMBOL(do_step, "fmi2DoStep");
    SYMBOL(get_state, "fmi2GetFMUstate");
}

/* instantiate and initialize the controller at pressure 1 bar with force_ref = 40 N; exits on failure */
static void controller_start(Fmu *f, const Ports *ports, const char *name) {
    unsigned vr[2] = {ports->force_ref, ports->pressure};
    double values[2] = {40.0, 1.0};
    f->instance = f->instantiate(name, fmi2CoSimulation, f->guid, f->resources, &CALLBACKS, fmi2False, fmi2False);
    if (f->instance == NULL) die("fmi2Instantiate returned NULL");
    if (f->setup_experiment(f->instance, fmi2False, 0.0, 0.0, fmi2False, 0.0) != fmi2OK
        || f->enter_initialization(f->instance) != fmi2OK || f->set_real(f->instance, vr, 2, values) != fmi2OK
        || f->exit_initialization(f->instance) != fmi2OK)
        die("the initialization failed");
}

/* n samples of 1 ms from step `first` on, with the pressure the step before gave (a crude loop); the voltage */
static double controller_steps(Fmu *f, const Ports *ports, int first, int n) {
    unsigned vr[2] = {ports->force_ref, ports->pressure};
    double values[2] = {40.0, 1.0}, voltage = 0.0;
    int k;
    for (k = first; k < first + n; k++) {
        values[1] = 1.0 + 0.001 * k;
        if (f->set_real(f->instance, vr, 2, values) != fmi2OK || f->do_step(f->instance, k * 1e-3, 1e-3, fmi2True) != fmi2OK
            || f->get_real(f->instance, &ports->voltage, 1, &voltage) != fmi2OK)
            die("a step failed");
    }
    return voltage;
}

/* the resident memory of this process [kB] */
static __attribute__((unused)) long rss_kb(void) {
    FILE *status = fopen("/proc/self/status", "r");
    char line[256];
    long kb = -1;
    if (status == NULL) return -1;
    while (fgets(line, sizeof line, status))
        if (strncmp(line, "VmRSS:", 6) == 0) kb = strtol(line + 6, NULL, 10);
    fclose(status);
    return kb;
}

#endif
