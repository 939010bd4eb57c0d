/* backend_python.c: the Python back end of the framework, an embedded CPython running a slave object.
 *
 * The variables live in the framework's arrays (ModelInstance.d.values). The slave
 * (fmu_src/runtime/slave.py) reads its inputs and writes its outputs through
 * memoryviews on them, so fmi2Get/Set* never enter Python. Python is entered once
 * per fmi2DoStep, and in the initialization, reset, FMU-state and free calls.
 *
 * Finding Python. If the host process has an initialized interpreter (fmpy,
 * libcosimpy, ecospy, a Dask worker), it is used. Otherwise a Python library is loaded
 * (on Linux and macOS with RTLD_GLOBAL: extension modules resolve their Py* symbols
 * there), trying in order: $GRINDFMU_PYTHON_LIBRARY; the library of the interpreter that
 * built the FMU (resources/python_runtime.txt); then the platform's own places for
 * Python 3.14 down to 3.10 (system_libraries: libpython3.X.so.1.0 by name on Linux;
 * libpython3.X.dylib and the framework installs on macOS; on Windows the stable-ABI
 * python3.dll of each install in the registry, PEP 514, then python3.dll on PATH). It is
 * initialized with its own home, without the user site directory, and never
 * finalized (other FMUs in the process may use it). The CPython functions are
 * resolved at run time (dlsym, GetProcAddress) and are all in the stable ABI, so one
 * binary serves every Python >= 3.10, and the library does not link libpython.
 *
 * Threads. Every entry takes the GIL. A host thread that has no Python thread state
 * gets one at its first call, kept until the thread exits (never one per call). So
 * instances stepped from several host threads give the results of sequential runs.
 *
 * Lifecycles (README.md beside this file). The runtime never enters a finalized
 * interpreter (interpreter_gone: Py_IsInitialized and a byte set by the interpreter's
 * atexit hook); then model_unavailable refuses every call but Terminate and
 * FreeInstance, and model_free releases only what C owns. The helpers live in one module
 * per interpreter, so that a library loaded again after dlclose adds nothing. In a host
 * without Python, fork() is wrapped in Python's fork hooks (before_fork ...).
 *
 * Errors. A Python exception becomes fmi2Error, with its traceback in the log
 * (logStatusError; for an error the model expects, such as a bad parameter, its
 * message alone). After an exception in fmi2DoStep the instance refuses further
 * steps until fmi2Reset or fmi2SetFMUstate; get, reset and free stay allowed.
 * Nothing Python owns survives fmi2FreeInstance: the memoryviews are released and
 * every reference is dropped, so freeing and collecting in any order is safe.
 */
#define _GNU_SOURCE
#ifdef _WIN32
#include <windows.h>
#else
#include <dlfcn.h>
#endif
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/types.h>
#include <unistd.h>

#include "framework.h"

/* ======================================================================= the stable ABI */

typedef struct _object PyObject;
typedef struct _ts PyThreadState;
typedef ssize_t Py_ssize_t;
typedef int PyGILState_STATE;

#define PY_FILE_INPUT 257
#define PYBUF_READ 0x100
#define PYBUF_WRITE 0x200

static struct {
    int (*Py_IsInitialized)(void);
    void (*Py_InitializeEx)(int);
    const char *(*Py_GetVersion)(void);
    PyThreadState *(*PyEval_SaveThread)(void);
    void (*PyEval_RestoreThread)(PyThreadState *);
    PyGILState_STATE (*PyGILState_Ensure)(void);
    void (*PyGILState_Release)(PyGILState_STATE);
    PyThreadState *(*PyGILState_GetThisThreadState)(void);
    PyObject *(*Py_CompileString)(const char *, const char *, int);
    PyObject *(*PyEval_EvalCode)(PyObject *, PyObject *, PyObject *);
    PyObject *(*PyEval_GetBuiltins)(void);
    PyObject *(*PyDict_New)(void);
    int (*PyDict_SetItemString)(PyObject *, const char *, PyObject *);
    PyObject *(*PyDict_GetItemString)(PyObject *, const char *);
    PyObject *(*PyObject_GetAttrString)(PyObject *, const char *);
    PyObject *(*PyObject_CallObject)(PyObject *, PyObject *);
    PyObject *(*PyTuple_New)(Py_ssize_t);
    int (*PyTuple_SetItem)(PyObject *, Py_ssize_t, PyObject *);
    PyObject *(*PyTuple_GetItem)(PyObject *, Py_ssize_t);
    PyObject *(*PyUnicode_FromString)(const char *);
    const char *(*PyUnicode_AsUTF8AndSize)(PyObject *, Py_ssize_t *);
    PyObject *(*PyLong_FromLong)(long);
    long (*PyLong_AsLong)(PyObject *);
    PyObject *(*PyBytes_FromStringAndSize)(const char *, Py_ssize_t);
    int (*PyBytes_AsStringAndSize)(PyObject *, char **, Py_ssize_t *);
    PyObject *(*PyMemoryView_FromMemory)(char *, Py_ssize_t, int);
    Py_ssize_t (*PyList_Size)(PyObject *);
    PyObject *(*PyList_GetItem)(PyObject *, Py_ssize_t);
    int (*PyList_SetSlice)(PyObject *, Py_ssize_t, Py_ssize_t, PyObject *);
    PyObject *(*PyErr_Occurred)(void);
    void (*PyErr_Fetch)(PyObject **, PyObject **, PyObject **);
    void (*PyErr_NormalizeException)(PyObject **, PyObject **, PyObject **);
    int (*PyException_SetTraceback)(PyObject *, PyObject *);
    void (*PyErr_Clear)(void);
    void (*PyThreadState_Clear)(PyThreadState *);
    void (*PyThreadState_Delete)(PyThreadState *);
    void (*Py_IncRef)(PyObject *);
    void (*Py_DecRef)(PyObject *);
    PyObject *(*PyLong_FromVoidPtr)(void *);
    void *(*PyLong_AsVoidPtr)(PyObject *);
    void (*PyOS_BeforeFork)(void);
    void (*PyOS_AfterFork_Parent)(void);
    void (*PyOS_AfterFork_Child)(void);
} py;

