"""Behaviour of the hysteresis models: play operator, PI, RBF-PI and dRNN-PI."""
from __future__ import annotations

import ast
import json
import math
import os
import random
import sys

import pytest

from grindfmu.fmu_src.controller import hysteresis
from grindfmu.fmu_src.controller.hysteresis import (
    DRNNPIModel,
    PIModel,
    RBFPIModel,
    load_model,
    play,
    static_inverse,
)

T = 0.001  # s


def force_signal(n: int = 700, seed: int = 1) -> list[float]:
    """A force signal [N] at 1 kHz with several rates and reversals, plus noise."""
    rng = random.Random(seed)
    out = []
    for k in range(n):
        t = k * T
        f = 50.0 + 40.0 * math.sin(2 * math.pi * 3.0 * t) + 15.0 * math.sin(2 * math.pi * 11.0 * t)
        out.append(f + rng.uniform(-2.0, 2.0))
    return out


def make_pi() -> PIModel:
    return PIModel(w0=0.01, weights=[0.02, 0.015, 0.01, 0.005], thresholds=[0.0, 5.0, 10.0, 20.0],
                   bias=0.3)


def make_rbf(W=None) -> RBFPIModel:
    rng = random.Random(2)
    W = W if W is not None else [[rng.uniform(-0.01, 0.01) for _ in range(3)] for _ in range(4)]
    return RBFPIModel(w0=0.01, thresholds=[0.0, 5.0, 10.0, 20.0], centers=[-20000.0, 0.0, 20000.0],
                      width=15000.0, W=W, c=[0.02, 0.015, 0.01, 0.005], bias=0.3, sample_period=T)


def make_drnn(W=None) -> DRNNPIModel:
    rng = random.Random(3)
    W = W if W is not None else [[rng.uniform(-0.01, 0.01) for _ in range(3)] for _ in range(4)]
    return DRNNPIModel(w0=0.01, thresholds=[0.0, 5.0, 10.0, 20.0],
                       w_hx=[[0.8, 0.6], [-0.5, 1.2], [0.3, -0.9]], alpha=[0.9, 0.5, -0.3],
                       beta=[0.1, -0.2, 0.05], W=W, b_g=[0.02, 0.015, 0.01, 0.005], bias=0.3,
                       sample_period=T, input_scale=50.0, rate_scale=20000.0, input_offset=50.0)


MODELS = {"pi": make_pi, "rbf-pi": make_rbf, "drnn-pi": make_drnn}


# --------------------------------------------------------------------------- play operator

def backlash_of_triangle(r: float, top: float, dv: float = 0.25) -> tuple[list[float], list[float]]:
    """A triangle 0 -> top -> 0 and the backlash of threshold r in closed form, starting at rest at 0.

    Rising from rest at 0 the output holds 0 until v = r, then follows v - r to top - r; after the
    reversal it holds top - r until v = top - 2r, then follows v + r.
    """
    n = int(round(top / dv))
    v = [k * dv for k in range(n + 1)] + [top - k * dv for k in range(1, n + 1)]
    y = [max(0.0, x - r) for x in v[:n + 1]] + [min(top - r, x + r) for x in v[n + 1:]]
    return v, y


def played(signal, r: float) -> list[float]:
    """``play`` over a signal, starting at rest at its first value."""
    y, out = signal[0], []
    for v in signal:
        y = play(v, y, r)
        out.append(y)
    return out


@pytest.mark.parametrize("r", [0.0, 1.0, 2.5])
def test_play_is_the_closed_form_backlash_of_a_triangle(r):
    v, expected = backlash_of_triangle(r, 10.0)
    assert played(v, r) == pytest.approx(expected, abs=1e-12)


def test_play_output_stays_within_band_around_input():
    rng = random.Random(1)
    r, v, y = 3.0, 0.0, 0.0
    for _ in range(2000):
        v += rng.gauss(0.0, 2.0)
        y = play(v, y, r)
        assert v - r <= y <= v + r


