"""The metric definitions, on signals whose answers are known in closed form."""
import math

import numpy as np
import pytest

from grindfmu.build_tools.experiments.metrics import (
    control_energy,
    disturbance_metrics,
    overshoot_pct,
    recovery_time,
    reversals,
    rise_time,
    settling_time,
    total_variation,
    tracking_metrics,
    voltage_kick,
)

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
    assert settling_time(T, y, (T > 0).astype(float)) == pytest.approx(tau * math.log(50), abs=2e-4)


def test_settling_is_judged_against_the_reference_not_the_final_value():
    y = 0.95 * (1.0 - np.exp(-T / 0.3))  # settles 5 % short: inside its own 2 % band, never in the reference's
    ref = (T > 0).astype(float)  # the 0 -> 1 step: the band is 2 % of it
    assert math.isnan(settling_time(T, y, ref))
    assert settling_time(T, y, 0.95 * ref) == pytest.approx(0.3 * math.log(50), abs=2e-4)


def test_downward_steps_are_measured_the_same_way():
    y = 5.0 - 2.0 * second_order_step(0.5)
    assert overshoot_pct(T, y) == pytest.approx(100 * math.exp(-math.pi * 0.5 / math.sqrt(0.75)), rel=1e-3)


@pytest.mark.parametrize("start, end", [(10.0, 40.0), (40.0, 10.0), (-20.0, 5.0)])
def test_steps_that_do_not_start_from_zero_rise_and_settle_on_the_change_not_on_the_level(start, end):
    """A first-order step between two non-zero levels: the 10-90 % rise is tau ln 9 and the 2 % band is 2 % of
    the change |end - start| around the reference, so settling takes tau ln 50. A band taken of the final level
    (2 % of 40 N instead of 30 N) or a rise measured from zero would miss both."""
    tau = 0.2
    y = end + (start - end) * np.exp(-T / tau)
    ref = np.where(T > 0, end, start)
    assert overshoot_pct(T, y) == pytest.approx(0.0, abs=1e-6)
    assert rise_time(T, y) == pytest.approx(tau * math.log(9), abs=2e-4)
    assert settling_time(T, y, ref) == pytest.approx(tau * math.log(50), abs=2e-4)
    metrics = tracking_metrics({"time": T, "force_ref": ref, "force": y, "pressure_ref": ref / 20,
                                "pressure": y / 20, "voltage": np.full_like(T, 1.0)}, is_step=True)
    assert metrics["rise_time_s"] == pytest.approx(tau * math.log(9), abs=2e-4)
    assert metrics["settling_time_s"] == pytest.approx(tau * math.log(50), abs=2e-4)
    assert metrics["steady_state_force_error_N"] == pytest.approx(0.0, abs=1e-9)


def test_the_voltage_kick_is_found_at_a_step_from_a_non_zero_reference():
    t = np.arange(0.0, 0.1, 1e-3)
    ref = np.where(t >= 0.02, 40.0, 10.0)
    u = np.full_like(t, 2.0)
    u[20] = 5.0  # a one-sample spike of 3 V when the reference steps from 10 to 40 N
    assert voltage_kick(t, u, ref) == pytest.approx(3.0)
    assert voltage_kick(t, np.full_like(t, 2.0), ref) == pytest.approx(0.0)


def test_control_energy_of_a_constant_voltage():
    t = np.linspace(0.0, 3.0, 301)
    assert control_energy(t, np.full_like(t, 2.0)) == pytest.approx(12.0)


def test_total_variation_and_reversals_of_a_sine_and_of_tiny_wiggles():
    t = np.arange(0.0, 2.0, 1e-3)
    u = 3.0 + np.sin(2 * np.pi * 5 * t)
    assert total_variation(u) == pytest.approx(4.0 * 10, rel=1e-3)  # 4 V per period, 10 periods
    assert reversals(u) == 20  # each of the 10 peaks and 10 troughs
    assert reversals(3.0 + 0.04 * np.sin(2 * np.pi * 50 * t)) == 0  # below the 0.1 V threshold


