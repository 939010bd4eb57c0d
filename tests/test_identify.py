"""Identification of the hysteresis models (Experiment 1): batch evaluators, fitters, the search, bench data."""
from __future__ import annotations

import math

import numpy as np
import pytest

from grindfmu.build_tools.cosim.variants import plant_variant
from grindfmu.build_tools.errors import DataError, GrindfmuError, IdentificationError
from grindfmu.build_tools.identification.data import SKIP
from grindfmu.build_tools.identification.evaluators import evaluate, input_rate, play_outputs, rmse
from grindfmu.build_tools.identification.fitters import (
    KINDS,
    _rbf_as_drnn,
    fit_drnn_pi,
    fit_model,
    fit_pi,
    fit_rbf_pi,
)
from grindfmu.build_tools.identification.least_squares import _Ridge
from grindfmu.build_tools.identification.recording import (
    COLUMNS,
    force_range,
    range_map,
    read_bench_csv,
    record,
    target_force,
    write_bench_csv,
)
from grindfmu.build_tools.identification.scores import (
    band_rmse,
    coverage,
    local_speed,
    speed_balanced_rmse,
    speed_weights,
)
from grindfmu.build_tools.identification.search import RIDGES, candidates, search_model, search_models
from grindfmu.build_tools.identification.training_record import (
    FOLD_BLOCK,
    FOLDS,
    LEVEL_BIASES,
    RATE_GAIN,
    RATE_TIME_CONSTANTS,
    _Record,
    _Reservoir,
    default_thresholds,
)
from grindfmu.fmu_src.controller.hysteresis import DRNNPIModel, PIModel, RBFPIModel
from grindfmu.fmu_src.plant.model import LOAD_CELL
from grindfmu.fmu_src.registry import MODELS

T = 1e-3  # s


def excitation(n: int = 6000, seed: int = 0, scale: float = 1.0) -> np.ndarray:
    """A smooth force [N] at 1 kHz: random multisine of 0.3-6 Hz, about 0-100 N, fixed seed."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * T
    freqs = rng.uniform(0.3, 6.0, 6)
    amps = rng.uniform(5.0, 15.0, 6) * scale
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


def make_superset() -> DRNNPIModel:
    """A dRNN-PI with its RBF part: the RBF-PI's rate weights plus the recurrent correction."""
    rbf = make_rbf()
    return DRNNPIModel.from_dict({**make_drnn().to_dict(), "centers": rbf.centers, "width": rbf.width,
                                  "V": rbf.W})


MAKERS = {"pi": make_pi, "rbf-pi": make_rbf, "drnn-pi": make_drnn, "drnn-pi+rbf": make_superset}


@pytest.fixture(scope="module")
def bench():
    """A short training record of the design bench and the two held-out cases, as (force, pressure)."""
    def pair(rec):
        return np.array(rec["cylinder_force"]), np.array(rec["pressure"])
    return {"train": pair(record("train", seed=0, duration=12.0)), "chirp": pair(record("chirp")),
            "multisine": pair(record("multisine", duration=10.0))}


# --------------------------------------------------------------------------- batch evaluators

@pytest.mark.parametrize("kind", sorted(MAKERS))
def test_numpy_evaluator_is_bit_identical_to_the_stdlib_model(kind):
    model = MAKERS[kind]()
    v = excitation(3000, seed=4)
    assert evaluate(model, v).tolist() == model.evaluate(v.tolist())


def test_play_outputs_are_bit_identical_to_the_stdlib_operators():
    model = make_pi()
    v = excitation(2000, seed=5)
    Y = play_outputs(v, model.thresholds)
    model.reset(float(v[0]))
    for k, x in enumerate(v):
        model.step(float(x))
        assert list(Y[k]) == model.y


def test_evaluator_leaves_the_model_state_untouched():
    model = make_superset()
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


# --------------------------------------------------------------------------- fitters with fixed settings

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