def test_play_with_zero_threshold_is_identity():
    signal = force_signal()
    assert played(signal, 0.0) == signal


# --------------------------------------------------------------------------- PI

def test_one_operator_pi_with_unit_weight_is_backlash():
    v, expected = backlash_of_triangle(3.0, 20.0)
    pi = PIModel(w0=0.0, weights=[1.0], thresholds=[3.0], bias=0.0)
    assert pi.evaluate(v) == pytest.approx(expected, abs=1e-12)


def test_pi_without_operators_is_static_line():
    pi = PIModel(w0=0.5, weights=[], thresholds=[], bias=-1.25)
    signal = force_signal()
    assert pi.evaluate(signal) == pytest.approx([0.5 * v - 1.25 for v in signal], abs=1e-12)


def test_static_inverse_maps_force_to_pressure_through_area_and_preload():
    model = static_inverse(3.5e-4, 60.0)
    assert model.step(40.0) == pytest.approx((40.0 + 60.0) / 35.0, rel=1e-13)
    assert model.step(40.0) == pytest.approx(2.857142857142857, rel=1e-13)
    assert model.step(-60.0) == pytest.approx(0.0, abs=1e-13)
    assert model.thresholds == () and model.weights == ()


def test_pi_output_depends_on_input_history():
    pi = make_pi()
    rising = pi.evaluate([0.0, 25.0, 50.0])[-1]
    falling = pi.evaluate([100.0, 75.0, 50.0])[-1]
    assert falling > rising + 0.1  # hysteresis: coming down from above gives more pressure


# --------------------------------------------------------------------------- rate-dependent models

def test_rbf_pi_with_zero_W_equals_pi_with_weights_c():
    signal = force_signal()
    rbf = make_rbf(W=[[0.0] * 3 for _ in range(4)])
    pi = PIModel(w0=rbf.w0, weights=rbf.c, thresholds=rbf.thresholds, bias=rbf.bias)
    assert rbf.evaluate(signal) == pytest.approx(pi.evaluate(signal), abs=1e-12)


def test_drnn_pi_with_zero_W_equals_pi_with_weights_b_g():
    signal = force_signal()
    drnn = make_drnn(W=[[0.0] * 3 for _ in range(4)])
    pi = PIModel(w0=drnn.w0, weights=drnn.b_g, thresholds=drnn.thresholds, bias=drnn.bias)
    assert drnn.evaluate(signal) == pytest.approx(pi.evaluate(signal), abs=1e-12)


def ramp(v_end: float, rate: float) -> list[float]:
    """From rest at 0 to ``v_end`` at ``rate`` [N/s], sampled at T."""
    n = round(v_end / (rate * T))
    return [v_end * k / n for k in range(n + 1)]


@pytest.mark.parametrize("make", [make_rbf, make_drnn], ids=["rbf-pi", "drnn-pi"])
def test_same_input_reached_at_two_rates_gives_different_outputs(make):
    slow, fast = ramp(50.0, 2000.0), ramp(50.0, 20000.0)
    assert slow[-1] == fast[-1] == 50.0
    y_slow, y_fast = make().evaluate(slow)[-1], make().evaluate(fast)[-1]
    assert abs(y_slow - y_fast) > 1e-3
    # the play outputs are the same at the end of both ramps: the difference is the rate
    pi = make_pi()
    assert pi.evaluate(slow)[-1] == pytest.approx(pi.evaluate(fast)[-1], abs=1e-12)


def test_pi_output_is_rate_independent():
    slow, fast = ramp(50.0, 2000.0), ramp(50.0, 20000.0)
    assert make_pi().evaluate(slow)[-1] == pytest.approx(make_pi().evaluate(fast)[-1], abs=1e-12)


# --------------------------------------------------------------------------- initial state