#define API(name) {#name, (void (**)(void))&py.name}
static const struct { const char *name; void (**slot)(void); } API_TABLE[] = {
    API(Py_IsInitialized), API(Py_InitializeEx), API(Py_GetVersion), API(PyEval_SaveThread),
    API(PyEval_RestoreThread), API(PyGILState_Ensure), API(PyGILState_Release),
    API(PyGILState_GetThisThreadState), API(Py_CompileString), API(PyEval_EvalCode), API(PyEval_GetBuiltins),
    API(PyDict_New), API(PyDict_SetItemString), API(PyDict_GetItemString), API(PyObject_GetAttrString),
    API(PyObject_CallObject), API(PyTuple_New), API(PyTuple_SetItem), API(PyTuple_GetItem),
    API(PyUnicode_FromString), API(PyUnicode_AsUTF8AndSize), API(PyLong_FromLong), API(PyLong_AsLong),
    API(PyBytes_FromStringAndSize), API(PyBytes_AsStringAndSize), API(PyMemoryView_FromMemory),
    API(PyList_Size), API(PyList_GetItem), API(PyList_SetSlice), API(PyErr_Occurred), API(PyErr_Fetch),
    API(PyErr_NormalizeException), API(PyException_SetTraceback), API(PyErr_Clear), API(PyThreadState_Clear),
    API(PyThreadState_Delete), API(Py_IncRef), API(Py_DecRef), API(PyLong_FromVoidPtr), API(PyLong_AsVoidPtr),
#ifndef _WIN32  /* Windows has no fork, and its python3.dll does not export Python's fork hooks */
    API(PyOS_BeforeFork), API(PyOS_AfterFork_Parent), API(PyOS_AfterFork_Child),
#endif
};
#define N_API (sizeof API_TABLE / sizeof API_TABLE[0])

/* The runtime's helpers in the interpreter: one module per interpreter, made by the first copy of this
 * library that loads (any FMU), and found in sys.modules by every later one, so that a library loaded
 * again after dlclose adds nothing. `finalized` is the address of a byte in C memory that the module's
 * atexit handler sets to 1 when the interpreter is finalized (see load_python). */
static const char BOOTSTRAP[] =
    "import sys\n"
    "runtime = sys.modules.get('_grindfmu_runtime_1')\n"
    "if runtime is None:\n"
    "    import atexit, importlib, importlib.util, traceback, types\n"
    "    runtime = types.ModuleType('_grindfmu_runtime_1', \"grindfmu's embedded-Python runtime, for every FMU\")\n"
    "    def load(package, directory, module, name):\n"
    "        if package not in sys.modules:\n"
    "            spec = importlib.util.spec_from_file_location(\n"
    "                package, directory + '/__init__.py', submodule_search_locations=[directory])\n"
    "            if spec is None:\n"
    "                raise ImportError(f'no Python package {package} in {directory}')\n"
    "            mod = importlib.util.module_from_spec(spec)\n"
    "            sys.modules[package] = mod\n"
    "            try:\n"
    "                spec.loader.exec_module(mod)\n"
    "            except BaseException:\n"
    "                del sys.modules[package]\n"
    "                raise\n"
    "        return getattr(importlib.import_module(package + '.' + module), name)\n"
    "    def describe(exc):\n"
    "        if getattr(exc, 'fmi_expected', False):\n"
    "            return str(exc)\n"
    "        return ''.join(traceback.format_exception(type(exc), exc, exc.__traceback__)).rstrip()\n"
    "    def watch(view, address):\n"
    "        runtime.finalized = address\n"
    "        atexit.register(view.__setitem__, 0, 1)\n"
    "    runtime.load, runtime.describe, runtime.watch, runtime.finalized = load, describe, watch, None\n"
    "    sys.modules['_grindfmu_runtime_1'] = runtime\n";

static pthread_mutex_t load_lock = PTHREAD_MUTEX_INITIALIZER;
static int python_ready;             /* py is resolved and the interpreter initialized */
static int own_interpreter;          /* this library initialized it (the host has no Python of its own) */
static PyObject *boot_load, *boot_describe;
/* the byte the interpreter sets at its exit (never freed: the interpreter may outlive this library) */
static volatile unsigned char *finalized;
static pthread_key_t thread_key;     /* the thread state this library made for a host thread */
static int thread_key_made;
/* thread states of host threads that have exited, deleted at the next entry (with the GIL) */
#define GRAVEYARD_SIZE 64
static pthread_mutex_t graveyard_lock = PTHREAD_MUTEX_INITIALIZER;
static PyThreadState *graveyard[GRAVEYARD_SIZE];
static volatile int graveyard_count;

/* ======================================================================= threads and the GIL */

typedef struct {
    int fresh;                       /* the thread had no Python thread state: it got one, kept */
    PyGILState_STATE state;
} Gil;

/* delete the thread states of exited host threads; the caller holds the GIL */
static void bury(void) {
    pthread_mutex_lock(&graveyard_lock);
    while (graveyard_count > 0) {
        PyThreadState *state = graveyard[--graveyard_count];
        py.PyThreadState_Clear(state);
        py.PyThreadState_Delete(state);
    }
    pthread_mutex_unlock(&graveyard_lock);
}

static void enter(Gil *g) {
    if (py.PyGILState_GetThisThreadState() == NULL) {
        g->fresh = 1;
        py.PyGILState_Ensure();      /* creates the thread state; its count stays 1 until the thread exits */
        if (thread_key_made) pthread_setspecific(thread_key, py.PyGILState_GetThisThreadState());
    } else {
        g->fresh = 0;
        g->state = py.PyGILState_Ensure();
    }
    if (graveyard_count > 0) bury();
}

static void leave(Gil *g) {
    if (g->fresh) py.PyEval_SaveThread();   /* release the GIL, keep the thread state */
    else py.PyGILState_Release(g->state);
}

/* a host thread that got a thread state here exits. Python's own thread-local value may
 * already be gone, so the state cannot be released here: it is deleted at the next entry
 * by any thread (a host with more than GRAVEYARD_SIZE exits in between leaks the rest). */
