"""Every default of the plant is SYSTEM.md's, so that a changed constant is a visible decision.

The table below is SYSTEM.md section 3 (and section 8's sensor noise) (the design's spec, outside this repository),
transcribed once with its units. A default that differs from it fails here; the
decisions that depart from SYSTEM.md on purpose are listed in DECIDED, each with the
reason, which the README's model section also gives.
"""
import dataclasses

import pytest

from grindfmu.fmu_src.plant.model import PlantParams

#: SYSTEM.md section 3, field by field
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
    # SYSTEM.md section 8, sensor noise (option, off by default): Gaussian, seeded, 0.3 N and 0.005 bar
    "sensor_noise": 0, "force_noise": 0.3, "pressure_noise": 0.005,
}

#: defaults that depart from SYSTEM.md on purpose: field -> (SYSTEM.md's value, ours, why)
DECIDED = {
    "internal_step": (1e-4, 2.5e-4, "RK4 at 0.25 ms: the contact force within 1.3e-4 N of a 25 us reference "
                                    "at 2.5x less cost (tests/test_plant.py pins the accuracy)"),
}


@pytest.mark.parametrize("name", sorted(PLANT_TABLE))
def test_the_plant_default_is_system_md_s(name):
    assert getattr(PlantParams(), name) == PLANT_TABLE[name]


def test_every_plant_parameter_is_either_from_the_table_or_a_recorded_decision_or_a_setting():
    # SYSTEM.md: "a parameter may override the initial pressure"; the noise is "seeded"
    settings = {"initial_pressure", "noise_seed"}
    fields = {f.name for f in dataclasses.fields(PlantParams)}
    unexplained = fields - set(PLANT_TABLE) - set(DECIDED) - settings
    assert not unexplained, unexplained
    for name, (system, ours, why) in DECIDED.items():
        assert getattr(PlantParams(), name) == ours and system != ours and why


def test_the_static_valve_gain_follows_from_the_table():
    assert PlantParams().valve_gain == pytest.approx(0.6)  # SYSTEM.md: gain 0.6 bar/V = a / c