@pytest.mark.parametrize("alpha", [[0.9, 0.5, -0.3], [0.999, 1.5, -0.95]])
def test_reset_puts_drnn_hidden_state_at_its_rest_fixed_point(alpha):
    d = make_drnn().to_dict()
    d["alpha"] = alpha
    drnn = DRNNPIModel.from_dict(d)
    v0 = 80.0
    drnn.reset(v0)
    x0 = (v0 - drnn.input_offset) / drnn.input_scale
    h = list(drnn.h)
    assert any(abs(hj) > 0.1 for hj in h)
    for hj, row, a, b in zip(h, drnn.w_hx, alpha, drnn.beta):
        assert hj == pytest.approx(math.tanh(row[0] * x0 + a * hj + b), abs=1e-14)
    # at rest nothing moves: the state is stationary and so is the output
    out = [drnn.step(v0) for _ in range(50)]
    assert drnn.h == pytest.approx(h, abs=1e-12)
    assert out == pytest.approx([out[0]] * 50, abs=1e-12)


@pytest.mark.parametrize("kind", MODELS)
def test_reset_sets_every_play_output_and_previous_input_to_rest_value(kind):
    model = MODELS[kind]()
    model.evaluate(force_signal())
    model.reset(42.0)
    state = model.get_state()
    assert state["y"] == [42.0] * 4
    assert state["v_prev"] == 42.0 and state["started"] is True


def rest_output(make, v0: float, d: float) -> float:
    """The output at rest at ``v0`` after a last reversal at ``v0 + d``: the input driven there slowly."""
    model = make()
    model.reset(v0 + d)
    n = 4000  # 1 mN per sample: slow, so the rate-dependent weights stay at rest
    for k in range(1, n + 1):
        model.step(v0 + d * (1.0 - k / n))
    for _ in range(200):  # rest, so that the dRNN's hidden state settles
        out = model.step(v0)
    return out


@pytest.mark.parametrize("kind", MODELS)
def test_rest_at_picks_the_play_memory_of_the_nearest_last_reversal_whose_output_is_the_one_asked(kind):
    make = MODELS[kind]
    model = make()
    v0 = 30.0
    centre = rest_output(make, v0, 0.0)
    for y0 in (centre, centre + 0.02, centre - 0.03):
        d = model.rest_at(v0, y0)
        state = model.get_state()
        assert state["v_prev"] == v0 and state["started"] is True
        assert state["y"] == [v0 + min(max(d, -r), r) for r in model.thresholds]
        assert model.step(v0) == pytest.approx(y0, abs=1e-12)  # the output at rest is the one asked
        # the nearest such reversal: no smaller |d| gives it (the output is piecewise linear in d)
        closer = [rest_output(make, v0, x * d) for x in (0.25, 0.5, 0.75)]
        assert all(abs(c - y0) > 1e-6 for c in closer) or d == 0.0
        assert rest_output(make, v0, d) == pytest.approx(y0, abs=2e-4)  # the memory the input would leave
    reachable = {rest_output(make, v0, x) for x in (-25.0, 25.0)}
    far = max(reachable) + 1.0
    d = model.rest_at(v0, far)  # beyond reach: the corner whose output is nearest
    assert abs(d) == max(model.thresholds) and model.step(v0) == pytest.approx(max(reachable), abs=1e-9)


def test_rest_at_refuses_a_non_finite_output_naming_it():
    with pytest.raises(ValueError, match="input y0 = nan is not finite"):
        make_pi().rest_at(1.0, float("nan"))


@pytest.mark.parametrize("kind", MODELS)
def test_first_step_without_reset_behaves_like_reset_on_first_value(kind):
    signal = force_signal()
    fresh = MODELS[kind]()
    assert fresh.get_state()["started"] is False
    stepped = [fresh.step(v) for v in signal]
    reset = MODELS[kind]()
    reset.reset(signal[0])
    assert stepped == [reset.step(v) for v in signal]


@pytest.mark.parametrize("kind", MODELS)
def test_restart_makes_the_next_step_start_from_rest_at_its_input(kind):
    signal = force_signal()
    model = MODELS[kind]()
    model.evaluate(signal)
    model.restart()
    after = [model.step(v) for v in signal[300:]]
    assert after == MODELS[kind]().evaluate(signal[300:])


