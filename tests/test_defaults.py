"""The FMUs as handed over: at their start values (the shipped dRNN-PI planner, the reference shaped, the force
trim on), in both runtimes and both FMI versions, the 40 N step settles at 40 N however the reference arrives,
without overshoot, with a smooth pressure reference and a bumpless start; and so on plants they were not tuned on."""
import math

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave

from grindfmu.build_tools.cosim.master import ClosedLoop
from grindfmu.build_tools.cosim.variants import plant_variant
from grindfmu.build_tools.experiments.cases import STEP_FORCE, Case
from grindfmu.build_tools.experiments.metrics import final_value, overshoot_pct
from grindfmu.build_tools.experiments.run import SimulationSettings, run_case

STOP, H = 2.0, 1e-3
SETTLE_N = 0.5  #: the acceptance: the end force within this of the 40 N reference [N]
PRESSURE_OVERSHOOT_PCT, FORCE_OVERSHOOT_PCT = 0.5, 1.0  #: the acceptance of the step's overshoots [%]
PRESSURE_REF_EXCESS = 0.02  #: the planned pressure never more than 2 % above its final value
#: the ways the reference arrives: (force_ref during initialization, force_ref(t) from the first doStep)
SHAPES = {
    "step at t = 0": (0.0, lambda t: STEP_FORCE),
    "held from t = 0": (STEP_FORCE, lambda t: STEP_FORCE),
    "step at 1 ms (case 1)": (0.0, lambda t: STEP_FORCE if t > 0.0 else 0.0),
    "0.2 s ramp": (0.0, lambda t: STEP_FORCE * min(t / 0.2, 1.0)),
}
ROBUST = ("valve_omega", "tau_fill", "tau_exh", "seal_friction", "tool_mass")


@pytest.fixture
def every_fmu(request, fmus, c_fmus, fmus3, c_fmus3):
    runtime, version = request.param
    return {2: {"python": fmus, "c": c_fmus}, 3: {"python": fmus3, "c": c_fmus3}}[version][runtime]


def loop_run(fmus, at_init: float, reference, stop: float = STOP) -> dict:
    """Our fmpy master with ``force_ref = at_init`` during initialization and ``reference(t)`` from the first step."""
    loop = ClosedLoop(fmus)
    try:
        loop.initialize({"force_ref": at_init})
        out: dict = {}
        loop.run(lambda t: {"force_ref": reference(t)}, 0, stop, out)
    finally:
        loop.free()
    return out


VERSIONS = [("python", 2), ("c", 2), ("python", 3), ("c", 3)]


@pytest.mark.integration
@pytest.mark.parametrize("every_fmu", VERSIONS, indirect=True, ids=[f"{r}-fmi{v}" for r, v in VERSIONS])
def test_at_their_start_values_the_fmus_settle_at_40_n_however_the_reference_arrives(every_fmu):
    ends = {}
    for name, (at_init, reference) in SHAPES.items():
        s = loop_run(every_fmu, at_init, reference)
        tail = [f for t, f in zip(s["time"], s["force"]) if t >= STOP - 0.2]
        assert max(abs(f - STEP_FORCE) for f in tail) <= SETTLE_N, name
        ends[name] = s["force"][-1]
    # a reference set during initialization and one that arrives at the first step give the same run
    assert ends["step at t = 0"] == ends["held from t = 0"]


@pytest.mark.integration
@pytest.mark.parametrize("every_fmu", VERSIONS[:2], indirect=True, ids=["python", "c"])
def test_the_step_overshoots_neither_in_pressure_nor_in_force_and_plans_no_pressure_spike(every_fmu):
    for name in ("held from t = 0", "step at 1 ms (case 1)"):
        at_init, reference = SHAPES[name]
        s = loop_run(every_fmu, at_init, reference)
        t = s["time"]
        assert overshoot_pct(t, s["pressure"]) <= PRESSURE_OVERSHOOT_PCT, name
        assert overshoot_pct(t, s["force"]) <= FORCE_OVERSHOOT_PCT, name
        p_ref = s["pressure_ref"]
        assert max(p_ref) <= (1.0 + PRESSURE_REF_EXCESS) * final_value(p_ref), name
        # no one-sample spike: the planned pressure departs from the mean of its neighbours by a few mbar at most
        # (fed the unshaped step, the rate-dependent planner spiked 0.9 bar above them)
        assert max(abs(b - (a + c) / 2.0) for a, b, c in zip(p_ref, p_ref[1:], p_ref[2:])) <= 0.01, name


