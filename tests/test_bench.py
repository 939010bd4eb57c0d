"""The benchmark runs and reports every figure (no timing is asserted: the machine is shared)."""
import json

import pytest

from grindfmu.build_tools.bench.loop import C_LABELS, FMI3_LABELS, LABELS, benchmark, format_benchmark
from grindfmu.build_tools.cli import main

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def result(fmus):
    return benchmark(next(iter(fmus.values())).parent, stop_time=0.05, repeats=1)


def test_benchmark_reports_every_configuration_of_both_runtimes(result):
    assert all(result[k] > 0 for k in list(LABELS) + list(C_LABELS) + list(FMI3_LABELS))
    assert result["fmi_overhead_ratio"] == pytest.approx(result["fmu_loop_us"] / result["python_loop_us"])
    assert result["native_overhead_ratio"] == pytest.approx(
        result["native_controller_fmu_us"] / result["controller_model_us"])
    assert result["controller_fmu_ratio"] == pytest.approx(result["controller_fmu_us"] / result["c_controller_fmu_us"])
    text = format_benchmark(result)
    assert "native C master" in text and "real-time factor of the all-C loop" in text and "FMI 3.0" in text


def test_bench_json_is_one_object_on_the_last_line(fmus, capsys):
    assert main(["bench", "--fmu-dir", str(next(iter(fmus.values())).parent), "--stop", "0.02", "--repeats", "1",
                 "--json"]) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("fmi_overhead_ratio", "controller_fmu_us", "controller_model_us", "native_controller_fmu_us"):
        assert last[key] > 0