@pytest.mark.parametrize("kind", MODELS)
def test_evaluate_equals_stepping_after_reset_on_first_sample(kind):
    signal = force_signal()
    model = MODELS[kind]()
    model.evaluate(force_signal(seed=7)[::-1])  # some unrelated history first
    batch = model.evaluate(signal)
    other = MODELS[kind]()
    other.reset(signal[0])
    assert batch == [other.step(v) for v in signal]
    assert isinstance(batch, list) and len(batch) == len(signal)
    assert model.evaluate([]) == []


# --------------------------------------------------------------------------- state and files

@pytest.mark.parametrize("kind", MODELS)
def test_state_round_trip_reproduces_outputs_bit_identically(kind):
    signal = force_signal()
    model = MODELS[kind]()
    for v in signal[:300]:
        model.step(v)
    state = json.loads(json.dumps(model.get_state()))  # plain, JSON-serializable
    first = [model.step(v) for v in signal[300:500]]
    model.evaluate(force_signal(seed=9))  # disturb the state
    model.set_state(state)
    again = [model.step(v) for v in signal[300:500]]
    assert again == first


def test_drnn_state_contains_hidden_state():
    model = make_drnn()
    model.evaluate(force_signal())
    state = model.get_state()
    assert set(state) == {"y", "v_prev", "h", "started"}
    assert state["h"] == model.h and state["h"] is not model.h


@pytest.mark.parametrize("key, value, match", [
    ("y", [0.0, 1.0], "y"),
    ("h", [0.0], "h"),
    ("v_prev", "x", "v_prev"),
])
def test_set_state_rejects_ill_shaped_state_naming_the_key(key, value, match):
    model = make_drnn()
    state = model.get_state()
    state[key] = value
    with pytest.raises(ValueError, match=match):
        model.set_state(state)
    del state[key]
    with pytest.raises(ValueError, match=f"missing key '{key}'"):
        model.set_state(state)


@pytest.mark.parametrize("kind", MODELS)
def test_to_dict_from_dict_round_trip_reproduces_outputs_exactly(kind):
    signal = force_signal()
    model = MODELS[kind]()
    d = json.loads(json.dumps(model.to_dict()))
    assert d["model"] == kind
    copy = type(model).from_dict(d)
    assert copy == model
    assert copy.evaluate(signal) == model.evaluate(signal)


@pytest.mark.parametrize("kind", MODELS)
def test_save_load_model_round_trip_reproduces_outputs_exactly(kind, tmp_path):
    signal = force_signal()
    model = MODELS[kind]()
    path = tmp_path / f"{kind}.json"
    model.save(path)
    model.save(path)  # overwriting works
    assert os.listdir(tmp_path) == [path.name]  # no temporary file left behind
    loaded = load_model(path)
    assert type(loaded) is type(model)
    assert loaded.evaluate(signal) == model.evaluate(signal)
    assert load_model(str(path)).evaluate(signal) == model.evaluate(signal)
    assert load_model(model.to_dict()) == model


def test_load_model_rejects_unknown_model_naming_it():
    with pytest.raises(ValueError, match="unknown hysteresis model 'nope'"):
        load_model({"model": "nope"})


def test_load_model_rejects_missing_model_key():
    d = make_pi().to_dict()
    del d["model"]
    with pytest.raises(ValueError, match="missing key 'model'"):
        load_model(d)


@pytest.mark.parametrize("kind, key", [("pi", "weights"), ("rbf-pi", "width"), ("drnn-pi", "alpha"),
                                       ("drnn-pi", "input_offset")])
def test_load_model_rejects_missing_parameter_naming_it(kind, key):
    d = MODELS[kind]().to_dict()
    del d[key]
    with pytest.raises(ValueError, match=f"missing key '{key}'"):
        load_model(d)


