"""Every default of the plant and the controller is the design's, so that a changed constant is a visible decision.

The tables below are the design's plant table (and its sensor noise) for the plant and its
signal flow, planner, trackers and interfaces for the controller (docs/model.md states them),
transcribed once with their units. A default that differs from them fails here; the
decisions that depart from the design on purpose are listed in DECIDED (plant) and
CONTROLLER_DECIDED, each with the reason, which docs/model.md also gives;
the controller's parameters on which the design is silent are in CONTROLLER_SILENT, each
with where its value comes from.
"""
import dataclasses

import pytest

from grindfmu.fmu_src.controller.interface import CONTROLLER
from grindfmu.fmu_src.controller.planner import PlannerParams
from grindfmu.fmu_src.controller.planner_files import SHIPPED
from grindfmu.fmu_src.controller.trackers import TRACKERS, TrackerParams
from grindfmu.fmu_src.plant.model import PlantParams

#: the design's plant table, field by field
PLANT_TABLE = {
    # valve, paper eq. (3): a = 960 bar/(V s^2), b = 64 1/s, c = 1600 1/s^2; u in [0, 10] V; 0 to 6.5 bar
    "a": 960.0, "b": 64.0, "c": 1600.0, "u_min": 0.0, "u_max": 10.0, "p_min": 0.0, "p_supply": 6.5,
    # line: tau_fill = 0.008 s, tau_exh = 0.012 s, Delta_0 = 0.5 bar
    "tau_fill": 0.008, "tau_exh": 0.012, "delta0": 0.5,
    # seal (LuGre): sigma0 = 1e5 N/m, sigma1 = 300 N s/m, sigma2 = 10 N s/m, F_c0 = 2 N, mu_c = 0.02,
    # F_s = 1.4 F_c, v_s = 0.005 m/s
    "sigma0": 1e5, "sigma1": 300.0, "sigma2": 10.0, "f_c0": 2.0, "mu_c": 0.02, "fs_ratio": 1.4, "v_s": 0.005,
    # cylinder: A = 3.5e-4 m^2, F_0 = 60 N
    "area": 3.5e-4, "f_0": 60.0,
    # guide friction: F_g tanh(v / 1 mm/s) + c_g v, F_g = 1 N, c_g = 20 N s/m
    "f_g": 1.0, "c_g": 20.0, "v_g": 0.001,
    # load end: m = m0 + m_l = 1.5 + 2.0 kg, g = 9.81 m/s^2
    "m0": 1.5, "m_l": 2.0, "g": 9.81,
    # workpiece k_e = 2e4 N/m, c_e = 300 N s/m; load cell k_lc = 1e6 N/m, c_lc = 2000 N s/m
    "k_e": 2e4, "c_e": 300.0, "k_lc": 1e6, "c_lc": 2000.0,
    # end stops outside [-0.01, 0.02] m: k_stop = 1e6 N/m, c_stop = 2000 N s/m
    "x_min": -0.01, "x_max": 0.02, "k_stop": 1e6, "c_stop": 2000.0,
    # initialization: at rest in equilibrium, touching the work; a parameter may override the pressure
    "equilibrium_start": True, "contact_mode": 0,
    # the design's sensor noise (option, off by default): Gaussian, seeded, 0.3 N and 0.005 bar
    "sensor_noise": 0, "force_noise": 0.3, "pressure_noise": 0.005,
}

#: defaults that depart from the design on purpose: field -> (the design's value, ours, why)
DECIDED = {
    "internal_step": (1e-4, 2.5e-4, "RK4 at 0.25 ms: the contact force within 1 mN of a 25 us reference "
                                    "at 2.5x less cost (tests/test_plant.py pins the accuracy)"),
}


@pytest.mark.parametrize("name", sorted(PLANT_TABLE))
def test_the_plant_default_is_the_designs(name):
    assert getattr(PlantParams(), name) == PLANT_TABLE[name]


def test_every_plant_parameter_is_either_from_the_table_or_a_recorded_decision_or_a_setting():
    # the design: "a parameter may override the initial pressure"; the noise is "seeded"
    settings = {"initial_pressure", "noise_seed"}
    fields = {f.name for f in dataclasses.fields(PlantParams)}
    unexplained = fields - set(PLANT_TABLE) - set(DECIDED) - settings
    assert not unexplained, unexplained
    for name, (system, ours, why) in DECIDED.items():
        assert getattr(PlantParams(), name) == ours and system != ours and why


