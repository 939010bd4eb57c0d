"""CI's short soak: 60 s of the FMU closed loop at 1 ms, with no memory growth and no NaN."""
import importlib.util
from pathlib import Path

import pytest

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def test_a_60s_soak_keeps_memory_flat_and_outputs_finite(fmus):
    path = Path(__file__).resolve().parents[1] / "examples" / "soak.py"
    spec = importlib.util.spec_from_file_location("soak_example", path)
    soak = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(soak)
    result = soak.main(duration=60.0, fmu_dir=next(iter(fmus.values())).parent, progress=False)
    assert result["steps"] == 60_000
    assert result["nan_count"] == 0
    assert result["rss_growth_mb"] < 2.0
    assert result["max_force_error_N"] < 15.0  # the open-loop planner's error on the multisine, bounded
