"""fmu_src travels inside the FMUs: it must import with the standard library alone."""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

BLOCK_NUMPY = r'''
import importlib, pkgutil, sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in ("numpy", "scipy", "lxml", "matplotlib", "fmpy"):
            raise ImportError(f"{name} is blocked")
sys.meta_path.insert(0, Block())
import fmu_src
mods = [m.name for m in pkgutil.walk_packages(fmu_src.__path__, "fmu_src.")]
for m in mods:
    importlib.import_module(m)
print(len(mods))
try:
    import numpy
except ImportError:
    print("blocked")
'''


def test_all_of_fmu_src_imports_with_numpy_unimportable():
    result = subprocess.run([sys.executable, "-c", BLOCK_NUMPY], cwd=ROOT, capture_output=True, text=True)
    assert result.returncode == 0, result.stderr
    count, blocked = result.stdout.split()
    assert int(count) >= 7
    assert blocked == "blocked"