@pytest.mark.parametrize("kind, key, value", [
    ("pi", "weights", [0.1, 0.2]),
    ("rbf-pi", "W", [[0.0, 0.0]] * 4),
    ("drnn-pi", "w_hx", [[0.1], [0.2], [0.3]]),
    ("drnn-pi", "b_g", "abc"),
    ("pi", "thresholds", [0.0, 1.0, -2.0, 3.0]),
])
def test_load_model_rejects_ill_shaped_key_naming_it(kind, key, value):
    d = MODELS[kind]().to_dict()
    d[key] = value
    with pytest.raises(ValueError, match=key):
        load_model(d)


def test_load_model_rejects_a_file_that_is_not_json(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_model(path)


# --------------------------------------------------------------------------- parameter validation

@pytest.mark.parametrize("build, name", [
    (lambda: PIModel(0.01, [0.1, 0.2], [0.0, -1.0]), r"thresholds\[1\]"),
    (lambda: PIModel(0.01, [0.1], [0.0, 1.0]), "weights"),
    (lambda: PIModel(float("nan"), [], []), "w0"),
    (lambda: PIModel(0.01, [], [], bias=float("inf")), "bias"),
    (lambda: RBFPIModel(0.0, [1.0], [0.0], 0.0, [[0.0]], [0.0], 0.0, T), "width"),
    (lambda: RBFPIModel(0.0, [1.0], [0.0, 1.0], 1.0, [[0.0]], [0.0], 0.0, T), r"W\[0\]"),
    (lambda: RBFPIModel(0.0, [1.0], [0.0], 1.0, [[0.0]], [0.0], 0.0, 0.0), "sample_period"),
    (lambda: DRNNPIModel(0.0, [1.0], [[0.1, 0.2]], [0.5, 0.5], [0.0], [[0.0]], [0.0], 0.0, T), "alpha"),
    (lambda: DRNNPIModel(0.0, [1.0], [[0.1]], [0.5], [0.0], [[0.0]], [0.0], 0.0, T), r"w_hx\[0\]"),
    (lambda: DRNNPIModel(0.0, [1.0], [[0.1, 0.2]], [0.5], [0.0], [[0.0], [0.0]], [0.0], 0.0, T), "W"),
    (lambda: DRNNPIModel(0.0, [1.0], [[0.1, 0.2]], [0.5], [0.0], [[0.0]], [0.0], 0.0, T,
                         rate_scale=-1.0), "rate_scale"),
    (lambda: static_inverse(0.0, 60.0), "area_m2"),
])
def test_bad_parameters_raise_value_error_naming_the_parameter(build, name):
    with pytest.raises(ValueError, match=f"parameter {name}"):
        build()


def test_parameters_are_stored_as_validated_floats():
    model = PIModel(1, [2], [3], bias=4)
    assert model.to_dict() == {"model": "pi", "w0": 1.0, "weights": [2.0], "thresholds": [3.0],
                               "bias": 4.0}
    assert all(type(x) is float for x in model.weights + model.thresholds)


# --------------------------------------------------------------------------- portability

def test_module_imports_only_the_standard_library():
    source = open(hysteresis.__file__, encoding="utf-8").read()
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            names = [node.module]
        else:
            continue
        for name in names:
            assert name.split(".")[0] in sys.stdlib_module_names, name


def make_superset(W=None) -> DRNNPIModel:
    """The dRNN-PI on top of ``make_rbf()``: its rate weights ``V`` and constant weights, plus the correction."""
    rbf = make_rbf()
    return DRNNPIModel.from_dict({**make_drnn(W).to_dict(), "centers": rbf.centers, "width": rbf.width,
                                  "V": rbf.W, "b_g": rbf.c})


@pytest.mark.parametrize("make", [make_drnn, make_superset], ids=["drnn-pi", "drnn-pi-with-rbf-part"])
def test_numpy_reimplementation_of_the_documented_equations_agrees_within_1e_9(make):
    import numpy as np
    model = make()
    signal = force_signal(2000)
    expected = model.evaluate(signal)
    r, W, b_g = np.array(model.thresholds), np.array(model.W), np.array(model.b_g)
    V, kappa = np.array(model.V).reshape(len(r), -1), np.array(model.centers)
    whx, alpha, beta = np.array(model.w_hx), np.array(model.alpha), np.array(model.beta)
    model.reset(signal[0])
    h, y, v_prev = np.array(model.h), np.full(len(r), signal[0]), signal[0]
    out = []
    for v in signal:
        rate = (v - v_prev) / model.sample_period
        x = np.array([(v - model.input_offset) / model.input_scale, rate / model.rate_scale])
        v_prev = v
        phi = np.exp(-((rate - kappa) / model.width) ** 2)
        h = np.tanh(whx @ x + alpha * h + beta)
        y = np.maximum(v - r, np.minimum(v + r, y))
        out.append(model.w0 * v + (V @ phi + W @ h + b_g) @ y + model.bias)
    assert np.max(np.abs(np.array(out) - expected)) < 1e-9


def test_a_drnn_pi_whose_correction_is_zero_is_its_rbf_pi_bit_for_bit():
    superset = make_superset(W=[[0.0] * 3 for _ in range(4)])
    signal = force_signal(1500)
    assert superset.evaluate(signal) == make_rbf().evaluate(signal)
    assert make_superset().evaluate(signal) != make_rbf().evaluate(signal)


def test_a_drnn_pi_file_without_its_rbf_keys_is_refused_naming_them():
    partial = make_drnn().to_dict()
    for key in ("centers", "width", "V"):
        del partial[key]
    with pytest.raises(ValueError, match="missing key 'centers', 'width', 'V'"):
        load_model(partial)


@pytest.mark.parametrize("change, match", [
    ({"V": [[0.1, 0.2, 0.3]] * 3}, "V has 3 rows, expected 4"),
    ({"V": [[0.1, 0.2]] * 4}, r"V\[0\] has 2 entries, expected 3 \(one per center"),
    ({"V": None}, "V is missing; it needs 4 rows of 3"),
    ({"width": 0.0}, "width = 0.0 must be positive"),
])
def test_a_bad_rbf_part_of_a_drnn_pi_is_refused_naming_the_parameter(change, match):
    with pytest.raises(ValueError, match=match):
        DRNNPIModel.from_dict({**make_superset().to_dict(), **change})


@pytest.mark.parametrize("alpha", [-0.8, 0.0, 0.5, 0.95, 1.5, 3.0])
def test_the_drnn_rest_state_is_the_fixed_point_between_0_and_the_sign_of_tanh_a_plus_beta(alpha):
    # the hidden unit at rest: h = tanh(a + alpha h + beta), the root on the side of tanh(a + beta)
    from grindfmu.fmu_src.controller.hysteresis import _rest_unit
    for a, beta in ((0.3, 0.2), (-0.3, 0.1), (0.05, -0.4), (2.0, -0.5), (-1.5, -1.0), (0.0, 0.0), (0.7, -0.7)):
        h = _rest_unit(a, alpha, beta)
        t0 = math.tanh(a + beta)
        assert abs(h - math.tanh(a + alpha * h + beta)) <= 4e-16, (a, alpha, beta)
        assert (h == 0.0) if t0 == 0.0 else (0.0 < h * math.copysign(1.0, t0) <= 1.0), (a, alpha, beta)


def test_a_saved_model_file_is_readable_by_everyone_and_writable_by_its_owner(tmp_path):
    import stat
    path = tmp_path / "m.json"
    PIModel(w0=0.03, weights=[0.01], thresholds=[1.0], bias=1.7).save(path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o644


@pytest.mark.parametrize("content, kind", [([1, 2], "an array"), (3.5, "a number"), (None, "null")])
def test_load_model_refuses_json_that_is_not_an_object_naming_what_it_is(content, kind):
    with pytest.raises(ValueError, match=f"must be a JSON object, got {kind}"):
        load_model(content)