def test_the_voltage_kick_is_a_one_sample_spike_at_the_step_and_not_a_step_or_a_ramp():
    t = np.arange(0.0, 0.1, 1e-3)
    ref = np.where(t > 0.01, 40.0, 0.0)
    smooth = np.where(t > 0.01, 3.0, 1.0)
    spiky = smooth.copy()
    spiky[np.argmax(t > 0.01)] = 10.0
    assert voltage_kick(t, smooth, ref) == pytest.approx(0.0)
    assert voltage_kick(t, spiky, ref) == pytest.approx(7.0)
    assert voltage_kick(t, 1.0 + np.maximum(0.0, t - 0.01) * 100.0, ref) < 0.0  # a rising ramp
    assert math.isnan(voltage_kick(t, smooth, np.zeros_like(t)))


def test_recovery_is_measured_to_the_next_disturbance_and_never_recovered_is_none():
    t = np.arange(0.0, 3.0, 1e-3)
    err = np.where(t < 1.2, 0.0, 5.0 * np.exp(-(t - 1.2) / 0.1))  # recovers: |err| <= 1 after 0.1 ln 5
    assert recovery_time(t, err, 1.0, 1.2, 3.0, 1.0) == pytest.approx(0.1 * math.log(5), abs=2e-3)
    assert recovery_time(t, err, 1.0, 1.2, 1.25, 1.0) is None  # the next one starts before it recovers
    assert recovery_time(t, np.full_like(t, 3.0), 1.0, 1.2, 3.0, 1.0) is None
    assert recovery_time(t, np.zeros_like(t), 1.0, 1.2, 3.0, 1.0) == 0.0


def test_disturbance_metrics_judge_force_and_pressure_against_their_references():
    t = np.arange(0.0, 3.0, 1e-3)
    sag = np.where((t >= 1.0) & (t < 1.7), 4.0, 0.0)  # the force stays 4 N low until 1.7 s
    series = {"time": t, "force_ref": np.full_like(t, 40.0), "force": 40.0 - sag,
              "pressure_ref": np.full_like(t, 2.0), "pressure": 2.0 - 0.01 * sag}
    one = disturbance_metrics(series, [(1.0, 1.2)])
    assert one["force_recovery_time_s"] == pytest.approx(0.5, abs=2e-3)
    assert one["pressure_recovery_time_s"] == pytest.approx(0.5, abs=2e-3)  # 0.04 bar > 0.02 bar until 1.7 s
    assert one["disturbance_peak_deviation_N"] == pytest.approx(4.0)
    two = disturbance_metrics(series, [(1.0, 1.2), (1.5, 1.54)])
    assert two["force_recovery_time_s"] is None  # still 4 N off when the burr comes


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
    assert m["voltage_total_variation_V"] == 0.0 and m["voltage_reversals_per_s"] == 0.0
    assert math.isnan(m["pressure_overshoot_pct"]) and math.isnan(m["voltage_kick_V"])


def test_step_metrics_of_a_disturbed_case_use_the_samples_before_the_disturbance():
    t = np.arange(0.0, 3.0, 1e-3)
    f = 40.0 * (1.0 - np.exp(-t / 0.1))
    f[(t > 1.5) & (t < 1.6)] += 20.0  # a burr: not an overshoot of the step
    series = {"time": t, "force_ref": np.full_like(t, 40.0), "force": f, "pressure_ref": f / 20,
              "pressure": f / 20, "voltage": f / 12}
    m = tracking_metrics(series, is_step=True, disturbances=((1.5, 1.6),))
    assert m["force_overshoot_pct"] == pytest.approx(0.0, abs=1e-3)
    assert m["disturbance_peak_deviation_N"] == pytest.approx(20.0, abs=0.01)