static void thread_exit(void *state) {
    pthread_mutex_lock(&graveyard_lock);
    if (graveyard_count < GRAVEYARD_SIZE) graveyard[graveyard_count++] = (PyThreadState *)state;
    pthread_mutex_unlock(&graveyard_lock);
}

#ifdef __GLIBC__
extern void *__dso_handle;
extern void __cxa_finalize(void *dso) __attribute__((weak));
#endif

/* the library is unloaded: no thread may call thread_exit in it any more (the states stay valid), and no
 * fork may call its fork hooks (register_fork_hooks) */
__attribute__((destructor)) static void unload(void) {
    if (thread_key_made) pthread_key_delete(thread_key);
    thread_key_made = 0;
#ifdef __GLIBC__
    if (__cxa_finalize != NULL) __cxa_finalize(__dso_handle);
#endif
}

/* whether the interpreter an instance was made in has been finalized (the host's Py_FinalizeEx, or the
 * exit of a Python host): then nothing may enter it any more. No Python call: safe at any time. */
static int interpreter_gone(volatile unsigned char *cell) {
    return !py.Py_IsInitialized() || (cell != NULL && *cell != 0);
}

/* fork(). In a host without Python of its own (this library initialized the interpreter), the forking
 * thread takes the GIL and Python's fork hooks run around the fork, as os.fork() does, so the child's
 * interpreter is whole even if another host thread was inside it. In any host, the child forgets the
 * thread states of exited threads: the interpreter deletes every other thread's state in a child. */
#ifndef _WIN32
static __thread Gil fork_gil;
static __thread int fork_entered;

static void before_fork(void) {
    fork_entered = own_interpreter && python_ready && !interpreter_gone(finalized);
    if (fork_entered) {
        pthread_mutex_lock(&load_lock);
        enter(&fork_gil);
        py.PyOS_BeforeFork();
    }
    pthread_mutex_lock(&graveyard_lock);
}

static void after_fork_in_parent(void) {
    pthread_mutex_unlock(&graveyard_lock);
    if (!fork_entered) return;
    py.PyOS_AfterFork_Parent();
    leave(&fork_gil);
    pthread_mutex_unlock(&load_lock);
}

static void after_fork_in_child(void) {
    graveyard_count = 0;
    pthread_mutex_unlock(&graveyard_lock);
    if (!fork_entered) return;
    py.PyOS_AfterFork_Child();
    leave(&fork_gil);
    pthread_mutex_unlock(&load_lock);
}

/* The hooks must go when the host unloads this library (fmpy's freeLibrary, a host that reloads an
 * FMU), or the host's next fork() calls into unmapped memory. glibc forgets the hooks registered with a
 * library's __dso_handle when __cxa_finalize(that handle) runs. gcc's pthread_atfork (libc_nonshared.a)
 * passes the handle and gcc's start files call __cxa_finalize at dlclose; a zig cc build does neither
 * (it links libc.so's pthread_atfork), so this library names its handle here and unload() finalizes
 * it (a second call does nothing). Other C libraries cannot unregister them: there the library stays
 * mapped for the life of the process. */
#ifdef __GLIBC__
extern int __register_atfork(void (*)(void), void (*)(void), void (*)(void), void *dso);
static void register_fork_hooks(void) {
    __register_atfork(before_fork, after_fork_in_parent, after_fork_in_child, __dso_handle);
}
#else
static void register_fork_hooks(void) {
    Dl_info self;
    if (dladdr((void *)register_fork_hooks, &self) && self.dli_fname != NULL)
        dlopen(self.dli_fname, RTLD_NOW | RTLD_NODELETE);  /* never unloaded: the hooks stay valid */
    pthread_atfork(before_fork, after_fork_in_parent, after_fork_in_child);
}
#endif
#endif

/* ======================================================================= finding Python */

static void decref(PyObject *o) { if (o != NULL) py.Py_DecRef(o); }

static int is_file(const char *path) { return access(path, R_OK) == 0; }

/* The platform's loader: open_library (a path, or a name found the platform's way), library_symbol,
 * host_library (a Python library the host process has already), library_file (the file a function
 * was loaded from), set_variable and unset_variable (the environment Py_InitializeEx reads), and
 * system_libraries (the platform's own places of Python 3.14 down to 3.10, newest first). */
#define SYSTEM_LIBRARIES 24          /* at most this many places of system_libraries */
#define NAME_LENGTH 600
typedef char LibraryName[NAME_LENGTH];

#ifdef _WIN32
#define SEPARATORS "\\/"
#define LIBRARY_HINT "a python3.dll (python -c \"import sys; print(sys.base_prefix + '\\\\python3.dll')\")"

/* A path is loaded with what it needs found beside it first (LOAD_WITH_ALTERED_SEARCH_PATH, which takes
 * a full path with backslashes). python3.dll forwards its functions to python3X.dll, which Windows looks
 * for on the search path of the process only, so the python3X.dll beside it is loaded first. */
static void *open_library(const char *name) {
    char path[NAME_LENGTH];
    char *file = NULL;
    DWORD n;
    if (strpbrk(name, SEPARATORS) == NULL) return (void *)LoadLibraryA(name);
    n = GetFullPathNameA(name, sizeof path, path, &file);
    if (n == 0 || n >= sizeof path - 16 || file == NULL) return NULL;
    if (_stricmp(file, "python3.dll") == 0) {
        int minor;
        for (minor = 14; minor >= 10; minor--) {
            snprintf(file, sizeof path - (size_t)(file - path), "python3%d.dll", minor);
            if (is_file(path) && LoadLibraryExA(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH) != NULL) break;
        }
        snprintf(file, sizeof path - (size_t)(file - path), "%s", "python3.dll");
    }
    return (void *)LoadLibraryExA(path, NULL, LOAD_WITH_ALTERED_SEARCH_PATH);
}

static void *take_library(const char *name, void *handle) { (void)name; return handle; }  /* no global scope */

static void *library_symbol(void *handle, const char *name) {
    void *p;
    FARPROC f = GetProcAddress((HMODULE)handle, name);
    memcpy(&p, &f, sizeof p);
    return p;
}

