"""Shared fixtures: the FMUs of both runtimes, built once per test session into a temporary folder.

They carry this machine's binary only (``platforms="host"``), which keeps the suite fast;
``tests/test_platforms.py`` builds every platform.
"""
import os
import tempfile

import pytest


def pytest_configure(config):
    """grindfmu's FMU cache in a folder of this session, so that tests never touch the user's."""
    os.environ["GRINDFMU_CACHE"] = tempfile.mkdtemp(prefix="grindfmu_test_cache_")


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """The two default Python-backed FMUs, freshly built: component name -> path."""
    from grindfmu.build_tools.export.fmus import build_all
    return build_all(tmp_path_factory.mktemp("fmus"), platforms="host")


@pytest.fixture(scope="session")
def loop_fmus(fmus):
    """The default FMUs (component name -> path), as the master takes them."""
    return fmus


@pytest.fixture(scope="session")
def c_fmus(tmp_path_factory):
    """Both default C twins: component name -> path."""
    from grindfmu.build_tools.export.fmus import build_all
    return build_all(tmp_path_factory.mktemp("c_fmus"), runtime="c", platforms="host")


@pytest.fixture(scope="session")
def c_loop(c_fmus):
    """The C twins (component name -> path)."""
    return c_fmus


@pytest.fixture(scope="session")
def fmus3(tmp_path_factory):
    """The two default Python-backed FMUs as FMI 3.0 FMUs: component name -> path."""
    from grindfmu.build_tools.export.fmus import build_all
    return build_all(tmp_path_factory.mktemp("fmus3"), fmi_version=3, platforms="host")


@pytest.fixture(scope="session")
def c_fmus3(tmp_path_factory):
    """Both default C twins as FMI 3.0 FMUs: component name -> path."""
    from grindfmu.build_tools.export.fmus import build_all
    return build_all(tmp_path_factory.mktemp("c_fmus3"), runtime="c", fmi_version=3, platforms="host")


@pytest.fixture(params=["python", "c"])
def runtime_fmus(request):
    """The default FMUs of each runtime in turn (the embedded-Python one and the C twins); only the runtime a
    test runs on is built (``-k c`` builds no Python-backed FMU)."""
    return request.getfixturevalue("fmus" if request.param == "python" else "c_fmus")


@pytest.fixture(params=["python", "c"])
def runtime_fmus3(request):
    """The FMI 3.0 FMUs of each runtime in turn, as :func:`runtime_fmus`."""
    return request.getfixturevalue("fmus3" if request.param == "python" else "c_fmus3")


@pytest.fixture
def slaves():
    """A list to put harness slaves in; each is freed after the test."""
    made = []
    yield made
    for s in made:
        s.free()
