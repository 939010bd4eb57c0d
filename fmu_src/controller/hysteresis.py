r"""Hysteresis models from cylinder force to pressure: play operator, PI, RBF-PI and dRNN-PI.

The models follow Li et al. (2024), section 3.2, eqs. 4-6.
Each maps an input :math:`v` (cylinder force, N) to an output :math:`y`
(pressure, bar) in discrete time, one sample per :meth:`HysteresisModel.step`,
with the complete state available as a plain dict (for the FMU), and over a whole
signal with :meth:`HysteresisModel.evaluate` (for fitting). Only the Python
standard library is used.

The documented initial state
----------------------------
:meth:`HysteresisModel.reset` ``(v0)`` puts a model in the state it would have
after its input had rested at ``v0`` forever:

* every play operator output is ``y_i = v0``;
* the previous input is ``v0``, so the input rate is 0 at the next step;
* the dRNN hidden state is the fixed point of
  :math:`h = \tanh(W_{hx} x_0 + \alpha \odot h + \beta)` with the input at rest
  :math:`x_0 = [(v_0 - v_{off})/s_v, 0]`, solved per unit to machine precision
  (:meth:`DRNNPIModel.rest_hidden`).

A new model, or one after :meth:`HysteresisModel.restart`, is not started: its
first :meth:`~HysteresisModel.step` calls ``reset`` on that first input, so
the model never sees a jump from an arbitrary state.

Numerics
--------
The per-step updates are written element by element in a fixed order, so that a
vectorised (numpy) re-implementation that keeps that order and calls the same
:mod:`math` functions (``build_tools.identification.evaluators.evaluate``) and the C twin
(``fmu_src/controller/controller_model.c``) agree with them bit for bit:

* play: ``y = max(v - r, min(v + r, y))``;
* rate: ``(v - v_prev) / T``, and the dRNN's scaled rate ``x1 = rate / s_rate``;
* RBF: ``phi_j = exp(-(z*z))`` with ``z = (rate - kappa_j) / width``;
* dRNN: ``h_j = tanh(((w_hx[j][0]*x0 + w_hx[j][1]*x1) + alpha[j]*h_j) + beta[j])``,
  the units being independent (diagonal recurrence), so ``h`` is updated in place;
* weights: ``w_i = (sum_j W[i][j]*g_j) + c_i`` (the dRNN-PI: ``s = sum_j V[i][j]*phi_j``,
  then ``s += W[i][j]*h_j`` on, then ``+ b_g[i]``) and output
  ``(w0*v + sum_i w_i*y_i) + bias``, the sums taken left to right from 0.0.

Files
-----
:meth:`HysteresisModel.to_dict` gives ``{"model": name, <parameter>: value, ...}``
with plain lists and floats; :meth:`HysteresisModel.save` writes it as JSON
atomically and :func:`load_model` reads it back, dispatching on ``"model"``.
"""
from __future__ import annotations

import dataclasses
import json
import math
import numbers
import os
import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..interface import BAR

MODELS = ("pi", "rbf-pi", "drnn-pi")  #: model names, the ``"model"`` key of a saved model

_exp = math.exp
_tanh = math.tanh


# --------------------------------------------------------------------------- validation