/* python3.dll, or python3X.dll of a host that embeds Python without the stable ABI */
static int host_library(void **handle) {
    char name[32];
    int minor;
    HMODULE module = GetModuleHandleA("python3.dll");
    for (minor = 14; module == NULL && minor >= 10; minor--) {
        snprintf(name, sizeof name, "python3%d.dll", minor);
        module = GetModuleHandleA(name);
    }
    *handle = (void *)module;
    return module != NULL;
}

static int library_file(void *function, char *out, size_t size) {
    HMODULE module;
    DWORD n;
    if (!GetModuleHandleExA(GET_MODULE_HANDLE_EX_FLAG_FROM_ADDRESS | GET_MODULE_HANDLE_EX_FLAG_UNCHANGED_REFCOUNT,
                            (LPCSTR)function, &module))
        return 0;
    n = GetModuleFileNameA(module, out, (DWORD)size);
    return n > 0 && n < size;
}

/* the C runtime's copy of the environment (getenv, Python's) and the process's */
static void set_variable(const char *name, const char *value) {
    _putenv_s(name, value);
    SetEnvironmentVariableA(name, value);
}

static void unset_variable(const char *name) {
    _putenv_s(name, "");
    SetEnvironmentVariableA(name, NULL);
}

/* PEP 514: InstallPath of Software\Python\PythonCore\3.X, for the user, then the machine; then PATH */
static int system_libraries(LibraryName *names, int capacity, const char **note) {
    static const HKEY roots[2] = {HKEY_CURRENT_USER, HKEY_LOCAL_MACHINE};
    int n = 0, r, minor;
    for (r = 0; r < 2; r++) {
        for (minor = 14; minor >= 10 && n < capacity - 1; minor--) {
            char key[80], folder[MAX_PATH];
            DWORD bytes = sizeof folder;
            size_t length;
            snprintf(key, sizeof key, "Software\\Python\\PythonCore\\3.%d\\InstallPath", minor);
            if (RegGetValueA(roots[r], key, NULL, RRF_RT_REG_SZ, NULL, folder, &bytes) != ERROR_SUCCESS) continue;
            length = strlen(folder);
            while (length > 0 && strchr(SEPARATORS, folder[length - 1]) != NULL) folder[--length] = '\0';
            snprintf(names[n++], NAME_LENGTH, "%s\\python3.dll", folder);
        }
    }
    if (n == 0) *note = "the registry has no Software\\Python\\PythonCore\\3.10 to 3.14 in HKEY_CURRENT_USER or "
                        "HKEY_LOCAL_MACHINE (PEP 514)";
    snprintf(names[n++], NAME_LENGTH, "%s", "python3.dll");   /* the DLL search order, PATH last */
    return n;
}
#else
#define SEPARATORS "/"

/* local until it is taken: a refused library in the global scope would interpose its Py* symbols */
static void *open_library(const char *name) { return dlopen(name, RTLD_NOW | RTLD_LOCAL); }

/* the library taken, into the global scope: extension modules resolve their Py* symbols there */
static void *take_library(const char *name, void *handle) {
    void *global = dlopen(name, RTLD_NOW | RTLD_NOLOAD | RTLD_GLOBAL);
    return global != NULL ? global : handle;
}

static void *library_symbol(void *handle, const char *name) { return dlsym(handle, name); }

static int host_library(void **handle) {
    *handle = RTLD_DEFAULT;
    return dlsym(RTLD_DEFAULT, "Py_IsInitialized") != NULL;
}

static int library_file(void *function, char *out, size_t size) {
    Dl_info info;
    if (!dladdr(function, &info) || info.dli_fname == NULL) return 0;
    snprintf(out, size, "%s", info.dli_fname);
    return 1;
}

static void set_variable(const char *name, const char *value) { setenv(name, value, 1); }

static void unset_variable(const char *name) { unsetenv(name); }

#ifdef __APPLE__
#define LIBRARY_HINT "a libpython3.X.dylib (python3 -c \"import sys; print(sys.base_prefix)\" names the prefix; " \
    "the library is lib/libpython3.X.dylib under it, or Python for a framework build)"

/* libpython3.X.dylib by name (dyld's search, DYLD_LIBRARY_PATH first), then the frameworks of
 * python.org's installer and of Homebrew (Apple silicon, then Intel) */
static int system_libraries(LibraryName *names, int capacity, const char **note) {
    static const char *const places[4] = {
        "libpython3.%d.dylib", "/Library/Frameworks/Python.framework/Versions/3.%d/Python",
        "/opt/homebrew/opt/python@3.%1$d/Frameworks/Python.framework/Versions/3.%1$d/Python",
        "/usr/local/opt/python@3.%1$d/Frameworks/Python.framework/Versions/3.%1$d/Python"};
    int n = 0, minor, k;
    (void)note;
    for (minor = 14; minor >= 10; minor--)
        for (k = 0; k < 4 && n < capacity; k++) snprintf(names[n++], NAME_LENGTH, places[k], minor);
    return n;
}
#else
#define LIBRARY_HINT "a libpython3.X.so (python3 -c \"import sysconfig as s; print(s.get_config_var('LIBDIR') " \
    "+ '/' + s.get_config_var('INSTSONAME'))\")"

/* libpython3.X.so.1.0 by name: the dynamic loader's search (LD_LIBRARY_PATH, the ld.so cache) */
static int system_libraries(LibraryName *names, int capacity, const char **note) {
    int n = 0, minor;
    (void)note;
    for (minor = 14; minor >= 10 && n < capacity; minor--) snprintf(names[n++], NAME_LENGTH, "libpython3.%d.so.1.0", minor);
    return n;
}
#endif
#endif

/* resolve every function of the table in handle; NULL, or the name of the first missing one */
static const char *resolve(void *handle) {
    size_t k;
    for (k = 0; k < N_API; k++) {
        void *p = library_symbol(handle, API_TABLE[k].name);
        if (p == NULL) return API_TABLE[k].name;
        memcpy(API_TABLE[k].slot, &p, sizeof p);
    }
    return NULL;
}

/* "3.11.7 (main, ...)" -> 311; 0 if unreadable */
static int version_of(const char *text) {
    int major = 0, minor = 0;
    if (text == NULL || sscanf(text, "%d.%d", &major, &minor) != 2) return 0;
    return major * 100 + minor;
}