def test_the_static_valve_gain_follows_from_the_table():
    assert PlantParams().valve_gain == pytest.approx(0.6)  # the design: gain 0.6 bar/V = a / c


#: the design's controller (signal flow, planner, trackers, interfaces), field by field
CONTROLLER_TABLE = {
    # section 1: the controller's sample period is 1 ms
    "T": 0.001,
    # section 6: the default tracker is the two-degree-of-freedom PSMC; G_v the static valve gain (0.6 bar/V)
    "tracker": TRACKERS.index("psmc"), "valve_gain": 0.6,
    # section 6, the classic PSMC kept for the comparison: F = 10 V, lambda = 0.03 s, K_p = 3, K_i = 30, K_d = 0.02
    "classic_F": 10.0, "classic_lambda": 0.03, "classic_kp": 3.0, "classic_ki": 30.0, "classic_kd": 0.02,
    # section 3's valve range u in [0, 10] V, section 7's voltage limits
    "u_min": 0.0, "u_max": 10.0,
    # section 4: F_p,ref = F_ref - m g cos(angle) + f_hat with the plant's m0 + m_l = 1.5 + 2.0 kg and g = 9.81;
    # f_hat defaults to 0; the static line p = (F + F_0)/(A 1e5) with A = 3.5e-4 m^2, F_0 = 60 N; p_ref is
    # clamped to the valve's pressure range, 0 to 6.5 bar
    "m0": 1.5, "m_l": 2.0, "g": 9.81, "angle_compensation": True, "friction_estimate": 0.0,
    "area": 3.5e-4, "f_0": 60.0, "p_min": 0.0, "p_max": 6.5,
}

#: controller defaults that depart from the design on purpose: field -> (the design's value, ours, why)
CONTROLLER_DECIDED = {
    "lambda_": (0.05, 0.03, "section 6's trial value; grindfmu tune's 2-DOF PSMC rule chose 30 ms"),
    "tau_lead": (0.04, 0.05, "section 6's trial value; grindfmu tune's 2-DOF PSMC rule chose 50 ms"),
    "F": (10.0, 6.0, "section 6's turn-1 value; grindfmu tune's rule chose 6 V (the bound on what the "
                     "voltage adds to the proxy's holding voltage)"),
    "kp": (3.0, 15.0, "section 6's turn-1 value; tuned by the 2-DOF PSMC rule (section 6: 'do not treat "
                      "the trial numbers as the answer')"),
    "ki": (30.0, 20.0, "as kp"),
    "kd": (0.02, 0.05, "as kp"),
    "force_trim_gain": (0.0, 25.0, "section 1 and 7: the trim off by default (gain 0); the FMU's start values are "
                                   "the recommended configuration, the trim on with grindfmu tune's gains, and "
                                   "paper_configuration = true is the paper's (issue 21, docs/model.md)"),
    "force_trim_kp": (0.0, 0.4, "as force_trim_gain"),
}

