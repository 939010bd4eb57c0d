/* native_host.c: a C host with no Python of its own (it does not link libpython), for the lifecycles
 * of tests/test_lifecycle.py that such a host imposes on a Python-backed FMU.
 *
 *     native_host MODE FMU_DIR [FMU_DIR2]
 *
 * MODE: cycles N    - N times: dlopen, instantiate, 50 samples, free, dlclose; the voltage of each
 *                     cycle and the resident memory after cycle 10 and after the last
 *       fork        - 50 samples, fork(); the child and the parent each run 50 more and print the voltage
 *       fork_busy   - fork() while a second host thread is stepping an instance of its own
 *       thread_exit - 100 host threads in turn: each steps the one instance 10 samples and exits; then
 *                     the main thread goes on; the voltage, and the resident memory after 10 and 100 threads
 *       sequential  - the samples of thread_exit, all in the main thread
 *       never_free  - 50 samples, then the end of main without fmi2FreeInstance
 *       atexit      - 50 samples; fmi2Terminate and fmi2FreeInstance from a C atexit handler
 *       two         - one controller of FMU_DIR and one of FMU_DIR2 in the one process, 50 samples each,
 *                     and how many libpython files are mapped
 */
#define _GNU_SOURCE
#include <pthread.h>
#include <sys/wait.h>
#include <unistd.h>

#include "fmu2_host.h"

static Fmu fmu;
static Ports ports;

/* how many different libpython files are mapped into this process */
static int libpythons(void) {
    FILE *maps = fopen("/proc/self/maps", "r");
    char line[4096], seen[8][1024];
    int n = 0, k;
    if (maps == NULL) return -1;
    while (fgets(line, sizeof line, maps)) {
        const char *path = strchr(line, '/');
        if (path == NULL || strstr(path, "libpython") == NULL) continue;
        for (k = 0; k < n && strncmp(seen[k], path, sizeof seen[k] - 1) != 0; k++) {}
        if (k == n && n < 8) snprintf(seen[n++], sizeof seen[0], "%s", path);
    }
    fclose(maps);
    return n;
}

static void free_at_exit(void) {
    int terminated = fmu.terminate(fmu.instance);
    fmu.free_instance(fmu.instance);
    printf("atexit: terminate %d, freed\n", terminated);
    fflush(stdout);
}

typedef struct { Fmu *fmu; const Ports *ports; int first, n; double voltage; volatile int *stop; } Job;

static void *run_job(void *argument) {
    Job *job = (Job *)argument;
    job->voltage = controller_steps(job->fmu, job->ports, job->first, job->n);
    return NULL;
}

static void *keep_stepping(void *argument) {
    Job *job = (Job *)argument;
    int k = 0;
    while (!*job->stop) job->voltage = controller_steps(job->fmu, job->ports, k++, 1);
    return NULL;
}

int main(int argc, char **argv) {
    const char *mode = argc > 2 ? argv[1] : "";
    const char *folder = argc > 2 ? argv[2] : "";
    if (argc < 3) die("usage: native_host MODE FMU_DIR [FMU_DIR2]");
    if (strcmp(mode, "cycles") == 0) {
        int n = atoi(argv[3]), k;
        for (k = 1; k <= n; k++) {
            fmu_load(&fmu, folder, &ports);
            controller_start(&fmu, &ports, "cycle");
            printf("voltage %.17g\n", controller_steps(&fmu, &ports, 0, 50));
            fmu.free_instance(fmu.instance);
            if (dlclose(fmu.library) != 0) die("dlclose failed");
            if (k == 10 || k == 100) printf("rss%d %ld\n", k, rss_kb());
        }
        printf("rss %ld\n", rss_kb());
        return 0;
    }
    fmu_load(&fmu, folder, &ports);
    controller_start(&fmu, &ports, "native");
    if (strcmp(mode, "fork") == 0 || strcmp(mode, "fork_busy") == 0) {
        Fmu other = fmu;
        volatile int stop = 0;
        Job busy = {&other, &ports, 0, 0, 0.0, &stop};
        pthread_t thread;
        pid_t child;
        int status;
        double voltage = controller_steps(&fmu, &ports, 0, 50);
        if (strcmp(mode, "fork_busy") == 0) {
            controller_start(&other, &ports, "busy");
            if (pthread_create(&thread, NULL, keep_stepping, &busy) != 0) die("pthread_create");
            usleep(20000);
        }
        child = fork();
        if (child < 0) die("fork");
        voltage = controller_steps(&fmu, &ports, 50, 50);
        if (child == 0) {
            printf("child voltage %.17g\n", voltage);
            fmu.free_instance(fmu.instance);
            fflush(stdout);
            _exit(0);
        }
        if (waitpid(child, &status, 0) != child) die("waitpid");
        if (strcmp(mode, "fork_busy") == 0) {
            stop = 1;
            pthread_join(thread, NULL);
            other.free_instance(other.instance);
        }
        printf("parent voltage %.17g\n", voltage);
        printf("child status %d\n", WIFEXITED(status) ? WEXITSTATUS(status) : -WTERMSIG(status));
        fmu.free_instance(fmu.instance);
        return 0;
    }
    if (strcmp(mode, "sequential") == 0) {
        controller_steps(&fmu, &ports, 0, 1000);
        printf("voltage %.17g\n", controller_steps(&fmu, &ports, 1000, 50));
        fmu.free_instance(fmu.instance);
        return 0;
    }
    if (strcmp(mode, "thread_exit") == 0) {
        int k;
        for (k = 0; k < 100; k++) {
            Job job = {&fmu, &ports, 10 * k, 10, 0.0, NULL};
            pthread_t thread;
            if (pthread_create(&thread, NULL, run_job, &job) != 0) die("pthread_create");
            pthread_join(thread, NULL);
            if (k == 9) printf("rss10 %ld\n", rss_kb());
        }
        printf("voltage %.17g\n", controller_steps(&fmu, &ports, 1000, 50));
        printf("rss %ld\n", rss_kb());
        fmu.free_instance(fmu.instance);
        return 0;
    }
    printf("voltage %.17g\n", controller_steps(&fmu, &ports, 0, 50));
    fflush(stdout);
    if (strcmp(mode, "never_free") == 0) return 0;
    if (strcmp(mode, "atexit") == 0) {
        atexit(free_at_exit);
        return 0;
    }
    if (strcmp(mode, "two") == 0) {
        Fmu second = {0};
        Ports second_ports;
        if (argc < 4) die("two: FMU_DIR2 is missing");
        fmu_load(&second, argv[3], &second_ports);
        controller_start(&second, &second_ports, "second");
        printf("second voltage %.17g\n", controller_steps(&second, &second_ports, 0, 50));
        printf("libpythons %d\n", libpythons());
        second.free_instance(second.instance);
        fmu.free_instance(fmu.instance);
        return 0;
    }
    die("unknown mode");
    return 1;
}