def lagged_rate_plant(v: np.ndarray, tau: float = 0.03) -> np.ndarray:
    """A pressure with memory an instantaneous function of the rate lacks: the line's lag on the rate.

    p = (v + 60)/35 + (tau/35) * LPF(v'), LPF a first-order lag of time constant tau [bar].
    """
    rate = input_rate(v, T)
    a = math.exp(-T / tau)
    lag = np.empty_like(rate)
    y = 0.0
    for k, r in enumerate(rate):
        y = a * y + (1.0 - a) * r
        lag[k] = y
    return (v + 60.0) / 35.0 + tau / 35.0 * lag


def test_fit_drnn_pi_learns_the_rate_memory_an_rbf_pi_cannot_have():
    v = excitation(20000, seed=3, scale=3.0)
    p = lagged_rate_plant(v)
    rbf = fit_rbf_pi(v, p, n_operators=4, n_centers=7, sample_period=T)
    drnn = fit_drnn_pi(v, p, n_operators=4, n_centers=7, sample_period=T)
    m = len(RATE_TIME_CONSTANTS) + len(LEVEL_BIASES)
    assert drnn.settings["n_hidden"] == m == len(drnn.model.alpha)
    v2 = excitation(8000, seed=8, scale=3.0)
    held_out = {name: rmse(res.model, v2, lagged_rate_plant(v2)) for name, res in (("rbf", rbf), ("drnn", drnn))}
    assert held_out["drnn"] < 0.8 * held_out["rbf"], held_out
    # the rate units are leaky memories of the rate (input gain 0), the level units static sigmoids of the input
    rate_units = len(RATE_TIME_CONSTANTS)
    assert drnn.model.alpha[:rate_units] == pytest.approx([math.exp(-T / tau) for tau in RATE_TIME_CONSTANTS])
    assert all(row[0] == 0.0 for row in drnn.model.w_hx[:rate_units])
    assert list(drnn.model.alpha[rate_units:]) == [0.0] * len(LEVEL_BIASES)
    assert all(row[1] == 0.0 for row in drnn.model.w_hx[rate_units:])


def test_the_rate_units_hold_the_rate_and_the_level_units_the_level():
    """Against closed forms: in steady motion at a small scaled rate x1 a rate unit settles at its fixed point
    h = tanh(g x1 + alpha h), about RATE_GAIN x1; a level unit is tanh(x0 + beta) at every sample."""
    t = np.arange(4000) * T
    swing = 20.0 + 30.0 * np.sin(2 * np.pi * 2.0 * t)  # sets the rate scale: about 377 N/s at its peak
    v = np.concatenate([swing, swing[-1] + 2.0 * T * np.arange(1, 3001)])  # then 2 N/s for 3 s
    rec = _Record(v, v / 35.0, T, 0.0)
    res = _Reservoir(rec)
    H = res.hidden(v) + res.hbar
    x1 = 2.0 / res.s_r
    assert x1 < 0.01
    for j, tau in enumerate(RATE_TIME_CONSTANTS):
        a = math.exp(-T / tau)
        g = (1.0 - a) * RATE_GAIN
        h = 0.0
        for _ in range(2000):  # the fixed point of the unit in steady motion
            h = math.tanh(g * x1 + a * h)
        assert H[-1, j] == pytest.approx(h, rel=1e-9)
        assert h == pytest.approx(RATE_GAIN * x1, rel=1e-3)
    x0 = (v - res.v_off) / res.s_v
    for j, beta in enumerate(LEVEL_BIASES):
        assert H[:, len(RATE_TIME_CONSTANTS) + j] == pytest.approx(np.tanh(x0 + beta), abs=1e-15)


