"""A test harness for one FMU instance under fmpy: every log message captured, statuses returned, not raised."""
import shutil
import subprocess
import zipfile
from pathlib import Path

import fmpy
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

from grindfmu.fmu_src.registry import SPECS

H = 1e-3
OK, WARNING, DISCARD, ERROR = 0, 1, 2, 3
SETTERS = {"Real": "setReal", "Integer": "setInteger", "Enumeration": "setInteger", "Boolean": "setBoolean",
           "String": "setString"}


class Slave:
    """One FMU instance with every log message captured, statuses returned rather than raised."""

    def __init__(self, fmu_path, *, unzipdir=None, name="test", logging_on=True):
        self.md = read_model_description(str(fmu_path))
        self.spec = SPECS[self.md.modelName]
        self.own_dir = unzipdir is None
        self.unzipdir = extract(str(fmu_path)) if unzipdir is None else unzipdir
        self.messages = []

        def log(component, instance, status, category, message):
            self.messages.append((status, message.decode().replace("%%", "%")))
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(log)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(fmpy.calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(fmpy.free)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=self.callbacks, loggingOn=logging_on)

    def vr(self, name):
        return self.spec.value_reference(name)

    def call(self, method, *args):
        """The status of an FMI call (fmpy raises on error; the value if it returns one)."""
        try:
            result = getattr(self.fmu, method)(*args)
        except FMICallException as exc:
            return exc.status
        return OK if result is None else result

    def setup(self, **values):
        """setupExperiment, the start values, enterInitializationMode."""
        self.fmu.setupExperiment(startTime=0.0)
        for name, value in values.items():
            getattr(self.fmu, SETTERS[self.spec.variable(name).type])([self.vr(name)], [value])
        self.fmu.enterInitializationMode()

    def start(self, **values):
        self.setup(**values)
        return self.call("exitInitializationMode")

    def set(self, **values):
        return self.call("setReal", [self.vr(n) for n in values], list(values.values()))

    def get(self, name):
        return self.fmu.getReal([self.vr(name)])[0]

    def step(self, t=0.0, h=H):
        return self.call("doStep", t, h)

    def errors(self):
        return [m for s, m in self.messages if s == ERROR]

    def free(self):
        self.fmu.freeInstance()
        if self.own_dir:
            shutil.rmtree(self.unzipdir, ignore_errors=True)


def unzip(fmu, folder):
    """Extract an FMU into ``folder``; returns the folder."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    return Path(folder)


def binary_in(fmu, model: str, folder: Path) -> tuple[Path, str]:
    """An FMU's linux64 binary written into ``folder``, and what ``ldd`` says of it."""
    with zipfile.ZipFile(fmu) as z:
        binary = Path(folder) / f"{model}.so"
        binary.write_bytes(z.read(f"binaries/linux64/{model}.so"))
    return binary, subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