/* whether the standard library of Python `version` is under the prefix `home` (probe: the file looked for).
 * POSIX: lib/pythonX.Y/os.py. Windows: Lib\os.py, or the zipped library pythonXY.zip of an embeddable
 * distribution. */
static int has_stdlib(const char *home, int version, char *probe, size_t size) {
#ifdef _WIN32
    snprintf(probe, size, "%s\\python%d%d.zip", home, version / 100, version % 100);
    if (is_file(probe)) return 1;
    snprintf(probe, size, "%s\\Lib\\os.py", home);
#else
    snprintf(probe, size, "%s/lib/python%d.%d/os.py", home, version / 100, version % 100);
#endif
    return is_file(probe);
}

/* the home (prefix) of a Python library: the nearest parent folder with its standard library */
static int home_of_library(const char *library, int version, char *home, size_t size) {
    char path[4096], probe[4200];
    char *slash;
    snprintf(path, sizeof path, "%s", library);
    while ((slash = strrchr(path, SEPARATORS[0])) != NULL || (slash = strrchr(path, '/')) != NULL) {
        *slash = '\0';
        if (has_stdlib(path, version, probe, sizeof probe)) {
            snprintf(home, size, "%s", path[0] ? path : "/");
            return 1;
        }
    }
    return 0;
}

/* the value of key in resources/python_runtime.txt (key=value lines), or "" */
static void recorded(const char *resources, const char *key, char *out, size_t size) {
    char path[4200], line[4200];
    size_t n = strlen(key);
    FILE *f;
    out[0] = '\0';
    snprintf(path, sizeof path, "%s/python_runtime.txt", resources);
    f = fopen(path, "r");
    if (f == NULL) return;
    while (fgets(line, sizeof line, f) != NULL) {
        if (strncmp(line, key, n) == 0 && line[n] == '=') {
            line[strcspn(line, "\r\n")] = '\0';
            snprintf(out, size, "%s", line + n + 1);
            break;
        }
    }
    fclose(f);
}

/* set PYTHONHOME and PYTHONNOUSERSITE for Py_InitializeEx only, then restore the host's environment */
static void initialize(const char *home) {
    const char *names[2] = {"PYTHONHOME", "PYTHONNOUSERSITE"};
    const char *values[2];
    char *saved[2];
    int k;
    values[0] = home;
    values[1] = "1";
    for (k = 0; k < 2; k++) {
        const char *old = getenv(names[k]);
        saved[k] = old != NULL ? strdup(old) : NULL;
        if (old == NULL && values[k][0] != '\0') set_variable(names[k], values[k]);
    }
    py.Py_InitializeEx(0);           /* 0: the host's signal handlers stay */
    for (k = 0; k < 2; k++) {
        if (saved[k] != NULL) { set_variable(names[k], saved[k]); free(saved[k]); }
        else unset_variable(names[k]);
    }
    py.PyEval_SaveThread();          /* this thread keeps its thread state and releases the GIL */
}

/* finalized = the byte the runtime module's atexit handler sets: the module's, or a new one; 0, or 1 with
 * the Python error set. The caller holds the GIL. */
static int watch_finalization(PyObject *runtime) {
    PyObject *address = py.PyObject_GetAttrString(runtime, "finalized"), *view, *result = NULL;
    unsigned char *cell;
    if (address == NULL) return 1;
    cell = (unsigned char *)py.PyLong_AsVoidPtr(address);   /* NULL for None: no byte yet */
    py.PyErr_Clear();
    decref(address);
    if (cell != NULL) {
        finalized = cell;
        return 0;
    }
    cell = (unsigned char *)calloc(1, 1);
    if (cell == NULL) return 1;
    view = py.PyMemoryView_FromMemory((char *)cell, 1, PYBUF_WRITE);
    address = py.PyLong_FromVoidPtr(cell);
    if (view != NULL && address != NULL) {
        PyObject *watch = py.PyObject_GetAttrString(runtime, "watch"), *args = py.PyTuple_New(2);
        if (watch != NULL && args != NULL) {
            py.PyTuple_SetItem(args, 0, view);
            py.PyTuple_SetItem(args, 1, address);
            view = address = NULL;   /* the tuple has them */
            result = py.PyObject_CallObject(watch, args);
        }
        decref(args);
        decref(watch);
    }
    decref(view);
    decref(address);
    if (result == NULL) {
        free(cell);
        return 1;
    }
    decref(result);
    finalized = cell;
    return 0;
}