def test_a_drnn_pi_without_correction_is_its_rbf_pi_and_the_correction_only_adds():
    v = excitation(6000, seed=3, scale=3.0)
    p = lagged_rate_plant(v)
    rbf = fit_rbf_pi(v, p, n_operators=4, n_centers=5)
    off = fit_drnn_pi(v, p, n_operators=4, n_centers=5, ridge_hidden=None)
    on = fit_drnn_pi(v, p, n_operators=4, n_centers=5, ridge_hidden=1e-8)
    assert evaluate(off.model, v).tolist() == evaluate(rbf.model, v).tolist()
    assert len(off.model.alpha) == 0 and off.settings["n_hidden"] == 0
    # a superset fitted on the same record with a small ridge: on this plant with memory, more than a third
    # of the RBF-PI's error goes
    assert on.train_rmse < 2 / 3 * rbf.train_rmse


def test_fitted_models_round_trip_through_their_dict_and_evaluate_exactly():
    v = excitation(4000, seed=3, scale=3.0)
    p = lagged_rate_plant(v)
    for kind in KINDS:
        res = fit_model(kind, v, p, n_operators=3, **({"n_centers": 4} if kind != "pi" else {}))
        back = type(res.model).from_dict(res.model.to_dict())
        expected = res.model.evaluate(v[:300].tolist())
        assert back.evaluate(v[:300].tolist()) == expected
        assert evaluate(res.model, v[:300]).tolist() == expected  # the batch evaluator, bit for bit


def test_fit_model_rejects_an_unknown_kind_naming_it():
    with pytest.raises(ValueError, match="unknown hysteresis model kind 'prandtl'"):
        fit_model("prandtl", [1.0] * 1000, [1.0] * 1000)
    with pytest.raises(ValueError, match="unknown hysteresis model kind 'prandtl'"):
        search_model("prandtl", [1.0] * 1000, [1.0] * 1000)


@pytest.mark.parametrize("force, pressure, match", [
    ([1.0] * 1000, [1.0] * 999, "force has 1000 samples but pressure has 999"),
    ([1.0] * 999 + [math.nan], [1.0] * 1000, r"force\[999\] = nan is not finite"),
    ([1.0] * 100, [1.0] * 100, "need at least 10"),
])
def test_fitters_reject_bad_signals_with_one_line_data_error(force, pressure, match):
    with pytest.raises(DataError, match=match) as info:
        fit_pi(force, pressure)
    assert "\n" not in str(info.value)


def test_a_record_too_short_for_the_folds_is_refused_naming_the_need():
    with pytest.raises(DataError, match=f"too few for {FOLDS} validation folds of {FOLD_BLOCK:g} s blocks") as info:
        search_model("pi", excitation(1200), excitation(1200) / 35.0)
    assert "\n" not in str(info.value)
    fit_pi(excitation(1200), excitation(1200) / 35.0)  # a fit with fixed settings needs no folds


def test_errors_belong_to_the_grindfmu_hierarchy():
    assert issubclass(DataError, GrindfmuError) and issubclass(DataError, ValueError)
    assert issubclass(IdentificationError, GrindfmuError)


# --------------------------------------------------------------------------- the validation score

def test_the_speed_balanced_score_weighs_every_speed_band_alike():
    speed = np.repeat([10.0, 100.0, 1000.0], 1000)  # three bands of equal size
    error = np.repeat([0.01, 0.01, 0.1], 1000)  # the fast band's error dominates the plain RMSE
    base = speed_balanced_rmse(error, speed)
    assert base == pytest.approx((0.01 * 0.01 * 0.1) ** (1 / 3))
    worse_slow = error.copy()
    worse_slow[:1000] *= 2.0
    # doubling the slow band's error: the plain RMSE moves by 1.5 %, the score by 2**(1/3)
    assert np.sqrt(np.mean(worse_slow ** 2)) < 1.02 * np.sqrt(np.mean(error ** 2))
    assert speed_balanced_rmse(worse_slow, speed) == pytest.approx(base * 2 ** (1 / 3))
    assert band_rmse(error, speed) == pytest.approx([0.01, 0.01, 0.1])


