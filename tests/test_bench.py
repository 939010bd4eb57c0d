"""The benchmark runs and reports every figure (no timing is asserted: the machine is shared)."""
import pytest

from build_tools.bench import LABELS, benchmark, format_benchmark

pytestmark = pytest.mark.integration


def test_benchmark_reports_every_configuration(fmus):
    result = benchmark(next(iter(fmus.values())).parent, stop_time=0.05, repeats=1)
    assert set(LABELS) <= set(result)
    assert all(result[k] > 0 for k in LABELS)
    assert result["fmi_overhead"] == pytest.approx(result["fmu_loop"] / result["python_loop"])
    assert "real-time factor" in format_benchmark(result)
