"""Test helpers around the one fmpy wrapper (build_tools.cosim.instance.FmuInstance): an instance that logs
everything, an FMU unzipped, a binary extracted for ldd and nm."""
import subprocess
import zipfile
from pathlib import Path

from grindfmu.build_tools.cosim.instance import DISCARD, ERROR, OK, WARNING, FmuInstance

H = 1e-3
__all__ = ["DISCARD", "ERROR", "H", "OK", "WARNING", "Slave", "binary_in", "documented_zig_command", "unzip"]


def Slave(fmu_path, *, unzipdir=None, name="test", logging_on=True) -> FmuInstance:  # noqa: N802 - reads as a class
    """An instance with every log message captured (``.messages``) and statuses returned rather than raised."""
    return FmuInstance(fmu_path, name, logging_on=logging_on, unzipdir=unzipdir)


def unzip(fmu, folder):
    """Extract an FMU into ``folder``; returns the folder."""
    with zipfile.ZipFile(fmu) as z:
        z.extractall(folder)
    return Path(folder)


def documented_zig_command(readme: str, platform: str) -> str:
    """The ``zig cc`` command that ``sources/README.txt`` documents for one platform's binary."""
    commands = [line.strip() for line in readme.splitlines()
                if line.strip().startswith("python -m ziglang cc") and f"-o binaries/{platform}/" in line]
    assert len(commands) == 1, commands
    return commands[0]


def binary_in(fmu, model: str, folder: Path) -> tuple[Path, str]:
    """An FMU's linux64 binary written into ``folder``, and what ``ldd`` says of it."""
    with zipfile.ZipFile(fmu) as z:
        binary = Path(folder) / f"{model}.so"
        binary.write_bytes(z.read(f"binaries/linux64/{model}.so"))
    return binary, subprocess.run(["ldd", str(binary)], capture_output=True, text=True).stdout
