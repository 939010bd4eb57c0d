"""The benchmark runs every configuration and reports it (no timing is asserted: the machine is shared)."""
import json

import pytest

from grindfmu.build_tools.bench.loop import LABELS, benchmark, format_benchmark
from grindfmu.build_tools.cli import main

pytestmark = pytest.mark.integration


@pytest.fixture(scope="module")
def result(fmus):
    return benchmark(next(iter(fmus.values())).parent, stop_time=0.05, repeats=1)


@pytest.mark.slow
def test_benchmark_measures_every_configuration_of_both_runtimes_and_both_fmi_versions(result):
    assert "missing" not in result
    assert all(result[k] > 0 for k in LABELS)
    assert {"c_fmu_loop_us", "fmi3_fmu_loop_us", "fmi3_c_fmu_loop_us", "native_controller_fmu_us"} <= set(LABELS)
    text = format_benchmark(result)
    assert all(label in text for label in LABELS.values())
    assert "real-time factor of the all-C loop" in text


@pytest.mark.slow
def test_bench_json_is_one_object_on_the_last_line(fmus, capsys):
    assert main(["bench", "--fmu-dir", str(next(iter(fmus.values())).parent), "--stop", "0.02", "--repeats", "1",
                 "--json"]) == 0
    last = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(LABELS) <= set(last) and last["repeats"] == 1


def test_the_worst_do_step_row_is_the_c_twins_worst_do_step_in_instructions(result, c_fmus):
    from grindfmu.build_tools.bench.determinism import measure
    run, = measure(["step"], stop_time=0.05, fmus=c_fmus)
    assert result["doStep_instructions_max"] == max(cost.worst for cost in run.costs.values())
    assert sorted(run.costs) == ["controller", "plant"] and min(c.worst for c in run.costs.values()) > 1000