# --------------------------------------------------------------------------- edges (from mutation testing)
def test_reversals_count_zig_zags_beyond_the_threshold_from_the_last_extreme():
    from grindfmu.build_tools.experiments.metrics import reversals
    assert reversals([]) == 0 and reversals([3.0]) == 0
    assert reversals([0.0, 0.05, 0.0, 0.05, 0.0]) == 0  # within 0.1 V: no direction is even taken
    assert reversals([0.0, 0.2, 0.4, 0.25, 0.6, 0.3]) == 3  # turns at 0.4 (down 0.15), 0.25 and 0.6
    assert reversals([0.0, -0.2, -0.05, -0.5, 1.0]) == 3  # the first move is down: turns at -0.2, -0.05, -0.5
    assert reversals([1.0, 1.2, 1.2, 1.05]) == 1  # a plateau at the extreme does not turn it


def test_a_response_exactly_at_90_percent_has_risen_and_a_flat_one_settles_at_0():
    from grindfmu.build_tools.experiments.metrics import final_value, rise_time, settling_time
    t = np.linspace(0.0, 1.0, 11)
    assert final_value([5.0]) == 5.0 and final_value(np.arange(20.0)) == pytest.approx(18.5)  # the last 2 of 20
    assert rise_time(t, [0.0] * 10 + [1.0]) == 0.0  # 10 % and 90 % in the same sample
    assert rise_time(t, [0.0, 0.9] + [1.0] * 9) == 0.0  # 10 % and exactly 90 % of its own final value at 0.1 s
    assert settling_time(t, [1.0] * 11, [1.0] * 11) == 0.0


def test_the_chatter_metrics_run_over_the_time_after_the_skip_and_recovery_ends_at_the_next_disturbance():
    t = np.arange(0.0, 2.0005, 1e-3)
    u = 3.0 + 0.2 * np.sign(np.sin(2 * np.pi * 5.0 * t))  # 5 Hz square wave: 10 reversals per second
    series = {"time": t, "force_ref": np.full_like(t, 40.0), "force": np.full_like(t, 40.0),
              "pressure_ref": np.full_like(t, 2.0), "pressure": np.full_like(t, 2.0), "voltage": u}
    m = tracking_metrics(series, is_step=False)
    assert m["voltage_reversals_per_s"] == pytest.approx(10.0, rel=0.07)  # 15 turns over the 1.5 s after 0.5 s
    # two windows: the first one's recovery is judged up to the second one's start, not its end
    f = np.where((t >= 1.0) & (t < 1.3), 35.0, 40.0)
    d = tracking_metrics({**series, "force": f}, is_step=False, disturbances=((0.5, 0.6), (1.2, 1.4)))
    assert d["force_recovery_time_s"] is None  # the first window ends off: still out of band at 1.2 s
    assert d["disturbance_peak_deviation_N"] == 5.0


def test_a_run_with_one_sample_after_the_skip_has_no_chatter_rate():
    t = np.array([0.0, 0.25, 0.5])
    series = {"time": t, "force_ref": np.full(3, 40.0), "force": np.full(3, 39.0), "pressure_ref": np.full(3, 2.0),
              "pressure": np.full(3, 2.0), "voltage": np.array([3.0, 3.5, 3.0])}
    m = tracking_metrics(series, is_step=False)
    assert math.isnan(m["voltage_reversals_per_s"]) and m["max_abs_force_error_N"] == 1.0


