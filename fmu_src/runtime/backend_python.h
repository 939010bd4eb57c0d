/* backend_python.h: the ModelData of the Python back end (backend_python.c).
 *
 * The model's state lives in the Python slave (fmu_src/slaves/), not in the
 * framework's Snapshot; the back end keeps it beside each FMU state. */
#ifndef BACKEND_PYTHON_H
#define BACKEND_PYTHON_H

typedef struct {
    char unused;    /* C99 has no empty struct */
} ModelData;

#endif
