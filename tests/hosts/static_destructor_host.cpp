// static_destructor_host.cpp: a C++ host whose model object is a static, freed by its destructor after the
// host's own Python interpreter was finalized: the lifecycle of OMSimulator's Python API at the end of a
// script (Py_Exit -> exit() -> oms::Scope::~Scope -> fmi2Terminate, fmi2FreeInstance). tests/test_lifecycle.py
// runs it and wants exit status 0.
//
//     static_destructor_host FMU_DIR
#include <Python.h>

#include <cstdio>

#include "fmu2_host.h"

namespace {

struct Model {
    Fmu fmu = {};
    Ports ports = {};
    bool live = false;

    ~Model() {
        if (!live) return;
        int terminated = fmu.terminate(fmu.instance);
        fmu.free_instance(fmu.instance);
        std::printf("destructor: terminate %d, freed\n", terminated);
        std::fflush(stdout);
    }
};

Model model;  // destroyed after main, as the host's static scope is

}  // namespace

int main(int argc, char **argv) {
    if (argc < 2) die("usage: static_destructor_host FMU_DIR");
    Py_InitializeEx(0);
    fmu_load(&model.fmu, argv[1], &model.ports);
    controller_start(&model.fmu, &model.ports, "static");
    model.live = true;
    std::printf("voltage %.17g\n", controller_steps(&model.fmu, &model.ports, 0, 50));
    std::fflush(stdout);
    Py_Exit(0);  // finalizes the interpreter, then exit(0) runs the static destructors
}