/* make py usable: the host's interpreter, or a libpython found and initialized here; 0 or 1 (logged) */
static int load_python(ModelInstance *comp, const char *resources) {
    char tried[3000] = "", library[4096], home[4096], env_home[4096];
    const char *candidates[SYSTEM_LIBRARIES + 2], *missing, *note = NULL;
    LibraryName names[SYSTEM_LIBRARIES];
    void *handle = NULL, *host;
    int n = 0, k, version = 0, from_host = 0;
    Gil g;
    PyObject *code = NULL, *globals = NULL, *result = NULL, *runtime;

    pthread_mutex_lock(&load_lock);
    if (python_ready && interpreter_gone(finalized)) {
        if (!py.Py_IsInitialized()) {
            pthread_mutex_unlock(&load_lock);
            fw_report_error(comp, "%s cannot be instantiated: the Python interpreter of this process has been "
                            "finalized", MODEL_NAME);
            return 1;
        }
        python_ready = 0;    /* the host initialized a new interpreter: bootstrap in it (the old one's objects are gone) */
        finalized = NULL;
    }
    if (python_ready) { pthread_mutex_unlock(&load_lock); return 0; }
    missing = host_library(&host) ? resolve(host) : "Py_IsInitialized";
    if (missing == NULL && py.Py_IsInitialized()) {
        from_host = 1;
    } else {
        recorded(resources, "library", library, sizeof library);
        if (getenv("GRINDFMU_PYTHON_LIBRARY") != NULL) candidates[n++] = getenv("GRINDFMU_PYTHON_LIBRARY");
        if (library[0] != '\0') candidates[n++] = library;
        {
            int found = system_libraries(names, SYSTEM_LIBRARIES, &note);
            for (k = 0; k < found; k++) candidates[n++] = names[k];
        }
        for (k = 0; k < n && handle == NULL; k++) {
            handle = open_library(candidates[k]);
            if (handle == NULL) {
                fw_append(tried, sizeof tried, "%s (%s)", candidates[k], "not found");
                continue;
            }
            missing = resolve(handle);
            version = version_of(missing == NULL ? py.Py_GetVersion() : NULL);
            if (missing != NULL || version < 310) {
                fw_append(tried, sizeof tried, "%s (%s%s)", candidates[k],
                          missing != NULL ? "not a CPython library: no " : "older than Python 3.10",
                          missing != NULL ? missing : "");
                handle = NULL;   /* never dlclose a libpython: its atexit handlers may be registered */
            } else {
                handle = take_library(candidates[k], handle);
            }
        }
        if (handle == NULL) {
            fw_report_error(comp, "%s cannot be instantiated: no Python 3.10 or newer shared library was found "
                            "in this process or on this machine; tried: %s%s%s. Set GRINDFMU_PYTHON_LIBRARY to the "
                            "path of " LIBRARY_HINT, MODEL_NAME, tried, note != NULL ? "; " : "", note != NULL ? note : "");
            pthread_mutex_unlock(&load_lock);
            return 1;
        }
        if (!py.Py_IsInitialized()) {
            char file[4096];
            const char *user_home = getenv("PYTHONHOME");
            home[0] = '\0';
            recorded(resources, "home", env_home, sizeof env_home);
            if (user_home != NULL) snprintf(home, sizeof home, "%s", user_home);
            else if (k - 1 < n && candidates[k - 1] == library && env_home[0] != '\0')
                snprintf(home, sizeof home, "%s", env_home);
            else if (library_file((void *)py.Py_IsInitialized, file, sizeof file))
                home_of_library(file, version, home, sizeof home);
            if (home[0] == '\0' || !has_stdlib(home, version, env_home, sizeof env_home)) {
                fw_report_error(comp, "%s cannot be instantiated: the standard library of Python %d.%d (%s) is not "
                                "where it should be (%s); set PYTHONHOME to that Python's prefix",
                                MODEL_NAME, version / 100, version % 100, candidates[k - 1],
                                home[0] ? env_home : "no prefix found");
                pthread_mutex_unlock(&load_lock);
                return 1;
            }
            initialize(home);
            own_interpreter = 1;
        }
    }
    if (!thread_key_made) {
        thread_key_made = pthread_key_create(&thread_key, thread_exit) == 0;
#ifndef _WIN32
        register_fork_hooks();  /* once per load of this library */
#endif
    }
    enter(&g);
    code = py.Py_CompileString(BOOTSTRAP, "<grindfmu runtime>", PY_FILE_INPUT);
    globals = code != NULL ? py.PyDict_New() : NULL;
    if (globals != NULL && py.PyDict_SetItemString(globals, "__builtins__", py.PyEval_GetBuiltins()) == 0)
        result = py.PyEval_EvalCode(code, globals, globals);
    runtime = result != NULL ? py.PyDict_GetItemString(globals, "runtime") : NULL;
    if (runtime != NULL && watch_finalization(runtime) == 0) {
        boot_load = py.PyObject_GetAttrString(runtime, "load");
        boot_describe = py.PyObject_GetAttrString(runtime, "describe");
        python_ready = boot_load != NULL && boot_describe != NULL;
    }
    if (!python_ready) py.PyErr_Clear();
    decref(result);
    decref(globals);
    decref(code);
    leave(&g);
    pthread_mutex_unlock(&load_lock);
    if (!python_ready) {
        fw_report_error(comp, "%s cannot be instantiated: the runtime's bootstrap failed in the %s Python",
                        MODEL_NAME, from_host ? "host's" : "embedded");
        return 1;
    }
    return 0;
}

/* ======================================================================= the instance */

#define FINALIZED "the Python interpreter of this process has been finalized, so this instance cannot run any more " \
                  "(only Terminate and FreeInstance still work)"

typedef struct {
    PyObject *slave;                 /* the slave object */
    PyObject *do_step;               /* its bound do_step, called without arguments */
    PyObject *messages;              /* its list of (status, text), drained after every call */
    PyObject *states[MAX_FMU_STATES];  /* the model-state bytes beside each pool slot */
    double call[2];                  /* t and h of the running doStep (slave.call) */
    volatile unsigned char *finalized; /* the byte of the interpreter the slave lives in */
} Backend;

/* log the pending Python exception as "<prefix>: <description>" into out (and clear it) */
static void describe_exception(char *out, size_t size) {
    PyObject *type = NULL, *value = NULL, *tb = NULL, *args, *text = NULL;
    const char *utf8 = NULL;
    py.PyErr_Fetch(&type, &value, &tb);
    py.PyErr_NormalizeException(&type, &value, &tb);
    if (value != NULL && tb != NULL) py.PyException_SetTraceback(value, tb);
    args = py.PyTuple_New(1);
    if (args != NULL && value != NULL) {
        py.Py_IncRef(value);
        py.PyTuple_SetItem(args, 0, value);
        text = py.PyObject_CallObject(boot_describe, args);
        if (text != NULL) utf8 = py.PyUnicode_AsUTF8AndSize(text, NULL);
    }
    snprintf(out, size, "%s", utf8 != NULL ? utf8 : "a Python exception that cannot be described");
    py.PyErr_Clear();
    decref(text);
    decref(args);
    decref(type);
    decref(value);
    decref(tb);
}