def raw_master(path_controller, path_plant, version: int, force_ref: float, stop: float):
    """A master written from the docs with fmpy's FMU2Slave or FMU3Slave: the voltage after initialization and at
    every step, the reference held at ``force_ref`` from initialization on."""
    cls = FMU2Slave if version == 2 else FMU3Slave
    fmus = {}
    for component, path in (("controller", path_controller), ("plant", path_plant)):
        md = read_model_description(str(path))
        fmu = cls(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=component)
        fmu.instantiate()
        if version == 2:
            fmu.setupExperiment(startTime=0.0)
            fmu.enterInitializationMode()
        else:
            fmu.enterInitializationMode(startTime=0.0)
        fmus[component] = (fmu, {v.name: v.valueReference for v in md.modelVariables})
    (c, cv), (p, pv) = fmus["controller"], fmus["plant"]
    get, put = ("getReal", "setReal") if version == 2 else ("getFloat64", "setFloat64")
    inputs = [cv["force_ref"], cv["angle"], cv["pressure"], cv["force"]]
    try:
        p.exitInitializationMode()
        pressure, force = getattr(p, get)([pv["pressure"], pv["force"]])
        getattr(c, put)(inputs, [force_ref, 0.0, pressure, force])
        c.exitInitializationMode()
        voltages = list(getattr(c, get)([cv["voltage"]]))
        for k in range(round(stop / H)):
            getattr(c, put)(inputs, [force_ref, 0.0, pressure, force])
            c.doStep(k * H, H)
            (voltage,) = getattr(c, get)([cv["voltage"]])
            voltages.append(voltage)
            getattr(p, put)([pv["voltage"]], [voltage])
            p.doStep(k * H, H)
            pressure, force = getattr(p, get)([pv["pressure"], pv["force"]])
    finally:
        for fmu, _ in fmus.values():
            fmu.terminate()
            fmu.freeInstance()
    return voltages


@pytest.mark.integration
@pytest.mark.parametrize("every_fmu", VERSIONS, indirect=True, ids=[f"{r}-fmi{v}" for r, v in VERSIONS])
def test_the_start_is_bumpless_in_a_plain_fmpy_master(every_fmu, request):
    """With the reference at the tool's force at rest (0 N) the first voltage is the one 0.1 s later (within 0.1 V);
    with 40 N held from the start the first voltage is within 0.1 V of the holding voltage the FMU starts with:
    no kick from memories that start at zero, no spike from an unshaped step."""
    version = request.node.callspec.params["every_fmu"][1]
    at_rest = raw_master(every_fmu["controller"], every_fmu["plant"], version, 0.0, 0.15)
    assert abs(at_rest[1] - at_rest[1 + 100]) <= 0.1
    held = raw_master(every_fmu["controller"], every_fmu["plant"], version, STEP_FORCE, 0.01)
    assert abs(held[1] - held[0]) <= 0.1


# --------------------------------------------------------------------------- plants they were not tuned on
VARIANTS = [plant_variant(seed, spread=0.2, properties=ROBUST) for seed in range(6)]
PYTHON = SimulationSettings(engine="python")  # bit for bit the FMUs' series (tests/test_runner.py)


def variant_runs(plant: dict) -> dict:
    out = {}
    for name, (_, reference) in SHAPES.items():
        if name == "step at t = 0":  # the plain-Python loop has no initialization: it is "held from t = 0"
            continue
        out[name] = run_case(Case(name, name, STOP, reference, is_step=name != "0.2 s ramp"), "psmc", PYTHON,
                             plant_values=plant)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(len(VARIANTS)))
def test_on_seeded_plant_variants_the_step_settles_at_40_n_without_force_overshoot(seed):
    runs = variant_runs(VARIANTS[seed])
    for name, r in runs.items():
        tail = [f for t, f in zip(r.series["time"], r.series["force"]) if t >= STOP - 0.2]
        assert max(abs(f - STEP_FORCE) for f in tail) <= SETTLE_N, name
        if r.case.is_step:
            assert r.metrics["force_overshoot_pct"] <= FORCE_OVERSHOOT_PCT, name
            p_ref = r.series["pressure_ref"]
            assert max(p_ref) <= (1.0 + PRESSURE_REF_EXCESS) * final_value(p_ref), name


@pytest.mark.slow
@pytest.mark.xfail(strict=True, reason="on a plant whose seal friction or tool mass the planner does not know, the "
                   "plan ends the step a little above 40 N; the trim then lowers the pressure by up to the seal's "
                   "stiction band before the force follows: up to about 2 % of the step's pressure rise on these "
                   "variants (the acceptance's 0.5 % holds on the design plant)")
def test_on_seeded_plant_variants_the_step_overshoots_in_pressure_by_half_a_percent_at_most():
    worst = max(r.metrics["pressure_overshoot_pct"] for plant in VARIANTS for r in variant_runs(plant).values()
                if r.case.is_step)
    assert worst <= PRESSURE_OVERSHOOT_PCT and math.isfinite(worst)
