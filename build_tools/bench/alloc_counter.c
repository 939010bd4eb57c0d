/* alloc_counter.c: counts the heap allocations of a process, for LD_PRELOAD (glibc, Linux).
 *
 * It interposes every allocating function of the C library an FMU can call (malloc,
 * calloc, realloc, reallocarray, the aligned ones, strdup, strndup), passes each call
 * on to glibc's own allocator (__libc_malloc, ...) and counts it. The native master
 * (build_tools/cosim/native_master.c, option profile) reads the count through
 * grindfmu_allocations before the first doStep and after the last one: their
 * difference is the number of allocations in the loop. free is not counted: a free
 * without an allocation cannot happen, and one with its allocation is counted there.
 *
 * Build (build_tools/bench/determinism.py does):
 *     gcc -std=c99 -O2 -shared -fPIC -o alloc_counter.so alloc_counter.c
 */
#define _GNU_SOURCE
#include <errno.h>
#include <stddef.h>
#include <string.h>

extern void *__libc_malloc(size_t);
extern void *__libc_calloc(size_t, size_t);
extern void *__libc_realloc(void *, size_t);
extern void *__libc_memalign(size_t, size_t);
extern void *__libc_valloc(size_t);
extern void *__libc_pvalloc(size_t);

static unsigned long long allocations;

static void count(void) { __atomic_fetch_add(&allocations, 1, __ATOMIC_RELAXED); }

/* the number of allocations so far (the master's hook) */
__attribute__((visibility("default"))) unsigned long long grindfmu_allocations(void) {
    return __atomic_load_n(&allocations, __ATOMIC_RELAXED);
}

static void *counted_malloc(size_t size) { count(); return __libc_malloc(size); }

static void *counted_calloc(size_t n, size_t size) { count(); return __libc_calloc(n, size); }

static void *counted_realloc(void *p, size_t size) { count(); return __libc_realloc(p, size); }

static void *counted_reallocarray(void *p, size_t n, size_t size) {
    if (size != 0 && n > (size_t)-1 / size) { errno = ENOMEM; return NULL; }
    count();
    return __libc_realloc(p, n * size);
}

static void *counted_memalign(size_t alignment, size_t size) { count(); return __libc_memalign(alignment, size); }

static void *counted_aligned_alloc(size_t alignment, size_t size) { count(); return __libc_memalign(alignment, size); }

static int counted_posix_memalign(void **out, size_t alignment, size_t size) {
    void *p;
    count();
    p = __libc_memalign(alignment, size);
    if (p == NULL) return ENOMEM;
    *out = p;
    return 0;
}

static void *counted_valloc(size_t size) { count(); return __libc_valloc(size); }

static void *counted_pvalloc(size_t size) { count(); return __libc_pvalloc(size); }

static char *counted_strdup(const char *s) {
    size_t n = strlen(s) + 1;
    char *p = counted_malloc(n);
    if (p != NULL) memcpy(p, s, n);
    return p;
}

static char *counted_strndup(const char *s, size_t limit) {
    size_t n = strnlen(s, limit);
    char *p = counted_malloc(n + 1);
    if (p != NULL) { memcpy(p, s, n); p[n] = '\0'; }
    return p;
}

/* the C library's names, given to the counting functions (the loader binds the process's calls to these) */
void *malloc(size_t) __attribute__((alias("counted_malloc")));
void *calloc(size_t, size_t) __attribute__((alias("counted_calloc")));
void *realloc(void *, size_t) __attribute__((alias("counted_realloc")));
void *reallocarray(void *, size_t, size_t) __attribute__((alias("counted_reallocarray")));
void *memalign(size_t, size_t) __attribute__((alias("counted_memalign")));
void *aligned_alloc(size_t, size_t) __attribute__((alias("counted_aligned_alloc")));
int posix_memalign(void **, size_t, size_t) __attribute__((alias("counted_posix_memalign")));
void *valloc(size_t) __attribute__((alias("counted_valloc")));
void *pvalloc(size_t) __attribute__((alias("counted_pvalloc")));
char *strdup(const char *) __attribute__((alias("counted_strdup")));
char *strndup(const char *, size_t) __attribute__((alias("counted_strndup")));
