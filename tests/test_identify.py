"""Identification of the hysteresis models (Experiment 1): batch evaluators, fitters, bench data."""
from __future__ import annotations

import math

import numpy as np
import pytest

from build_tools import identify
from build_tools.errors import GrindfmuError
from build_tools.identify import (DataError, IdentificationError, evaluate, fit_drnn_pi, fit_model,
                                  fit_pi, fit_rbf_pi, play_outputs, rmse)
from build_tools.recording import (COLUMNS, read_bench_csv, record, target_force,
                                   write_bench_csv)
from fmu_src.hysteresis import DRNNPIModel, PIModel, RBFPIModel

T = 1e-3  # s


def excitation(n: int = 6000, seed: int = 0) -> np.ndarray:
    """A smooth force [N] at 1 kHz: random multisine of 0.3-6 Hz, about 0-100 N, fixed seed."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    freqs = rng.uniform(0.3, 6.0, 6)
    amps = rng.uniform(5.0, 15.0, 6)
    phases = rng.uniform(0.0, 2 * np.pi, 6)
    return 50.0 + np.sum(amps[:, None] * np.sin(2 * np.pi * freqs[:, None] * t + phases[:, None]),
                         axis=0)


def make_pi() -> PIModel:
    return PIModel(w0=0.04, weights=[-0.006, -0.004, -0.002], thresholds=[2.0, 8.0, 20.0],
                   bias=1.7)


def make_rbf() -> RBFPIModel:
    return RBFPIModel(w0=0.03, thresholds=[0.0, 3.0, 12.0], centers=[-2000.0, 0.0, 2000.0],
                      width=1500.0, W=[[0.002, -0.001, 0.003], [-0.004, 0.002, 0.001],
                                       [0.001, 0.0, -0.002]],
                      c=[0.002, -0.005, -0.003], bias=1.6, sample_period=T)


def make_drnn() -> DRNNPIModel:
    return DRNNPIModel(w0=0.03, thresholds=[0.0, 3.0, 12.0],
                       w_hx=[[0.8, 1.5], [-0.6, -1.2]], alpha=[0.6, 0.3], beta=[0.1, -0.2],
                       W=[[0.003, -0.002], [-0.004, 0.001], [0.002, 0.003]],
                       b_g=[0.001, -0.004, -0.002], bias=1.6, sample_period=T,
                       input_scale=50.0, rate_scale=1500.0, input_offset=50.0)


MAKERS = {"pi": make_pi, "rbf-pi": make_rbf, "drnn-pi": make_drnn}


# --------------------------------------------------------------------------- batch evaluators

@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_numpy_evaluator_agrees_with_stdlib_model_within_1e_9_bar(kind):
    model = MAKERS[kind]()
    v = excitation(3000, seed=4)
    expected = np.array(model.evaluate(v.tolist()))
    assert np.max(np.abs(evaluate(model, v) - expected)) < 1e-9


def test_play_outputs_are_bit_identical_to_the_stdlib_operators():
    model = make_pi()
    v = excitation(2000, seed=5)
    Y = play_outputs(v, model.thresholds)
    model.reset(float(v[0]))
    for k, x in enumerate(v):
        model.step(float(x))
        assert list(Y[k]) == model.y


def test_evaluator_leaves_the_model_state_untouched():
    model = make_drnn()
    model.evaluate([10.0, 20.0, 30.0])
    state = model.get_state()
    evaluate(model, excitation(500))
    assert model.get_state() == state


def test_rmse_skips_the_first_half_second():
    model = make_pi()
    v = excitation(2000)
    p = evaluate(model, v)
    p_bad = p.copy()
    p_bad[:500] += 10.0  # a wrong start, inside the skipped 0.5 s
    assert rmse(model, v, p_bad, sample_period=T) == 0.0
    assert rmse(model, v, p_bad, sample_period=T, skip=0.0) > 1.0


# --------------------------------------------------------------------------- fitters

def test_fit_pi_recovers_known_weights_within_1e_6():
    true = make_pi()
    v = excitation(8000, seed=1)
    p = evaluate(true, v)
    res = fit_pi(v, p, thresholds=true.thresholds, sample_period=T)
    assert res.model.w0 == pytest.approx(true.w0, abs=1e-6)
    assert res.model.weights == pytest.approx(true.weights, abs=1e-6)
    assert res.model.bias == pytest.approx(true.bias, abs=1e-4)
    assert res.train_rmse < 1e-6
    assert res.kind == "pi" and res.fit_time > 0.0


def test_fit_pi_forward_sign_keeps_weights_nonnegative():
    true = make_pi()  # its operator weights are negative
    v = excitation(4000, seed=1)
    res = fit_pi(v, evaluate(true, v), thresholds=true.thresholds, sign="forward")
    assert min(res.model.weights) >= 0.0


def test_fit_rbf_pi_reproduces_a_model_of_its_own_structure_within_1e_4_bar():
    # a true model in the fitter's own structure: thresholds [0] + r, centres and width as it picks them
    v = excitation(8000, seed=2)
    probe = fit_rbf_pi(v, 0.03 * v, thresholds=[3.0, 12.0], n_centers=3, sample_period=T)
    rng = np.random.default_rng(7)
    n, J = 3, 3
    true = RBFPIModel(w0=0.03, thresholds=probe.model.thresholds, centers=probe.model.centers,
                      width=probe.model.width, W=rng.uniform(-0.003, 0.003, (n, J)).tolist(),
                      c=rng.uniform(-0.005, 0.005, n).tolist(), bias=1.6, sample_period=T)
    p = evaluate(true, v)
    res = fit_rbf_pi(v, p, thresholds=[3.0, 12.0], n_centers=3, ridge=0.0, sample_period=T)
    assert res.model.centers == true.centers and res.model.width == true.width
    assert res.train_rmse < 1e-4
    # the same model: identical predictions on a signal it was not fitted to
    v2 = excitation(3000, seed=9)
    assert np.max(np.abs(evaluate(res.model, v2) - evaluate(true, v2))) < 1e-3


def test_fit_drnn_pi_reproduces_a_model_of_its_own_structure_within_2e_3_bar():
    v = excitation(6000, seed=3)
    true = make_drnn()
    p = evaluate(true, v)
    res = fit_drnn_pi(v, p, thresholds=[3.0, 12.0], n_hidden=2, seed=0, max_nfev=60,
                      ridge=0.0, stride=1, progress=False, sample_period=T)
    scale = float(np.std(p))
    assert res.train_rmse < 2e-3 < 0.1 * scale
    assert all(abs(a) < 1.0 for a in res.model.alpha)
    v2 = excitation(3000, seed=8)
    assert rmse(res.model, v2, evaluate(true, v2), sample_period=T) < 5e-3


def test_fit_drnn_pi_is_deterministic_for_a_seed():
    v = excitation(2000, seed=3)
    p = evaluate(make_drnn(), v)
    a = fit_drnn_pi(v, p, thresholds=[3.0], n_hidden=2, seed=1, max_nfev=5, progress=False)
    b = fit_drnn_pi(v, p, thresholds=[3.0], n_hidden=2, seed=1, max_nfev=5, progress=False)
    assert a.model.to_dict() == b.model.to_dict()


def test_fitted_models_round_trip_through_their_dict_and_evaluate_exactly():
    v = excitation(3000, seed=3)
    p = evaluate(make_drnn(), v)
    for kind in identify.KINDS:
        res = fit_model(kind, v, p, n_operators=3, **({"n_hidden": 2, "max_nfev": 3,
                                                       "progress": False}
                                                      if kind == "drnn-pi" else {}))
        back = type(res.model).from_dict(res.model.to_dict())
        expected = res.model.evaluate(v[:300].tolist())
        assert back.evaluate(v[:300].tolist()) == expected
        # the fitted (offset-form) weights keep the batch evaluator exact too
        assert np.max(np.abs(evaluate(res.model, v[:300]) - expected)) < 1e-9


def test_fit_model_rejects_an_unknown_kind_naming_it():
    with pytest.raises(ValueError, match="unknown hysteresis model kind 'prandtl'"):
        fit_model("prandtl", [1.0] * 1000, [1.0] * 1000)


@pytest.mark.parametrize("force, pressure, match", [
    ([1.0] * 1000, [1.0] * 999, "force has 1000 samples but pressure has 999"),
    ([1.0] * 999 + [math.nan], [1.0] * 1000, r"force\[999\] = nan is not finite"),
    ([1.0] * 100, [1.0] * 100, "need at least 10"),
])
def test_fitters_reject_bad_signals_with_one_line_data_error(force, pressure, match):
    with pytest.raises(DataError, match=match) as info:
        fit_pi(force, pressure)
    assert "\n" not in str(info.value)


def test_errors_belong_to_the_grindfmu_hierarchy():
    assert issubclass(DataError, GrindfmuError) and issubclass(DataError, ValueError)
    assert issubclass(IdentificationError, GrindfmuError)


# --------------------------------------------------------------------------- bench

def test_bench_record_has_the_columns_at_1ms_from_rest():
    rec = record("chirp", duration=0.2)
    assert tuple(rec) == COLUMNS
    assert len(rec["time"]) == 201 and rec["time"][1] == pytest.approx(1e-3)
    # the lead-in brought the cylinder force to the signal's first value, at rest
    assert rec["cylinder_force"][0] == pytest.approx(float(target_force("chirp", [0.0])[0]), abs=8.0)
    assert all(0.0 <= u <= 10.0 for u in rec["voltage"])


def test_cylinder_force_follows_the_multisine_target_within_a_few_newtons():
    rec = record("multisine", duration=3.0)
    err = np.array(rec["cylinder_force"]) - target_force("multisine", rec["time"])
    assert np.sqrt(np.mean(err[500:] ** 2)) < 4.0


def test_training_signal_is_seeded_and_independent_of_its_length():
    t = np.arange(0, 5.0, 1e-3)
    a = target_force("train", t, seed=3)
    assert np.array_equal(a, target_force("train", t, seed=3))
    assert np.array_equal(a[:2000], target_force("train", t[:2000], seed=3))
    assert not np.array_equal(a, target_force("train", t, seed=4))
    assert -55.0 <= a.min() and a.max() <= 140.0


def test_record_rejects_an_unknown_signal_naming_it():
    with pytest.raises(ValueError, match="unknown bench signal 'sweep'"):
        record("sweep")


def test_bench_csv_round_trip(tmp_path):
    rec = record("multisine", duration=0.05)
    path = write_bench_csv(tmp_path / "bench.csv", rec)
    data = read_bench_csv(path, ["cylinder_force", "pressure"])
    assert list(data) == ["time", "cylinder_force", "pressure"]
    assert np.array_equal(data["pressure"], np.array(rec["pressure"]))


def _write(tmp_path, text):
    path = tmp_path / "bench.csv"
    path.write_text(text)
    return path


@pytest.mark.parametrize("text, match", [
    ("", "the file is empty"),
    ("time,cylinder_force,pressure\n", "no data rows below the header"),
    ("time,pressure\n0,1\n0.001,1\n", "missing column 'cylinder_force'"),
    ("time,cylinder_force,pressure\n0,1,1\n0.001,nan,1\n", r"line 3: nan in column 'cylinder_force'"),
    ("time,cylinder_force,pressure\n0,1,1\n0.001,1,inf\n", "line 3: inf in column 'pressure'"),
    ("time,cylinder_force,pressure\n0,1,1\n0.002,1,1\n0.001,1,1\n", "line 4: time 0.001 s does not increase"),
    ("time,cylinder_force,pressure\n0,1,1\n0,1,1\n", "line 3: time 0.0 s does not increase"),
    ("time,cylinder_force,pressure\n0,1,1\n0.001,abc,1\n", "'abc' in column 'cylinder_force' is not a number"),
    ("time,cylinder_force,pressure\n0,1,1\n0.001,1\n", "line 3: no value in column 'pressure'"),
])
def test_corrupt_bench_csv_raises_one_line_data_error(tmp_path, text, match):
    with pytest.raises(DataError, match=match) as info:
        read_bench_csv(_write(tmp_path, text), ["cylinder_force", "pressure"])
    assert "\n" not in str(info.value)


def test_missing_bench_csv_raises_data_error_naming_the_file(tmp_path):
    with pytest.raises(DataError, match=r"nowhere\.csv: no such file"):
        read_bench_csv(tmp_path / "nowhere.csv", ["pressure"])


# --------------------------------------------------------------------------- options

def test_default_thresholds_crowd_towards_zero_and_keep_the_span():
    v = np.array([0.0, 100.0])
    assert identify.default_thresholds(v, 4, span=0.5, power=1.0) == pytest.approx([12.5, 25, 37.5, 50])
    r = identify.default_thresholds(v, 4, span=0.5)  # power 2 by default
    assert r == pytest.approx([50 / 16, 50 / 4, 50 * 9 / 16, 50])
    with pytest.raises(ValueError, match="power"):
        identify.default_thresholds(v, 4, power=0.0)


def test_rate_weights_favour_slow_passages_and_have_mean_one():
    t = np.arange(4000) * T
    v = np.where(t < 2.0, 5.0 * np.sin(2 * np.pi * 0.2 * t), 50.0 * np.sin(2 * np.pi * 5.0 * t))
    w = identify.rate_weights(v, T, 100.0)
    assert np.mean(w) == pytest.approx(1.0)
    assert w[:1800].min() > 3.0 * w[2200:].max()
    assert np.array_equal(identify.rate_weights(v, T, None), np.ones(len(v)))


@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_weighted_fits_run_and_equal_weights_change_nothing_much(kind):
    v = excitation(3000, seed=3)
    p = evaluate(make_drnn(), v)
    extra = {"n_hidden": 2, "max_nfev": 3, "progress": False} if kind == "drnn-pi" else {}
    a = fit_model(kind, v, p, n_operators=3, **extra)
    b = fit_model(kind, v, p, n_operators=3, weight_rate=1e12, **extra)  # weights all ~1
    assert b.train_rmse == pytest.approx(a.train_rmse, rel=1e-3, abs=1e-9)
    c = fit_model(kind, v, p, n_operators=3, weight_rate=200.0, **extra)
    assert math.isfinite(c.train_rmse) and c.info["weight_rate"] == 200.0