def test_speed_weights_make_the_weighted_error_of_every_band_equal():
    speed = np.repeat([10.0, 100.0, 1000.0], 1000)
    error = np.repeat([0.01, 0.03, 0.1], 1000) * np.random.default_rng(0).choice([-1, 1], 3000)
    w = speed_weights(error, speed)
    assert np.mean(w) == pytest.approx(1.0)
    per_band = [np.mean(w[b] * error[b] ** 2) for b in (slice(0, 1000), slice(1000, 2000), slice(2000, 3000))]
    assert per_band == pytest.approx([per_band[0]] * 3)


def test_local_speed_rates_a_fast_swing_as_fast_at_its_turning_points():
    t = np.arange(4000) * T
    v = np.where(t < 2.0, 5.0 * np.sin(2 * np.pi * 0.2 * t), 50.0 * np.sin(2 * np.pi * 5.0 * t))
    s = local_speed(v, T)
    turning = 2000 + np.argmin(np.abs(np.cos(2 * np.pi * 5.0 * t[2000:3000])))  # rate 0 there
    assert s[turning] > 100.0 * s[1000]


def test_coverage_counts_what_lies_outside_the_training_range_and_speeds():
    t = np.arange(20000) * T
    train = 50.0 + 50.0 * np.sin(2 * np.pi * 1.0 * t)
    inside = coverage(train, train[5000:13000], T)  # a part of the training record itself
    assert inside == {**inside, "outside_force_range": 0.0, "faster": 0.0, "uncovered": 0.0, "warnings": []}
    slower = coverage(train, 50.0 + 50.0 * np.sin(2 * np.pi * 0.3 * t[:8000]), T)  # never this slow at any force
    assert slower["outside_force_range"] == 0.0 and slower["uncovered"] > 0.9 and len(slower["warnings"]) == 1
    shifted = coverage(train, 60.0 + 50.0 * np.sin(2 * np.pi * 1.0 * t[:7500]), T)  # 7 periods past the skip
    # above 100 N while sin > 0.8: (pi - 2 asin 0.8) / (2 pi) of the time
    assert shifted["outside_force_range"] == pytest.approx((math.pi - 2 * math.asin(0.8)) / (2 * math.pi), abs=2e-3)
    assert shifted["faster"] == 0.0 and "outside the training record's force range" in shifted["warnings"][0]
    faster = coverage(train, 50.0 + 50.0 * np.sin(2 * np.pi * 2.0 * t[:8000]), T)
    assert faster["faster"] > 0.9 and any("faster than the training record" in w for w in faster["warnings"])


# --------------------------------------------------------------------------- the search

