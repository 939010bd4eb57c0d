"""The metric definitions, on signals whose answers are known in closed form."""
import math

import numpy as np
import pytest

from build_tools.metrics import (control_energy, disturbance_response, overshoot_pct, rise_time,
                                 settling_time, tracking_metrics)

T = np.arange(0.0, 10.0, 1e-4)


def second_order_step(zeta, wn=10.0):
    wd = wn * math.sqrt(1 - zeta ** 2)
    return 1 - np.exp(-zeta * wn * T) * (np.cos(wd * T) + zeta / math.sqrt(1 - zeta ** 2) * np.sin(wd * T))


@pytest.mark.parametrize("zeta", [0.2, 0.5, 0.8])
def test_overshoot_of_a_second_order_step_is_exp_of_minus_pi_zeta(zeta):
    expected = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta ** 2))
    assert overshoot_pct(T, 2.0 + 3.0 * second_order_step(zeta)) == pytest.approx(expected, rel=1e-3)


def test_first_order_step_has_no_overshoot_and_textbook_rise_and_settling_times():
    tau = 0.3
    y = 1.0 - np.exp(-T / tau)
    assert overshoot_pct(T, y) == pytest.approx(0.0, abs=1e-6)  # the tail mean sits a hair below the peak
    assert rise_time(T, y) == pytest.approx(tau * math.log(9), abs=2e-4)
    assert settling_time(T, y) == pytest.approx(tau * math.log(50), abs=2e-4)


def test_downward_steps_are_measured_the_same_way():
    y = 5.0 - 2.0 * second_order_step(0.5)
    assert overshoot_pct(T, y) == pytest.approx(100 * math.exp(-math.pi * 0.5 / math.sqrt(0.75)), rel=1e-3)


def test_control_energy_of_a_constant_voltage():
    t = np.linspace(0.0, 3.0, 301)
    assert control_energy(t, np.full_like(t, 2.0)) == pytest.approx(12.0)


def test_disturbance_peak_and_recovery_on_a_known_bump():
    t = np.arange(0.0, 3.0, 1e-3)
    force = 40.0 - 10.0 * np.exp(-((t - 1.2) / 0.05) ** 2) * (t > 1.0)
    peak, recovery = disturbance_response(t, force, 1.0, 1.1)
    assert peak == pytest.approx(10.0, rel=1e-3)
    # |dev| = 1 N where exp(-((t-1.2)/0.05)^2) = 0.1, i.e. t = 1.2 + 0.05 sqrt(ln 10)
    assert recovery == pytest.approx(0.1 + 0.05 * math.sqrt(math.log(10)), abs=2e-3)


def test_tracking_errors_of_a_sine_and_the_skipped_start_up():
    t = np.arange(0.0, 10.0, 1e-3)
    ref = np.full_like(t, 30.0)
    force = ref - 2.0 * np.sin(2 * np.pi * t)
    force[t < 0.5] = 0.0  # a start-up transient the metrics must leave out
    series = {"time": t, "force_ref": ref, "force": force, "pressure_ref": np.ones_like(t),
              "pressure": np.ones_like(t) - 0.1, "voltage": np.ones_like(t)}
    m = tracking_metrics(series, is_step=False)
    assert m["rms_force_error_N"] == pytest.approx(2.0 / math.sqrt(2), rel=1e-3)
    assert m["max_abs_force_error_N"] == pytest.approx(2.0, rel=1e-4)
    assert m["rms_pressure_error_bar"] == pytest.approx(0.1)
    assert math.isnan(m["pressure_overshoot_pct"])


def test_step_metrics_of_a_disturbed_case_use_the_samples_before_the_disturbance():
    t = np.arange(0.0, 3.0, 1e-3)
    f = 40.0 * (1.0 - np.exp(-t / 0.1))
    f[(t > 1.5) & (t < 1.6)] += 20.0  # a burr: not an overshoot of the step
    series = {"time": t, "force_ref": np.full_like(t, 40.0), "force": f, "pressure_ref": f / 20,
              "pressure": f / 20, "voltage": f / 12}
    m = tracking_metrics(series, is_step=True, disturbances=((1.5, 1.6),))
    assert m["force_overshoot_pct"] == pytest.approx(0.0, abs=1e-3)
    assert m["disturbance_peak_deviation_N"] == pytest.approx(20.0, abs=0.01)