def _number(name: str, value: Any, what: str = "parameter") -> float:
    """``value`` as a finite float, or ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{what} {name} must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{what} {name} = {value} is not finite")
    return value


def _positive(name: str, value: Any) -> float:
    value = _number(name, value)
    if value <= 0.0:
        raise ValueError(f"parameter {name} = {value} must be positive")
    return value


def _items(name: str, value: Any, what: str, kind: str) -> list:
    """``value`` as a list (ValueError naming ``what name`` unless it is a non-string sequence)."""
    if isinstance(value, (str, bytes, Mapping)):
        raise ValueError(f"{what} {name} must be {kind}, got {value!r}")
    try:
        return list(value)
    except TypeError:
        raise ValueError(f"{what} {name} must be {kind}, got {value!r}") from None


def _vector(name: str, value: Any, length: int | None = None, why: str = "",
            what: str = "parameter") -> tuple[float, ...]:
    """``value`` as a tuple of finite floats, of ``length`` entries if given."""
    items = _items(name, value, what, "a list of numbers")
    if length is not None and len(items) != length:
        raise ValueError(f"{what} {name} has {len(items)} entries, expected {length}"
                         + (f" ({why})" if why else ""))
    return tuple(_number(f"{name}[{i}]", x, what) for i, x in enumerate(items))


def _matrix(name: str, value: Any, rows: int, cols: int | None, rows_why: str,
            cols_why: str) -> tuple[tuple[float, ...], ...]:
    """``value`` as ``rows`` tuples of ``cols`` finite floats each."""
    items = _items(name, value, "parameter", "a list of lists of numbers")
    if len(items) != rows:
        raise ValueError(f"parameter {name} has {len(items)} rows, expected {rows} ({rows_why})")
    return tuple(_vector(f"{name}[{i}]", row, cols, cols_why) for i, row in enumerate(items))


def _thresholds(value: Any) -> tuple[float, ...]:
    r = _vector("thresholds", value)
    for i, ri in enumerate(r):
        if ri < 0.0:
            raise ValueError(f"parameter thresholds[{i}] = {ri} must be >= 0")
    return r


def _plain(value: Any) -> Any:
    """Tuples (also nested) as lists, for JSON."""
    if isinstance(value, tuple):
        return [_plain(x) for x in value]
    return value


# --------------------------------------------------------------------------- play operator

def play(v: float, y_prev: float, r: float) -> float:
    r"""One sample of the play (backlash) operator.

    .. math:: y_k = \max\left(v_k - r,\ \min(v_k + r,\ y_{k-1})\right)

    Parameters
    ----------
    v : float
        Input at this sample [N].
    y_prev : float
        Operator output at the previous sample [N].
    r : float
        Threshold, half the width of the dead band, ``r >= 0`` [N].

    Returns
    -------
    float
        Operator output, always in ``[v - r, v + r]`` [N].
    """
    hi = v + r
    y = hi if y_prev > hi else y_prev
    lo = v - r
    return lo if y < lo else y


class _Sampled:
    """Shared sample-by-sample driving: restart and evaluate over a signal."""

    started: bool

    def reset(self, v0: float) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def step(self, v: float) -> float:  # pragma: no cover - overridden
        raise NotImplementedError

    def restart(self) -> None:
        """Forget the history: the next :meth:`step` calls :meth:`reset` on its input."""
        self.started = False

    def evaluate(self, signal: Sequence[float]) -> list[float]:
        """The output over a whole signal, from the documented initial state.

        Calls ``reset(signal[0])`` and then :meth:`step` on every sample, so the
        model is left in its state after the last sample.

        Parameters
        ----------
        signal : sequence of float
            Input samples at the model's period [N].

        Returns
        -------
        list of float
            One output per input sample (empty for an empty signal).
        """
        values = [float(v) for v in signal]
        if not values:
            return []
        self.reset(values[0])
        step = self.step
        return [step(v) for v in values]


def _state_item(state: Mapping, key: str) -> Any:
    if not isinstance(state, Mapping):
        raise ValueError(f"a hysteresis state must be a dict, got {type(state).__name__}")
    try:
        return state[key]
    except KeyError:
        raise ValueError(f"hysteresis state: missing key {key!r}") from None


# --------------------------------------------------------------------------- models

class HysteresisModel(_Sampled):
    """Common interface of the Prandtl-Ishlinskii models.

    Subclasses are dataclasses whose fields are the parameters, with a bank of
    play operators of thresholds ``thresholds`` [N]. State: the play outputs
    ``y`` [N], the previous input ``v_prev`` [N] and the ``started`` flag (the
    dRNN-PI adds its hidden state ``h``).

    The parameters are validated and stored as tuples of floats on construction;
    to change them, build a new model (for instance with :meth:`from_dict`).
    """

    name = "model"
    thresholds: tuple[float, ...]
    #: the field of the rate-independent operator weights, the "PI weights"
    pi_field = "weights"

    # ------------------------------------------------------------------ the linear output layer
    def linear_weights(self) -> list[float]:
        """``[w0, w_1 ... w_n, bias]``: the weights the output is linear in whatever the state
        (the PI weights are :attr:`pi_field`) [bar/N, bar/N ..., bar].

        Their regressor after a :meth:`step` on ``v`` is ``[v, y_1 ... y_n, 1]`` (the input and the
        play outputs, :attr:`v_prev` and :attr:`y`); :class:`~fmu_src.controller.adaptation.Adaptation`
        moves them online.
        """
        return [self.w0, *getattr(self, self.pi_field), self.bias]

    def set_linear_weights(self, weights: Sequence[float]) -> None:
        """Set ``[w0, w_1 ... w_n, bias]`` (as :meth:`linear_weights` gives them), unchecked."""
        self.w0 = weights[0]
        setattr(self, self.pi_field, tuple(weights[1:-1]))
        self.bias = weights[-1]

    def _init_state(self) -> None:
        self.y = [0.0] * len(self.thresholds)
        self.v_prev = 0.0
        self.started = False

    def reset(self, v0: float) -> None:
        """Put the model in the documented initial state: input at rest at ``v0`` [N] forever."""
        v0 = _number("v0", v0, "input")
        y = self.y
        for i in range(len(y)):
            y[i] = v0
        self.v_prev = v0
        self.started = True

    def rest_at(self, v0: float, y0: float) -> float:
        r"""Rest at input ``v0`` [N] with the play memory whose output is nearest ``y0`` [bar].

        The memory is one of the family the input leaves behind when it comes to rest at
        ``v0`` from a last reversal at :math:`v_0 + d`: :math:`y_i = v_0 + \mathrm{clamp}(d,
        -r_i, r_i)` (``d = 0`` is :meth:`reset`; ``d > 0`` the descending branch, ``d < 0``
        the ascending one). The output at rest is piecewise linear in ``d``, with corners at
        the thresholds; the chosen ``d`` is the one of least :math:`|d|` whose output is
        ``y0``, found on the corners on each side of 0 in turn (the descending side first),
        or, if no ``d`` gives ``y0``, the corner whose output is nearest it (the least
        :math:`|d|` of those). The rate is 0, and the dRNN's hidden state is at rest.

        Returns
        -------
        float
            The chosen ``d`` [N].
        """
        self.reset(v0)
        v0 = self.v_prev
        rest = self.get_state()
        target = _number("y0", y0, "input")

        def output(d: float) -> float:
            self.set_state(rest)
            y = self.y
            for i, r in enumerate(self.thresholds):
                y[i] = v0 + (r if d > r else -r if d < -r else d)
            return self.step(v0)

        at_zero = output(0.0)
        crossing, closest, closest_miss = None, 0.0, abs(at_zero - target)
        for side in (1.0, -1.0):
            d0, y_0, r0 = 0.0, at_zero, 0.0
            while closest_miss > 0.0:  # walk the corners of this side outward
                r1 = -1.0  # the next larger threshold
                for r in self.thresholds:
                    if r > r0 and (r1 < 0.0 or r < r1):
                        r1 = r
                if r1 < 0.0:
                    break
                d1 = side * r1
                y_1 = output(d1)
                if (y_0 - target) * (y_1 - target) <= 0.0:
                    d = d0 + (target - y_0) * (d1 - d0) / (y_1 - y_0)
                    if crossing is None or abs(d) < abs(crossing):
                        crossing = d
                    break
                miss = abs(y_1 - target)
                if miss < closest_miss:
                    closest, closest_miss = d1, miss
                d0, y_0, r0 = d1, y_1, r1
        best_d = closest if crossing is None else crossing
        self.set_state(rest)
        y = self.y
        for i, r in enumerate(self.thresholds):
            y[i] = v0 + (r if best_d > r else -r if best_d < -r else best_d)
        return best_d

    def _update_plays(self, v: float) -> list[float]:
        """Advance every play operator to input ``v`` in place; returns the outputs [N]."""
        y = self.y
        for i, r in enumerate(self.thresholds):
            hi = v + r
            yi = y[i]
            if yi > hi:
                yi = hi
            lo = v - r
            if yi < lo:
                yi = lo
            y[i] = yi
        return y

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict:
        """The complete internal state as a plain, JSON-serializable dict."""
        return {"y": list(self.y), "v_prev": self.v_prev, "started": self.started}

    def set_state(self, state: Mapping) -> None:
        """Restore a state exported by :meth:`get_state`.

        Raises
        ------
        ValueError
            If a key is missing or ill-shaped; the message names it.
        """
        self._set_state(self._check_state(state))

    def _check_state(self, state: Mapping) -> dict:
        return {"y": _vector("y", _state_item(state, "y"), len(self.thresholds),
                             "one per threshold", "state key"),
                "v_prev": _number("v_prev", _state_item(state, "v_prev"), "state key"),
                "started": bool(_state_item(state, "started"))}

    def _set_state(self, checked: dict) -> None:
        self.y[:] = checked["y"]
        self.v_prev = checked["v_prev"]
        self.started = checked["started"]

    # ------------------------------------------------------------------ files
    def to_dict(self) -> dict:
        """The parameters as a plain dict, ``{"model": name, <parameter>: value, ...}``."""
        out: dict[str, Any] = {"model": self.name}
        for f in dataclasses.fields(self):  # type: ignore[arg-type]
            out[f.name] = _plain(getattr(self, f.name))
        return out

    @classmethod
    def from_dict(cls, d: Mapping):
        """The model described by a dict from :meth:`to_dict`.

        Every parameter must be present; a ``"model"`` key, if present, must name
        this class's model. Other keys are ignored (a fitter may store metadata).

        Raises
        ------
        ValueError
            On a missing or ill-shaped key; the message names it.
        """
        if not isinstance(d, Mapping):
            raise ValueError(f"hysteresis model must be a dict, got {type(d).__name__}")
        if "model" in d and d["model"] != cls.name:
            raise ValueError(f"key 'model' is {d['model']!r}, but {cls.__name__} reads {cls.name!r}")
        names = [f.name for f in dataclasses.fields(cls)]  # type: ignore[arg-type]
        missing = [n for n in names if n not in d]
        if missing:
            raise ValueError(f"hysteresis model {cls.name!r}: missing key "
                             + ", ".join(repr(n) for n in missing))
        try:
            return cls(**{n: d[n] for n in names})
        except ValueError as exc:
            raise ValueError(f"hysteresis model {cls.name!r}: {exc}") from None

    def save(self, path: str | os.PathLike) -> None:
        """Write :meth:`to_dict` as JSON to ``path`` atomically.

        The text goes to a temporary file in the same folder, which then replaces
        ``path`` (``os.replace``), so a reader never sees a partial file.
        """
        path = os.fspath(path)
        folder = os.path.dirname(os.path.abspath(path))
        text = json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n"
        fd, tmp = tempfile.mkstemp(dir=folder, prefix="." + os.path.basename(path) + ".", suffix=".tmp")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as fh:
                fh.write(text)
                fh.flush()
                os.fsync(fh.fileno())
            os.chmod(tmp, 0o644)
            os.replace(tmp, path)
        except BaseException:
            try:
                os.unlink(tmp)
            except OSError:
                pass
            raise


@dataclass
class PIModel(HysteresisModel):
    r"""Rate-independent Prandtl-Ishlinskii model (paper eq. 4 plus a linear term).

    .. math::

        y_{i,k} &= \max\left(v_k - r_i,\ \min(v_k + r_i,\ y_{i,k-1})\right) \\
        H(v)_k &= w_0 v_k + \sum_{i=1}^{n} w_i\, y_{i,k} + b

    With no operators it is the static line :math:`w_0 v + b`
    (see :func:`static_inverse`).

    Parameters
    ----------
    w0 : float
        Linear gain [bar/N].
    weights : list of float
        Operator weights :math:`w_i`, one per threshold [bar/N].
    thresholds : list of float
        Operator thresholds :math:`r_i \ge 0` [N].
    bias : float
        Output offset :math:`b` [bar].
    """

    name = "pi"

    w0: float
    weights: Sequence[float]
    thresholds: Sequence[float]
    bias: float = 0.0

    def __post_init__(self) -> None:
        self.w0 = _number("w0", self.w0)
        self.thresholds = _thresholds(self.thresholds)
        n = len(self.thresholds)
        self.weights = _vector("weights", self.weights, n, f"one per threshold; thresholds has {n}")
        self.bias = _number("bias", self.bias)
        self._init_state()

    def step(self, v: float) -> float:
        """One sample: input force ``v`` [N] -> pressure [bar]."""
        v = float(v)
        if not self.started:
            self.reset(v)
        self.v_prev = v
        y = self._update_plays(v)
        acc = 0.0
        for i, w in enumerate(self.weights):
            acc += w * y[i]
        return self.w0 * v + acc + self.bias



def _rbf(phi: list, centers: Sequence[float], width: float, rate: float) -> list:
    """``phi[j] = exp(-((rate - centers[j]) / width)^2)``, in place; returns ``phi``."""
    for j, kappa in enumerate(centers):
        z = (rate - kappa) / width
        phi[j] = _exp(-(z * z))
    return phi

@dataclass
class RBFPIModel(HysteresisModel):
    r"""Rate-dependent PI model whose weights are Gaussian RBFs of the input rate (paper refs 31-32).

    .. math::

        \dot v_k &= (v_k - v_{k-1})/T \\
        \varphi_j(\dot v_k) &= \exp\left(-\left((\dot v_k - \kappa_j)/\sigma\right)^2\right) \\
        w_i(k) &= \sum_{j=1}^{J} W_{ij}\,\varphi_j(\dot v_k) + c_i \\
        y_k &= w_0 v_k + \sum_{i=1}^{n} w_i(k)\, y_{i,k} + b

    with the play outputs :math:`y_{i,k}` of :class:`PIModel`. With ``W = 0`` it is
    the PI model with weights ``c``.

    Parameters
    ----------
    w0 : float
        Linear gain [bar/N].
    thresholds : list of float
        Operator thresholds :math:`r_i \ge 0` [N].
    centers : list of float
        RBF centres :math:`\kappa_j` [N/s].
    width : float
        RBF width :math:`\sigma > 0` [N/s].
    W : list of list of float
        ``n`` rows of ``J`` RBF-to-weight gains :math:`W_{ij}` [bar/N].
    c : list of float
        Rate-independent weights :math:`c_i`, one per threshold [bar/N].
    bias : float
        Output offset :math:`b` [bar].
    sample_period : float
        Sample period :math:`T > 0` [s].
    """

    name = "rbf-pi"
    pi_field = "c"

    w0: float
    thresholds: Sequence[float]
    centers: Sequence[float]
    width: float
    W: Sequence[Sequence[float]]
    c: Sequence[float]
    bias: float
    sample_period: float

    def __post_init__(self) -> None:
        self.w0 = _number("w0", self.w0)
        self.thresholds = _thresholds(self.thresholds)
        n = len(self.thresholds)
        self.centers = _vector("centers", self.centers)
        J = len(self.centers)
        self.width = _positive("width", self.width)
        self.W = _matrix("W", self.W, n, J, f"one per threshold; thresholds has {n}",
                         f"one per center; centers has {J}")
        self.c = _vector("c", self.c, n, f"one per threshold; thresholds has {n}")
        self.bias = _number("bias", self.bias)
        self.sample_period = _positive("sample_period", self.sample_period)
        self._init_state()
        self._phi = [0.0] * J

    def step(self, v: float) -> float:
        """One sample: input force ``v`` [N] -> pressure [bar]."""
        v = float(v)
        if not self.started:
            self.reset(v)
        rate = (v - self.v_prev) / self.sample_period
        self.v_prev = v
        phi = _rbf(self._phi, self.centers, self.width, rate)
        y = self._update_plays(v)
        acc = 0.0
        c = self.c
        for i, row in enumerate(self.W):
            s = 0.0
            for j, g in enumerate(row):
                s += g * phi[j]
            acc += (s + c[i]) * y[i]
        return self.w0 * v + acc + self.bias


@dataclass
class DRNNPIModel(HysteresisModel):
    r"""PI model whose weights come from a diagonal recurrent network (paper eqs. 4-6) on top of RBFs of the rate.

    .. math::

        \dot v_k &= (v_k - v_{k-1})/T,\qquad
        x_k = \left[(v_k - v_{off})/s_v,\ \ \dot v_k / s_{\dot v}\right]^T \\
        \varphi_j(\dot v_k) &= \exp\left(-\left((\dot v_k - \kappa_j)/\sigma\right)^2\right) \\
        h_k &= \tanh\left(W_{hx} x_k + \alpha \odot h_{k-1} + \beta\right) \\
        w(k) &= \underbrace{V \varphi(\dot v_k) + b_g}_{\text{RBF-PI weights}}
                + \underbrace{W h_k}_{\text{recurrent correction}} \\
        y_k &= w_0 v_k + \sum_{i=1}^{n} w_i(k)\, y_{i,k} + b

    with the play outputs :math:`y_{i,k}` of :class:`PIModel`, ``J`` RBF
    centres and ``m`` hidden units. The recurrence
    :math:`W_{hh} = \mathrm{diag}(\alpha)` is diagonal, as in the paper.

    **A superset of the RBF-PI.** The operator weights are the
    rate-dependent weights of :class:`RBFPIModel` (``V`` here is its ``W``,
    ``b_g`` its ``c``) plus the dRNN's recurrent correction :math:`W h_k`. With
    ``W = 0`` (or ``m = 0``) the model *is* that RBF-PI, output for output, bit
    for bit; with ``J = 0`` it is the paper's dRNN-PI. The dRNN adds what an
    instantaneous function of the rate cannot have: memory of the recent input
    (the paper's argument for it). :func:`build_tools.identification.fitters.fit_drnn_pi`
    starts from the fitted RBF-PI with the correction at zero.

    **Extension of the paper:** the paper feeds the dRNN the scalar input
    :math:`v_k` only (:math:`W_{hx} \in R^{m \times 1}`); here the input is the
    vector :math:`x_k` of the scaled input *and its scaled rate* :math:`\dot v_k`,
    so :math:`W_{hx} \in R^{m \times 2}`. Setting the second column of ``w_hx`` to
    zero gives the paper's model (up to the input scaling). The paper's linear
    term :math:`w_0` and offset :math:`b` are added as in the design (docs/identification.md).

    The initial state (:meth:`reset`) puts ``h`` at the fixed point of the
    recurrence with the input at rest, see :meth:`rest_hidden`. A unit with
    :math:`|\alpha_j| < 1` contracts, so its rest state is unique and attracting;
    fitted models keep :math:`|\alpha_j| < 1`.

    Parameters
    ----------
    w0, thresholds
        As :class:`RBFPIModel`: the linear gain [bar/N] and the operator thresholds [N].
    w_hx : list of list of float
        ``m`` rows ``[gain on the scaled input, gain on the scaled rate]`` [-].
    alpha : list of float
        Diagonal recurrent weights :math:`\alpha_j`, one per hidden unit [-].
    beta : list of float
        Hidden biases :math:`\beta_j`, one per hidden unit [-].
    W : list of list of float
        ``n`` rows of ``m`` hidden-to-weight gains [bar/N].
    b_g : list of float
        Rate-independent weights, one per threshold [bar/N].
    bias : float
        Output offset :math:`b` [bar].
    sample_period : float
        Sample period :math:`T > 0` [s].
    input_scale : float
        Input scale :math:`s_v > 0` [N].
    rate_scale : float
        Rate scale :math:`s_{\dot v} > 0` [N/s].
    input_offset : float
        Input offset :math:`v_{off}` [N].
    centers : list of float
        RBF centres :math:`\kappa_j` [N/s]; empty (the default, and files
        written before the RBF part existed) for none.
    width : float
        RBF width :math:`\sigma > 0` [N/s].
    V : list of list of float, optional
        ``n`` rows of ``J`` RBF-to-weight gains [bar/N]; omitted = no centres.
    """

    name = "drnn-pi"
    pi_field = "b_g"

    w0: float
    thresholds: Sequence[float]
    w_hx: Sequence[Sequence[float]]
    alpha: Sequence[float]
    beta: Sequence[float]
    W: Sequence[Sequence[float]]
    b_g: Sequence[float]
    bias: float
    sample_period: float
    input_scale: float = 1.0
    rate_scale: float = 1.0
    input_offset: float = 0.0
    centers: Sequence[float] = ()
    width: float = 1.0
    V: Sequence[Sequence[float]] | None = None

    def __post_init__(self) -> None:
        self.w0 = _number("w0", self.w0)
        self.thresholds = _thresholds(self.thresholds)
        n = len(self.thresholds)
        if isinstance(self.w_hx, (str, bytes, Mapping)):
            raise ValueError(f"parameter w_hx must be a list of lists of numbers, got {self.w_hx!r}")
        try:
            m = len(self.w_hx)
        except TypeError:
            raise ValueError(f"parameter w_hx must be a list of lists of numbers, got {self.w_hx!r}") from None
        self.w_hx = _matrix("w_hx", self.w_hx, m, 2, "one per hidden unit",
                            "[input gain, rate gain]")
        self.alpha = _vector("alpha", self.alpha, m, f"one per hidden unit; w_hx has {m} rows")
        self.beta = _vector("beta", self.beta, m, f"one per hidden unit; w_hx has {m} rows")
        self.W = _matrix("W", self.W, n, m, f"one per threshold; thresholds has {n}",
                         f"one per hidden unit; w_hx has {m} rows")
        self.b_g = _vector("b_g", self.b_g, n, f"one per threshold; thresholds has {n}")
        self.bias = _number("bias", self.bias)
        self.sample_period = _positive("sample_period", self.sample_period)
        self.input_scale = _positive("input_scale", self.input_scale)
        self.rate_scale = _positive("rate_scale", self.rate_scale)
        self.input_offset = _number("input_offset", self.input_offset)
        self.centers = _vector("centers", self.centers)
        J = len(self.centers)
        self.width = _positive("width", self.width)
        if self.V is None:
            if J:
                raise ValueError(f"parameter V is missing; it needs {n} rows of {J} (one per center)")
            self.V = [[] for _ in range(n)]
        self.V = _matrix("V", self.V, n, J, f"one per threshold; thresholds has {n}",
                         f"one per center; centers has {J}")
        self._init_state()
        self.h = [0.0] * m
        self._phi = [0.0] * J
        self._units = tuple(zip([row[0] for row in self.w_hx], [row[1] for row in self.w_hx],
                                self.alpha, self.beta))

    def rest_hidden(self, v0: float) -> list[float]:
        r"""Hidden state after the input rested at ``v0`` forever.

        For each unit the fixed point :math:`h_j = \tanh(a_j + \alpha_j h_j + \beta_j)`,
        :math:`a_j = w_{hx,j0} (v_0 - v_{off})/s_v` (the rate is 0), solved to
        machine precision by Newton's method safeguarded by bisection. The root is
        the one between 0 and :math:`\tanh(a_j + \beta_j)`'s sign: it is the
        unique fixed point when :math:`\alpha_j < 1`, and for
        :math:`\alpha_j \ge 1` the stable one the recurrence reaches from
        :math:`h = 0` (it is 0 when :math:`a_j + \beta_j = 0`). A batch
        re-implementation should call this method for its initial state.

        Parameters
        ----------
        v0 : float
            Input at rest [N].

        Returns
        -------
        list of float
            The ``m`` hidden activations [-].
        """
        x0 = (float(v0) - self.input_offset) / self.input_scale
        return [_rest_unit(g0 * x0 + g1 * 0.0, a, b) for g0, g1, a, b in self._units]

    def reset(self, v0: float) -> None:
        """Put the model in the documented initial state: input at rest at ``v0`` [N] forever."""
        super().reset(v0)
        self.h[:] = self.rest_hidden(self.v_prev)

    def step(self, v: float) -> float:
        """One sample: input force ``v`` [N] -> pressure [bar]."""
        v = float(v)
        if not self.started:
            self.reset(v)
        rate = (v - self.v_prev) / self.sample_period
        x0 = (v - self.input_offset) / self.input_scale
        x1 = rate / self.rate_scale
        self.v_prev = v
        phi = _rbf(self._phi, self.centers, self.width, rate)
        h = self.h
        for j, (g0, g1, a, b) in enumerate(self._units):
            h[j] = _tanh(g0 * x0 + g1 * x1 + a * h[j] + b)
        y = self._update_plays(v)
        acc = 0.0
        b_g = self.b_g
        V = self.V
        for i, row in enumerate(self.W):
            s = 0.0
            for j, g in enumerate(V[i]):
                s += g * phi[j]
            for j, g in enumerate(row):
                s += g * h[j]
            acc += (s + b_g[i]) * y[i]
        return self.w0 * v + acc + self.bias

    def get_state(self) -> dict:
        state = super().get_state()
        state["h"] = list(self.h)
        return state

    def _check_state(self, state: Mapping) -> dict:
        checked = super()._check_state(state)
        checked["h"] = _vector("h", _state_item(state, "h"), len(self.h), "one per hidden unit",
                               "state key")
        return checked

    def _set_state(self, checked: dict) -> None:
        super()._set_state(checked)
        self.h[:] = checked["h"]


def _rest_unit(a: float, alpha: float, beta: float) -> float:
    """Root of ``g(h) = h - tanh(a + alpha*h + beta)`` between 0 and the sign of ``tanh(a + beta)``.

    In that bracket ``g`` is increasing (``alpha < 1``) or convex (``alpha >= 0``)
    with ``g(0) < 0 < g(+-1)``, so the root is unique there.
    """
    t0 = _tanh(a + 0.0 + beta)
    if t0 == 0.0:
        return 0.0
    lo, hi = (0.0, 1.0) if t0 > 0.0 else (-1.0, 0.0)
    h = t0
    for _ in range(200):
        t = _tanh(a + alpha * h + beta)
        g = h - t
        if g == 0.0:
            return h
        if g < 0.0:
            lo = h
        else:
            hi = h
        dg = 1.0 - alpha * (1.0 - t * t)
        h_new = h - g / dg if dg > 0.0 else lo
        if not lo < h_new < hi:
            h_new = 0.5 * (lo + hi)
        if h_new == h or abs(h_new - h) <= 1e-17 + 2.2e-16 * abs(h):
            return h_new
        h = h_new
    return h


_CLASSES = {cls.name: cls for cls in (PIModel, RBFPIModel, DRNNPIModel)}


def json_kind(value: Any) -> str:
    """What a decoded JSON value is, as JSON names it (``an array``, ``a number``, ...)."""
    kinds = ((bool, "true or false"), (list, "an array"), (str, "a string"), ((int, float), "a number"))
    return next((name for kind, name in kinds if isinstance(value, kind)), "null" if value is None else
                type(value).__name__)


def load_model(path_or_dict: str | os.PathLike | Mapping) -> HysteresisModel:
    """The model saved in a JSON file, or described by a dict from ``to_dict``.

    Parameters
    ----------
    path_or_dict : path or dict
        A file written by :meth:`HysteresisModel.save`, or its content.

    Returns
    -------
    PIModel, RBFPIModel or DRNNPIModel
        The model its ``"model"`` key names, in the documented initial state (not started).

    Raises
    ------
    ValueError
        On an unknown model, a missing or ill-shaped key (the message names it),
        or a file that is not JSON.
    """
    if isinstance(path_or_dict, Mapping):
        d = path_or_dict
    elif not isinstance(path_or_dict, (str, os.PathLike)):
        raise ValueError(f"hysteresis model must be a JSON object, got {json_kind(path_or_dict)}")
    else:
        path = os.fspath(path_or_dict)
        with open(path, encoding="utf-8") as fh:
            try:
                d = json.load(fh)
            except ValueError as exc:
                raise ValueError(f"hysteresis model file {path}: not valid JSON ({exc})") from None
    if not isinstance(d, Mapping):
        raise ValueError(f"hysteresis model must be a JSON object, got {json_kind(d)}")
    if "model" not in d:
        raise ValueError("hysteresis model: missing key 'model' (one of " + ", ".join(MODELS) + ")")
    name = d["model"]
    cls = _CLASSES.get(name) if isinstance(name, str) else None
    if cls is None:
        raise ValueError(f"unknown hysteresis model {name!r} in key 'model'; choose one of "
                         + ", ".join(MODELS))
    return cls.from_dict(d)


def static_inverse(area_m2: float, preload_N: float) -> PIModel:
    r"""The static cylinder line as a PI model without operators.

    Inverts the static force balance :math:`F = p A \cdot 10^5 - F_0`:

    .. math:: p = \frac{F + F_0}{A \cdot 10^5}

    Parameters
    ----------
    area_m2 : float
        Piston area :math:`A > 0` [m2].
    preload_N : float
        Rod-side preload :math:`F_0` [N].

    Returns
    -------
    PIModel
        ``PIModel(w0=1/(A*1e5), weights=[], thresholds=[], bias=F_0/(A*1e5))``, force [N] -> pressure [bar].
    """
    area = _positive("area_m2", area_m2)
    preload = _number("preload_N", preload_N)
    return PIModel(w0=1.0 / (area * BAR), weights=[], thresholds=[], bias=preload / (area * BAR))