#: controller parameters on which the design is silent: field -> (default, where it comes from)
CONTROLLER_SILENT = {
    "rate_limit": (100.0, "about the valve's fastest rise on a full 0 -> 10 V step (trackers.py)"),
    "pid_kp": (15.0, "the PID's tuning rule (section 6 gives the rule, not the gains)"),
    "pid_ki": (240.0, "the PID's tuning rule"),
    "pid_kd": (0.1, "the PID's tuning rule"),
    "pd_kp": (13.0, "the PD's tuning rule (section 6 gives the rule, not the gains)"),
    "pd_kd": (0.3, "the PD's tuning rule"),
    "guide_friction": (1.0, "the plant's guide friction F_g, which the rod force must add on the workpiece"),
    "friction_band": (1.0, "the reversal over which the guide friction turns over (planner.py)"),
    "lead_time": (0.03, "grindfmu tune's lead rule (the line's and load end's lag)"),
    "lead_limit": (5.0, "bounds the lead's share of the planned force (planner.py)"),
    "force_rate_limit": (500.0, "grindfmu tune's reference-shaper rule"),
    "force_time_constant": (0.04, "grindfmu tune's reference-shaper rule"),
    "paper_configuration": (False, "the switch of the paper's exact configuration (true: not shaped, the trim off)"),
    "force_trim_deadband": (0.25, "the trim's dead band against the seal's stiction: half the 0.5 N the step "
                                  "settles to (planner.py)"),
    "force_trim_band": (5.0, "grindfmu tune's force-trim rule"),
    "force_filter_time": (0.0015, "grindfmu tune's force-trim rule"),
    "trim_limit": (20.0, "bound on the trim's integral (planner.py)"),
    "planner_adaptation": (False, "issue 25: off by default; on, the inverse's output layer adapts (adaptation.py)"),
    "adaptation_gain": (20.0, "the adaptation's rate, chosen on variants 100-103 (outside the tested family 0-7) "
                              "from 5, 10, 20, 40: 40 went unstable on one (adaptation.py)"),
    "adaptation_deadzone": (0.5, "above the sensor noise's 0.3 N standard deviation once low-passed (adaptation.py)"),
    "adaptation_leakage": (0.001, "a 1000 s pull toward the shipped weights: slow beside a 40 s commissioning"),
    "adaptation_bound": (0.5, "each weight within half the static line's gain of the shipped one (adaptation.py)"),
    "adaptation_min_force": (2.0, "the tool in contact: well above the sensor's noise, below the case forces"),
}


def _controller_default(name):
    return getattr(TrackerParams() if name in {f.name for f in dataclasses.fields(TrackerParams)}
                   else PlannerParams(), name)


@pytest.mark.parametrize("name", sorted(CONTROLLER_TABLE))
def test_the_controller_default_is_the_designs(name):
    assert _controller_default(name) == CONTROLLER_TABLE[name]


def test_the_planners_model_knowledge_is_the_default_plants():
    plant, planner = PlantParams(), PlannerParams()
    for name in ("m0", "m_l", "g", "area", "f_0", "p_min"):
        assert getattr(planner, name) == getattr(plant, name), name
    assert planner.p_max == plant.p_supply and planner.guide_friction == plant.f_g
    assert TrackerParams().valve_gain == pytest.approx(plant.valve_gain, rel=1e-15)


def test_every_controller_parameter_is_from_the_table_a_recorded_decision_or_where_the_spec_is_silent():
    fields = {f.name for cls in (TrackerParams, PlannerParams) for f in dataclasses.fields(cls)}
    groups = (set(CONTROLLER_TABLE), set(CONTROLLER_DECIDED), set(CONTROLLER_SILENT))
    assert fields == set.union(*groups) and sum(map(len, groups)) == len(fields)  # each in exactly one
    for name, (system, ours, why) in CONTROLLER_DECIDED.items():
        assert _controller_default(name) == ours and system != ours and why
    for name, (ours, source) in CONTROLLER_SILENT.items():  # a changed default is a visible decision here too
        assert _controller_default(name) == ours and source, name
    # section 4's planner is the identified inverse: the FMU plans with the shipped dRNN-PI (issue 21), and the
    # static line, the fallback and the baseline, is planner_model = ""
    assert CONTROLLER.variable("planner_model").start == SHIPPED.name


#: the design's interfaces: "tunable where it makes sense". The controller's model knowledge, limits, period and
#: tracker choice are fixed (a master that changes them mid-run changes the device, not the tuning); every
#: gain, friction, lead and trim setting is tunable. The plant's parameters are the device: all fixed.
CONTROLLER_FIXED = {"tracker", "T", "u_min", "u_max", "valve_gain", "m0", "m_l", "g", "area", "f_0", "p_min", "p_max",
                    "paper_configuration"}


def test_the_controller_s_gains_and_settings_are_tunable_and_its_model_knowledge_and_the_plant_are_fixed():
    for cls in (TrackerParams, PlannerParams):
        for f in dataclasses.fields(cls):
            assert f.metadata["tunable"] is (f.name not in CONTROLLER_FIXED), f.name
    assert not any(f.metadata["tunable"] for f in dataclasses.fields(PlantParams))