/* pass the slave's messages to the logger; errors outside fmi2DoStep also go to stderr */
static void drain(ModelInstance *comp, Backend *b, int to_stderr) {
    Py_ssize_t n = py.PyList_Size(b->messages), k;
    if (n <= 0) {
        if (n < 0) py.PyErr_Clear();
        return;
    }
    for (k = 0; k < n; k++) {
        PyObject *item = py.PyList_GetItem(b->messages, k);
        long status = item != NULL ? py.PyLong_AsLong(py.PyTuple_GetItem(item, 0)) : -1;
        const char *text = item != NULL ? py.PyUnicode_AsUTF8AndSize(py.PyTuple_GetItem(item, 1), NULL) : NULL;
        if (status < FW_OK || status > FW_FATAL || text == NULL) {
            py.PyErr_Clear();
            fw_log(comp, FW_ERROR, "the Python slave logged a message that is not (status, text)");
        } else if (to_stderr && status >= FW_ERROR) {
            fw_report_error(comp, "%s", text);
        } else {
            fw_log(comp, (FwStatus)status, "%s", text);
        }
    }
    py.PyList_SetSlice(b->messages, 0, n, NULL);
}

/* call slave.<method>(*args) (args may be NULL); the result, or NULL with the exception described in why */
static PyObject *call_slave(Backend *b, const char *method, PyObject *args, char *why, size_t size) {
    PyObject *function = py.PyObject_GetAttrString(b->slave, method), *result = NULL;
    if (function != NULL) result = py.PyObject_CallObject(function, args);
    decref(function);
    if (result == NULL) describe_exception(why, size);
    return result;
}

static PyObject *memory(void *data, size_t size, int flags) {
    return py.PyMemoryView_FromMemory((char *)data, (Py_ssize_t)size, flags);
}

static void release_backend(Backend *b) {
    int k;
    for (k = 0; k < MAX_FMU_STATES; k++) { decref(b->states[k]); b->states[k] = NULL; }
    decref(b->messages);
    decref(b->do_step);
    decref(b->slave);
    b->messages = b->do_step = b->slave = NULL;
}

FW_INTERNAL int model_instantiate(ModelInstance *comp, const char *resources) {
    char package_dir[4400], why[MESSAGE_LENGTH] = "";
    PyObject *cls = NULL, *args = NULL, *slave = NULL;
    Backend *b;
    Gil g;
    int k, failed = 0;
    if (resources == NULL) {
        fw_report_error(comp, "%s cannot be instantiated: the host gave no resources folder (a local file), "
                        "and this FMU runs Python code from it", MODEL_NAME);
        return 1;
    }
    if (load_python(comp, resources) != 0) return 1;
    b = (Backend *)calloc(1, sizeof *b);
    if (b == NULL) {
        fw_report_error(comp, "%s cannot be instantiated: out of memory", MODEL_NAME);
        return 1;
    }
    snprintf(package_dir, sizeof package_dir, "%s/%s", resources, PY_PACKAGE);
    b->finalized = finalized;
    enter(&g);
    args = py.PyTuple_New(4);
    if (args != NULL) {
        py.PyTuple_SetItem(args, 0, py.PyUnicode_FromString(PY_PACKAGE));
        py.PyTuple_SetItem(args, 1, py.PyUnicode_FromString(package_dir));
        py.PyTuple_SetItem(args, 2, py.PyUnicode_FromString(PY_SLAVE_MODULE));
        py.PyTuple_SetItem(args, 3, py.PyUnicode_FromString(PY_SLAVE_CLASS));
        cls = py.PyObject_CallObject(boot_load, args);
    }
    decref(args);
    args = NULL;
    if (cls != NULL) args = py.PyTuple_New(7);
    if (args != NULL) {
        py.PyTuple_SetItem(args, 0, memory(comp->d.values.r, sizeof comp->d.values.r, PYBUF_WRITE));
        py.PyTuple_SetItem(args, 1, memory(comp->d.values.i, sizeof comp->d.values.i, PYBUF_WRITE));
        py.PyTuple_SetItem(args, 2, memory(comp->d.values.b, sizeof comp->d.values.b, PYBUF_WRITE));
        py.PyTuple_SetItem(args, 3, memory(comp->d.values.s, sizeof comp->d.values.s, PYBUF_READ));
        py.PyTuple_SetItem(args, 4, memory(b->call, sizeof b->call, PYBUF_READ));
        py.PyTuple_SetItem(args, 5, py.PyUnicode_FromString(resources));
        py.PyTuple_SetItem(args, 6, py.PyUnicode_FromString(comp->instance_name));
        for (k = 0; k < 7 && py.PyTuple_GetItem(args, k) != NULL; k++) {}
        if (k == 7) slave = py.PyObject_CallObject(cls, args);
    }
    if (slave != NULL) {
        b->slave = slave;
        b->do_step = py.PyObject_GetAttrString(slave, "do_step");
        b->messages = b->do_step != NULL ? py.PyObject_GetAttrString(slave, "messages") : NULL;
    }
    if (b->messages == NULL) {
        describe_exception(why, sizeof why);
        failed = 1;
    } else {
        comp->backend = b;
        drain(comp, b, 1);
    }
    decref(args);
    decref(cls);
    if (failed && b->slave != NULL) {  /* the views go before the instance's memory does */
        char ignored[64];
        decref(call_slave(b, "close", NULL, ignored, sizeof ignored));
    }
    if (failed) release_backend(b);
    leave(&g);
    if (failed) {
        free(b);
        comp->backend = NULL;
        fw_report_error(comp, "%s instance %s cannot be instantiated: %s", MODEL_NAME, comp->instance_name, why);
        return 1;
    }
    return 0;
}

FW_INTERNAL const char *model_unavailable(ModelInstance *comp) {
    Backend *b = (Backend *)comp->backend;
    return b != NULL && interpreter_gone(b->finalized) ? FINALIZED : NULL;
}

FW_INTERNAL int model_free(ModelInstance *comp) {
    Backend *b = (Backend *)comp->backend;
    char why[MESSAGE_LENGTH];
    PyObject *result;
    Gil g;
    if (b == NULL) return 0;
    if (interpreter_gone(b->finalized)) {   /* what Python owned went with it; release what C owns */
        comp->backend = NULL;
        free(b);
        return 0;
    }
    enter(&g);
    result = call_slave(b, "close", NULL, why, sizeof why);  /* releases the memoryviews on this instance */
    drain(comp, b, 0);
    decref(result);
    release_backend(b);
    leave(&g);
    comp->backend = NULL;
    free(b);
    if (result != NULL) return 0;
    fw_log(comp, FW_ERROR, "freeing the instance: %s; the instance's memory is kept, not freed, because Python "
           "may still refer to it", why);
    return 1;
}

