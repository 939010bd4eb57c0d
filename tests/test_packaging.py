"""The wheel's package list names every package folder, and its data every file the code reads."""
import sys
from pathlib import Path

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
CONFIG = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def _folder(package: str) -> Path:
    """The source folder of an installed package name, through package-dir."""
    mapping = CONFIG["package-dir"]
    for prefix in sorted(mapping, key=len, reverse=True):
        if package == prefix or package.startswith(prefix + "."):
            return ROOT / mapping[prefix] / Path(*package[len(prefix):].lstrip(".").split(".") if
                                                  package != prefix else ())
    raise AssertionError(f"{package} is outside package-dir")


def test_every_package_folder_is_listed_and_every_listed_one_exists():
    listed = set(CONFIG["packages"])
    found = set()
    for prefix, folder in CONFIG["package-dir"].items():
        for init in (ROOT / folder).rglob("__init__.py"):
            rel = init.parent.relative_to(ROOT / folder)
            found.add(".".join([prefix, *rel.parts]))
    assert listed == found
    assert all((_folder(p) / "__init__.py").is_file() for p in listed)


def test_package_data_covers_the_c_sources_the_shipped_resources_and_the_sweep_files():
    from grindfmu.fmu_src.registry import MODELS
    data = CONFIG["package-data"]
    resources = [ROOT / "fmu_src" / r for entry in MODELS.values() for r in entry.resources]
    assert resources and all(path.is_file() for path in resources)
    needed = [p for p in ROOT.glob("fmu_src/**/*.[ch]")] + resources + [ROOT / "build_tools/cosim/native_master.c",
                                                                        ROOT / "build_tools/bench/alloc_counter.c",
                                                                        *ROOT.glob("examples/*.toml")]
    for path in needed:
        package = next(p for p in sorted(CONFIG["packages"], key=len, reverse=True)
                       if path.is_relative_to(_folder(p)))
        rel = path.relative_to(_folder(package))
        assert any(rel.match(pattern) for pattern in data.get(package, ())), (path, package)


def test_the_docs_script_and_the_docs_recorded_runs_are_not_installed():
    """docs/ (its pages and generate.py) lies outside every package folder, and the recorded runs of
    build_tools/data, which only the docs read, match no package-data pattern."""
    assert CONFIG["include-package-data"] is False  # else every file MANIFEST.in names inside a package ships
    assert not any((ROOT / "docs").is_relative_to(_folder(p)) for p in CONFIG["packages"])
    package = "grindfmu.build_tools"
    recorded = [p for p in (ROOT / "build_tools" / "data").iterdir() if p.suffix in (".json", ".csv")]
    assert len(recorded) >= 4
    for path in recorded:
        rel = path.relative_to(_folder(package))
        assert not any(rel.match(pattern) for pattern in CONFIG["package-data"].get(package, ())), path
