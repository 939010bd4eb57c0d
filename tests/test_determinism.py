"""HIL determinism of the C twins, measured in the native master: every doStep's instructions (valgrind), and no
allocation or system call between the first and the last doStep (an LD_PRELOAD counter, strace).

The full measurement runs every case for 20 s: about 3 minutes on 2 cores (valgrind runs
the loop some 50 times slower), so it is marked slow.
"""
import pytest

from grindfmu.build_tools.bench.determinism import (
    STOP_TIME,
    allocations,
    compile_counter,
    format_determinism,
    measure,
)
from grindfmu.build_tools.cosim import native
from grindfmu.build_tools.cosim.system import CONTROLLER, PLANT
from grindfmu.build_tools.experiments.cases import CASES

#: the goal: the worst doStep costs at most this many times the mean, on every case
WORST_OVER_MEAN = 1.5


@pytest.fixture(scope="module")
def measured(c_fmus):
    return measure(fmus=c_fmus)


@pytest.mark.slow
def test_after_the_first_every_do_step_costs_at_most_1_5_times_the_mean_on_every_case(measured):
    assert [r.case for r in measured] == list(CASES)
    for r in measured:
        assert r.stop_time == STOP_TIME == 20.0
        assert len(r.costs[CONTROLLER].counts) == 20_001 and len(r.costs[PLANT].counts) == 20_000
        for component, cost in r.costs.items():
            assert min(cost.counts) > 1000, (r.case, component)  # a doStep that computes, not an empty call
            assert max(cost.counts[1:]) <= WORST_OVER_MEAN * cost.mean, (r.case, component, cost.mean)
    print(format_determinism(measured))


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="the goal counts the first doStep too, and it is missed there: the controller's "
                   "first doStep starts the planner (the dRNN-PI's inverse put at rest at the measured force and "
                   "pressure, a safeguarded Newton iteration per operator), some 80k instructions against a mean of "
                   "8k on the step case; every later doStep is within 1.5 times the mean (the test above)")
def test_the_worst_do_step_costs_at_most_1_5_times_the_mean_on_every_case(measured):
    for r in measured:
        for component, cost in r.costs.items():
            assert cost.worst <= WORST_OVER_MEAN * cost.mean, (r.case, component, cost.worst, cost.mean)


@pytest.mark.slow
def test_no_do_step_allocates_or_calls_the_system_on_any_case(measured):
    for r in measured:
        assert r.allocations == 0, r.case
        assert r.system_calls == (), (r.case, r.system_calls[:5])


def test_the_allocation_counter_counts_what_an_fmu_allocates_in_its_steps(fmus, tmp_path):
    """The counter is not blind: Python-backed FMUs on libc's allocator (PYTHONMALLOC=malloc) allocate per step."""
    master = native.compile_master(tmp_path / "master")
    counter = compile_counter(tmp_path)
    dirs = native.unzip_fmus(fmus, tmp_path / "fmus")
    command = native.master_command(master, dirs[CONTROLLER], dirs[PLANT], stop_time=0.2, profile=True)
    assert allocations(command, counter, {"PYTHONMALLOC": "malloc"}) >= 201  # one or more in each controller doStep
