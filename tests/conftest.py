"""Shared fixtures: FMUs built once per test session into a temporary folder."""
import pytest


@pytest.fixture(scope="session")
def fmus(tmp_path_factory):
    """The two default FMUs, freshly built: model name -> path."""
    from build_tools.export import build_all
    return build_all(tmp_path_factory.mktemp("fmus"))


@pytest.fixture(scope="session")
def loop_fmus(fmus):
    """The default FMUs keyed by component name, as the master takes them."""
    return {"controller": fmus["GrindingController"], "plant": fmus["PneumaticPlant"]}