def test_the_folds_interleave_blocks_cover_every_speed_band_and_the_features_run_as_one_file():
    v = excitation(12000, seed=1)
    rec = _Record(v, v / 35.0, T, SKIP)
    rows = rec.rows()
    assert rows[0] == 500 and rows[-1] == 11999
    assert sorted(np.concatenate(rec.folds).tolist()) == list(range(len(rows)))  # a partition of the rows
    block = round(FOLD_BLOCK / T)
    for k, f in enumerate(rec.folds):
        assert set((f // block) % FOLDS) == {k}  # block b in fold b % FOLDS
        slow, fast = np.quantile(rec.speed[rows], [1 / 3, 2 / 3])
        speeds = rec.speed[rows[f]]
        assert min(np.mean(speeds < slow), np.mean(speeds > fast)) > 0.15  # every fold holds slow and fast motion
    # the operators run over the whole record from rest at its first sample, as the model runs over it
    assert np.array_equal(rec.offsets([5.0, 20.0]), play_outputs(v, [5.0, 20.0]) - v[:, None])


def test_a_fit_without_a_fold_is_the_fit_on_the_other_rows():
    """_Ridge's leave-one-fold-out solve against an independent least squares on the rows left."""
    rng = np.random.default_rng(0)
    A = rng.normal(size=(900, 6)) * [1.0, 3.0, 0.1, 10.0, 1.0, 1.0]
    b = A @ rng.normal(size=6) + rng.normal(size=900)
    folds = [np.arange(k, 900, 3) for k in range(3)]
    ridge = _Ridge(A, b, free=[0], folds=folds)
    lam = 0.05
    for k, f in enumerate(folds):
        keep = np.setdiff1d(np.arange(900), f)
        s = np.sqrt(np.mean(A * A, axis=0))
        weights = np.full(6, math.sqrt(lam * len(keep)))
        weights[0] = 0.0
        aug = np.vstack([A[keep] / s, np.diag(weights)])  # ridge as extra rows, on the standardised columns
        expected = np.linalg.lstsq(aug, np.concatenate([b[keep], np.zeros(6)]), rcond=None)[0] / s
        assert ridge.solve(lam, without=k) == pytest.approx(expected, rel=1e-9)
    assert ridge.solve(lam, columns=4) == pytest.approx(_Ridge(A[:, :4], b, free=[0]).solve(lam), rel=1e-12)


def test_the_search_chooses_the_best_scoring_candidate_and_refits_on_the_whole_record(bench):
    v, p = bench["train"]
    fit = search_model("rbf-pi", v, p, progress=False)
    assert [c["settings"] for c in fit.search] == [{k: x for k, x in c.items() if x is not None}
                                                   for c in candidates("rbf-pi")]
    assert len(fit.search) == len(RIDGES)  # the same structure, the ridge searched
    best = min(fit.search, key=lambda c: c["validation_score_bar"])
    assert fit.settings == best["settings"] and fit.validation_score == best["validation_score_bar"]
    assert fit.n_samples == len(v) - 500  # the refit uses the whole record past the skip
    refit = fit_rbf_pi(v, p, **{k: fit.settings[k] for k in ("n_operators", "span", "threshold_power",
                                                             "n_centers", "rate_quantile", "ridge")})
    assert refit.model.to_dict() == fit.model.to_dict()  # bit for bit: the search's refit is fit_rbf_pi's
    assert fit.train_rmse == pytest.approx(rmse(fit.model, v, p), rel=1e-12)
    # a held-out sample is predicted without its own pressure: the held-out error exceeds the training error
    assert fit.validation_rmse > fit.train_rmse


def test_the_oracle_on_the_training_record_itself_is_the_least_ridge(bench):
    """Validated on its own training record, every candidate is scored where it was fitted: the least ridge fits
    it best, so that is the oracle, and the regret of the validation's choice is its error over that one's."""
    v, p = bench["train"]
    fit = search_model("rbf-pi", v, p, validate={"itself": (v, p)}, progress=False)
    regret = fit.regret["validate"]
    assert regret["oracle_settings"]["ridge"] == min(RIDGES)
    errors = [c["validate_rmse_bar"]["itself"] for c in fit.search]
    assert errors == sorted(errors)  # the in-sample error grows with the ridge
    assert regret["oracle_bar"] == min(errors) and regret["ratio"] >= 1.0
    assert regret["chosen_bar"] == pytest.approx(fit.train_rmse, rel=1e-9)  # the chosen one, refitted, is the model
    estimate = fit.regret["in_record"]
    assert len(estimate["per_fold"]) == FOLDS and min(estimate["per_fold"]) >= 1.0


def test_the_drnn_pi_is_never_worse_than_its_rbf_pi_on_validation_and_is_it_when_the_correction_is_dropped(bench):
    v, p = bench["train"]
    fits = search_models(v, p, kinds=("rbf-pi", "drnn-pi"), progress=False)
    rbf, drnn = fits["rbf-pi"], fits["drnn-pi"]
    # the dRNN-PI's candidates are the RBF-PI's, with the correction off and on: the same search
    assert [c["settings"] for c in rbf.search] == [{k: x for k, x in c["settings"].items() if k != "ridge_hidden"}
                                                   for c in drnn.search if "ridge_hidden" not in c["settings"]]
    # scored in another regression (the correction's columns beside), so equal to rounding
    assert drnn.validation_score <= rbf.validation_score * (1 + 1e-9)
    if drnn.info["correction_kept"]:
        assert len(drnn.model.alpha) > 0 and "ridge_hidden" in drnn.settings
    else:
        assert evaluate(drnn.model, v) == pytest.approx(evaluate(rbf.model, v), abs=1e-9)


def test_an_rbf_pi_as_a_drnn_pi_without_hidden_units_gives_the_same_outputs_bit_for_bit():
    rbf = make_rbf()
    as_drnn = _rbf_as_drnn(rbf)
    v = excitation(3000, seed=6)
    assert as_drnn.evaluate(v.tolist()) == rbf.evaluate(v.tolist())
    assert len(as_drnn.alpha) == 0 and as_drnn.V == rbf.W


def test_search_models_gives_each_kind_what_search_model_gives(bench):
    v, p = bench["train"]
    both = search_models(v, p, kinds=("pi", "rbf-pi"), progress=False)
    for kind in ("pi", "rbf-pi"):
        alone = search_model(kind, v, p, progress=False)
        assert both[kind].model.to_dict() == alone.model.to_dict()
        assert both[kind].settings == alone.settings and both[kind].fit_time > 0.0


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


def test_another_cylinder_gets_the_signal_scaled_to_its_own_force_range():
    small = {**plant_variant(0, properties=()), "area": 2.5e-4, "f_0": 45.0}  # a smaller bore, less preload
    (params,) = MODELS["plant"].params({**small, "contact_mode": LOAD_CELL})
    assert force_range(MODELS["plant"].params({"contact_mode": LOAD_CELL})[0]) == pytest.approx((-60.0, 150.0))
    lo, hi = force_range(params)
    assert (lo, hi) == pytest.approx((-45.0, 2.5e-4 * 1e5 * 6.0 - 45.0))
    gain, offset = range_map(params)
    rec = record("multisine", duration=3.0, plant=small)
    target = gain * target_force("multisine", rec["time"]) + offset
    err = np.array(rec["cylinder_force"]) - target
    assert np.sqrt(np.mean(err[500:] ** 2)) < 4.0 * gain
    # unscaled, the design newtons ask this cylinder for more than its valve reaches on the chirp's peaks
    raw = record("chirp", duration=4.0, plant=small, scale=False)
    assert max(raw["voltage"]) == 10.0 and max(raw["cylinder_force"]) < 0.9 * 130.0
    scaled = record("chirp", duration=4.0, plant=small)
    assert sum(u >= 10.0 for u in scaled["voltage"]) < sum(u >= 10.0 for u in raw["voltage"])


def test_training_signal_is_seeded_and_independent_of_its_length():
    t = np.arange(0, 5.0, 1e-3)
    a = target_force("train", t, seed=3)
    assert np.array_equal(a, target_force("train", t, seed=3))
    assert np.array_equal(a[:2000], target_force("train", t[:2000], seed=3))
    assert not np.array_equal(a, target_force("train", t, seed=4))
    assert -55.0 <= a.min() and a.max() <= 140.0


@pytest.mark.parametrize("seed", range(5))
def test_training_signal_moves_fast_for_a_twentieth_of_its_time_and_spans_its_range(seed):
    t = np.arange(0, 30.0, 1e-3)
    f = target_force("train", t, seed=seed)
    assert np.mean(np.abs(np.gradient(f, 1e-3)) > 1500.0) > 0.05  # fast segments are fast
    assert np.mean(np.abs(np.gradient(f, 1e-3)) < 100.0) > 0.3  # and slow ones slow
    assert f.max() - f.min() > 0.85 * (140.0 + 55.0)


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
    assert default_thresholds(v, 4, span=0.25, power=1.0) == pytest.approx([6.25, 12.5, 18.75, 25])
    r = default_thresholds(v, 4)  # span 0.35 and power 2 by default
    assert r == pytest.approx([35 / 16, 35 / 4, 35 * 9 / 16, 35])
    with pytest.raises(ValueError, match="power"):
        default_thresholds(v, 4, power=0.0)
    with pytest.raises(ValueError, match=r"span = 0.5 must be in \(0, 0.35\]"):
        default_thresholds(v, 4, span=0.5)