def test_the_step_metrics_of_a_known_response_and_none_without_a_step():
    # 0 until 0.1 s, a ramp to 44 N at 0.2 s, back to 39.5 N at 0.3 s, held; the reference 40 N after t = 0
    t = np.round(np.arange(0.0, 2.0005, 1e-3), 12)
    f = np.interp(t, [0.0, 0.1, 0.2, 0.3, 2.0], [0.0, 0.0, 44.0, 39.5, 39.5])
    u = np.full_like(t, 2.0)
    u[6] = 6.0  # 5 ms after the step's first sample: the last sample of the kick window
    series = {"time": t, "force_ref": np.where(t > 0.0, 40.0, 0.0), "force": f, "pressure_ref": f / 20.0,
              "pressure": f / 20.0, "voltage": u}
    m = tracking_metrics(series, is_step=True)
    assert m["force_overshoot_pct"] == pytest.approx(4.5 / 39.5 * 100.0, rel=1e-9)
    assert m["pressure_overshoot_pct"] == pytest.approx(4.5 / 39.5 * 100.0, rel=1e-9)
    assert m["rise_time_s"] == pytest.approx(0.181 - 0.109, abs=1e-12)  # 3.96 N at 0.109 s, 35.64 N at 0.181 s
    assert m["settling_time_s"] == pytest.approx(0.271, abs=1e-12)  # last outside 40 +- 0.8 N: 40.805 N
    assert m["steady_state_force_error_N"] == pytest.approx(0.5, abs=1e-12)
    assert m["voltage_kick_V"] == 4.0
    flat = tracking_metrics(series, is_step=False)
    assert all(math.isnan(flat[k]) for k in ("force_overshoot_pct", "rise_time_s", "settling_time_s",
                                              "voltage_kick_V"))
    assert flat["steady_state_force_error_N"] == m["steady_state_force_error_N"]


def test_the_edges_of_each_definition_from_the_second_mutation_pass():
    from grindfmu.build_tools.experiments.metrics import final_value
    t = np.round(np.arange(0.0, 1.0, 0.1), 12)
    # final value: the last sample of a short series (10 % of 2 rounds to 0 samples: one is taken)
    assert final_value([0.0, 10.0]) == 10.0
    # a flat response has neither overshoot nor rise; one that moves on its first sample is measured from t = 0
    assert overshoot_pct(t, np.full(10, 3.0)) == 0.0 and rise_time(t, np.full(10, 3.0)) == 0.0
    assert overshoot_pct(t, [0.0, 12.0] + [10.0] * 8) == pytest.approx(20.0)
    # a small downward step (a change of -0.5): its undershoot, not the level it left
    assert overshoot_pct(t, [1.0, 0.7, 0.4] + [0.5] * 7) == pytest.approx(20.0)
    # exactly 10 % at a sample is the 10 % crossing
    assert rise_time(t, [0.0, 0.1, 0.5, 0.9] + [1.0] * 6) == pytest.approx(0.2)
    # the zig-zag filter starts from the first sample, at any level, and only beyond (not at) the threshold
    assert reversals([3.0, 2.95, 3.2, 2.95]) == 1
    assert reversals([0.0, 0.1, -0.05]) == 0


def test_the_chatter_rate_is_the_count_over_the_duration_after_the_skip_even_below_one_second():
    t = np.round(np.arange(0.0, 1.2005, 1e-3), 12)  # 0.7 s after the skip
    u = np.where((np.round(t * 1e3).astype(int) // 100) % 2 == 0, 3.0, 3.5)  # turns every 0.1 s
    series = {"time": t, "force_ref": np.full_like(t, 40.0), "force": np.full_like(t, 40.0),
              "pressure_ref": np.full_like(t, 2.0), "pressure": np.full_like(t, 2.0), "voltage": u}
    late = u[t >= 0.5]
    assert reversals(late) == 6  # at 0.6, 0.7, ..., 1.1 s (the first move, at 0.5 s, sets the direction)
    assert tracking_metrics(series, is_step=False)["voltage_reversals_per_s"] == pytest.approx(6 / 0.7, rel=1e-12)
    with pytest.raises(TypeError):
        tracking_metrics(series, False)  # is_step is always named


def test_a_disturbance_ending_one_sample_before_the_next_recovers_on_that_sample():
    t = np.round(np.arange(0.0, 2.0, 1e-3), 12)
    ok = {"time": t, "force_ref": np.full_like(t, 40.0), "force": np.full_like(t, 40.0),
          "pressure_ref": np.full_like(t, 2.0), "pressure": np.full_like(t, 2.0)}
    m = disturbance_metrics(ok, [(1.0, 1.2), (1.201, 1.3)])  # the first window's recovery has one sample, 1.2 s
    assert m["force_recovery_time_s"] == 0.0 and m["pressure_recovery_time_s"] == 0.0