/* call a slave method without arguments that returns nothing; 0, or 1 with why */
static int run(ModelInstance *comp, const char *method, char *why, size_t size, int to_stderr) {
    Backend *b = (Backend *)comp->backend;
    PyObject *result;
    Gil g;
    enter(&g);
    result = call_slave(b, method, NULL, why, size);
    drain(comp, b, to_stderr);
    decref(result);
    leave(&g);
    return result == NULL;
}

FW_INTERNAL int model_start(ModelInstance *comp, char *why, size_t size) {
    return run(comp, "start", why, size, 1);
}

FW_INTERNAL int model_apply_params(ModelInstance *comp, char *why, size_t size) {
    return run(comp, "apply_params", why, size, 0);
}

FW_INTERNAL void model_safe_outputs(ModelInstance *comp) {
    char why[MESSAGE_LENGTH];
    if (run(comp, "safe_outputs", why, sizeof why, 0) != 0) fw_log(comp, FW_ERROR, "safe outputs: %s", why);
}

FW_INTERNAL FwStatus model_reset(ModelInstance *comp) {
    char why[MESSAGE_LENGTH];
    if (run(comp, "reset", why, sizeof why, 0) == 0) return FW_OK;
    fw_log(comp, FW_ERROR, "reset: %s", why);
    return FW_ERROR;
}

FW_INTERNAL FwStatus model_do_step(ModelInstance *comp, double current_time, double step_size) {
    Backend *b = (Backend *)comp->backend;
    char why[MESSAGE_LENGTH], t[REPR_LENGTH], message[MESSAGE_LENGTH + 64];
    PyObject *result;
    long status;
    Gil g;
    b->call[0] = current_time;
    b->call[1] = step_size;
    enter(&g);
    result = py.PyObject_CallObject(b->do_step, NULL);
    if (result == NULL) {
        describe_exception(why, sizeof why);
        status = -1;
    } else {
        status = py.PyLong_AsLong(result);
        decref(result);
        if (status < FW_OK || status > FW_ERROR) {
            py.PyErr_Clear();
            snprintf(why, sizeof why, "do_step returned %ld, not a status 0 (OK) to 3 (Error)", status);
            status = -1;
        }
    }
    drain(comp, b, 0);
    if (status < 0) {
        snprintf(message, sizeof message, "doStep at t = %s failed: %s", fw_repr(current_time, t), why);
        fw_fail(comp, message);  /* safe outputs; refused until reset or setFMUstate */
        status = FW_ERROR;
    }
    leave(&g);
    return (FwStatus)status;
}

/* ======================================================================= FMU states */

FW_INTERNAL int model_state_save(ModelInstance *comp, int slot) {
    Backend *b = (Backend *)comp->backend;
    char why[MESSAGE_LENGTH], *data;
    Py_ssize_t size;
    PyObject *state;
    Gil g;
    enter(&g);
    state = call_slave(b, "get_state", NULL, why, sizeof why);
    if (state != NULL && py.PyBytes_AsStringAndSize(state, &data, &size) != 0) {
        py.PyErr_Clear();
        snprintf(why, sizeof why, "get_state did not return bytes");
        decref(state);
        state = NULL;
    }
    drain(comp, b, 0);
    decref(b->states[slot]);
    b->states[slot] = state;
    leave(&g);
    if (state == NULL) fw_log(comp, FW_ERROR, "saving the FMU state: %s", why);
    return state == NULL;
}

FW_INTERNAL int model_state_restore(ModelInstance *comp, int slot) {
    Backend *b = (Backend *)comp->backend;
    char why[MESSAGE_LENGTH];
    PyObject *args, *result = NULL;
    Gil g;
    enter(&g);
    args = py.PyTuple_New(1);
    if (args != NULL) {
        py.Py_IncRef(b->states[slot]);
        py.PyTuple_SetItem(args, 0, b->states[slot]);
        result = call_slave(b, "set_state", args, why, sizeof why);
    } else {
        describe_exception(why, sizeof why);
    }
    drain(comp, b, 0);
    decref(result);
    decref(args);
    leave(&g);
    if (result == NULL) fw_log(comp, FW_ERROR, "the state cannot be restored: %s", why);
    return result == NULL;
}

FW_INTERNAL void model_state_free(ModelInstance *comp, int slot) {
    Backend *b = (Backend *)comp->backend;
    Gil g;
    if (b == NULL || b->states[slot] == NULL) return;
    enter(&g);
    decref(b->states[slot]);
    b->states[slot] = NULL;
    leave(&g);
}

FW_INTERNAL void model_state_bytes(ModelInstance *comp, int slot, const unsigned char **data, size_t *size) {
    Backend *b = (Backend *)comp->backend;
    char *bytes = NULL;
    Py_ssize_t n = 0;
    Gil g;
    enter(&g);
    if (py.PyBytes_AsStringAndSize(b->states[slot], &bytes, &n) != 0) { py.PyErr_Clear(); bytes = NULL; n = 0; }
    leave(&g);
    *data = (const unsigned char *)bytes;
    *size = (size_t)n;
}

FW_INTERNAL int model_state_load(ModelInstance *comp, int slot, const unsigned char *data, size_t size) {
    Backend *b = (Backend *)comp->backend;
    char why[MESSAGE_LENGTH];
    PyObject *state, *args, *result = NULL;
    Gil g;
    enter(&g);
    state = py.PyBytes_FromStringAndSize((const char *)data, (Py_ssize_t)size);
    args = state != NULL ? py.PyTuple_New(1) : NULL;
    if (args != NULL) {
        py.Py_IncRef(state);
        py.PyTuple_SetItem(args, 0, state);
        result = call_slave(b, "check_state", args, why, sizeof why);
    } else {
        describe_exception(why, sizeof why);
    }
    drain(comp, b, 0);
    if (result != NULL) {
        decref(b->states[slot]);
        b->states[slot] = state;
        state = NULL;
    }
    decref(state);
    decref(result);
    decref(args);
    leave(&g);
    if (result == NULL) fw_log(comp, FW_ERROR, "the model state in the serialized state is refused: %s", why);
    return result == NULL;
}
