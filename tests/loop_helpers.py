"""Helpers the FMU tests share: a small dRNN-PI planner and the state round trip of a closed loop."""
from grindfmu.build_tools.cosim.master import ClosedLoop
from grindfmu.build_tools.experiments.run import SENSOR_NOISE
from grindfmu.fmu_src.controller.hysteresis import DRNNPIModel

#: every option on: the FMU's start values (the shipped dRNN-PI planner, the shaper, the force trim) and the
#: sensor noise
EVERY_OPTION = {"controller": {}, "plant": SENSOR_NOISE}


def drnn_planner() -> DRNNPIModel:
    """A dRNN-PI planner near the static line, with live play operators and hidden state."""
    return DRNNPIModel(
        w0=1.0 / 35.0, thresholds=[5.0, 15.0], w_hx=[[0.8, 0.3], [-0.5, 0.6]], alpha=[0.9, 0.7],
        beta=[0.1, -0.2], W=[[0.002, -0.001], [0.001, 0.002]], b_g=[0.001, 0.0005],
        bias=60.0 / 35.0, sample_period=1e-3, input_scale=50.0, rate_scale=200.0, input_offset=20.0)


def state_round_trip(loop_fmus, case, stop: float, *, split_step: int = 500, serialized: bool = False,
                     start_values=None):
    """Run to ``split_step``, take the FMU states, run to ``stop``, restore them, run to ``stop`` again.

    With ``serialized`` the states go through fmi2SerializeFMUstate and back, and
    serializing the restored state must give the same bytes. ``start_values``:
    component name -> {variable: value}, set before initialization.

    Returns
    -------
    tuple of dict
        The rows before the split, and the two runs after it.
    """
    loop = ClosedLoop(loop_fmus, start_values=start_values)
    try:
        loop.initialize(case.signals(0.0))
        prefix, first, second = {}, {}, {}
        loop.run(case.signals, 0, (split_step - 1) * loop.step_size, prefix)
        state = loop.get_state()
        if serialized:
            comps = loop.components
            blobs = {n: comps[n].serialize(s) for n, s in state["fmus"].items()}
            state["fmus"] = {n: comps[n].deserialize(b) for n, b in blobs.items()}
            assert {n: comps[n].serialize(s) for n, s in state["fmus"].items()} == blobs
        loop.run(case.signals, split_step, stop, first)
        loop.set_state(state)
        loop.run(case.signals, split_step, stop, second)
    finally:
        loop.free()
    return prefix, first, second


def check_round_trip_with_every_option(loop_fmus, *, serialized: bool) -> None:
    """The state round trip of case 5 split at 1.0 s, while the tool tilts, with :data:`EVERY_OPTION` on.

    The trim's integral and filters, the dRNN's hidden state and the noise generator all
    carry over the split, so a state that loses one of them gives another second run.
    """
    from grindfmu.build_tools.experiments.cases import get_case
    case = get_case("tilt")
    _, first, second = state_round_trip(loop_fmus, case, 1.8, split_step=1000, serialized=serialized,
                                        start_values=EVERY_OPTION)
    assert first == second
    _, plain, _ = state_round_trip(loop_fmus, case, 1.8, split_step=1000, start_values={"controller": {
        "paper_configuration": True, "planner_model": ""}})
    assert first["voltage"] != plain["voltage"]  # the options were on
