"""Pressure trackers: proxy-based sliding mode control (PSMC), PID and PD.

All three share one interface: ``step(p_ref, p) -> voltage`` at a fixed period
``T``, ``reset()`` for a bumpless start from the first measurement, and
``get_state()``/``set_state()`` with plain dicts. No wall-clock time is read.

Bumpless start: on the first call after :meth:`Tracker.reset` the tracker takes
the measured pressure ``p`` and starts from the voltage that holds it,
``u0 = p / valve_gain``, with the previous error set to the current one, so the
first output has no derivative kick and no jump.
"""
from __future__ import annotations

from dataclasses import dataclass

from .parameters import param

TRACKERS = ("psmc", "pid", "pd")  #: tracker names, in the order of the FMU enumeration


@dataclass
class TrackerParams:
    """Gains and limits of the pressure trackers (SYSTEM.md section 6).

    The PSMC uses ``kp``, ``ki``, ``kd``; the PD uses ``kp`` and ``kd`` (its K_i is 0).
    The PID baseline has gains of its own, ``pid_kp = 6``, ``pid_ki = 60``,
    ``pid_kd = 0``: the faster tuning SYSTEM.md quotes for the baseline (it
    overshoots the 40 N step by about 16 % in pressure). With the PSMC's own gains
    the PID is the PSMC without its sliding-mode bound, so the comparison would
    only show the effect of saturation.
    """

    tracker: int = param(0, None, "pressure tracker", enum=TRACKERS, tunable=False)
    T: float = param(0.001, "s", "controller sample period", min=1e-6)
    F: float = param(10.0, "V", "PSMC sliding gain (bound on the proxy force)", min=1e-9, tunable=True)
    lambda_: float = param(0.03, "s", "PSMC sliding time constant", min=1e-6, tunable=True)
    kp: float = param(3.0, "V/bar", "proportional gain", min=0.0, tunable=True)
    ki: float = param(30.0, "V/(bar.s)", "integral gain", min=0.0, tunable=True)
    kd: float = param(0.02, "V.s/bar", "derivative gain", min=0.0, tunable=True)
    pid_kp: float = param(6.0, "V/bar", "PID baseline proportional gain", min=0.0, tunable=True)
    pid_ki: float = param(60.0, "V/(bar.s)", "PID baseline integral gain", min=0.0, tunable=True)
    pid_kd: float = param(0.0, "V.s/bar", "PID baseline derivative gain", min=0.0, tunable=True)
    u_min: float = param(0.0, "V", "lowest voltage the controller commands", min=0.0, max=10.0)
    u_max: float = param(10.0, "V", "highest voltage the controller commands", min=0.0, max=10.0)
    valve_gain: float = param(0.6, "bar/V", "static valve gain, for the holding voltage", min=1e-9)

    def problems(self) -> list[str]:
        """Relations between parameters that bounds alone cannot express."""
        out = []
        if self.u_min >= self.u_max:
            out.append(f"parameter u_min = {self.u_min} must be below u_max = {self.u_max}")
        if not 0 <= self.tracker < len(TRACKERS):
            out.append(f"parameter tracker = {self.tracker} is not one of "
                       + ", ".join(f"{i} ({n})" for i, n in enumerate(TRACKERS)))
        elif TRACKERS[self.tracker] == "psmc" and self.ki <= 0.0:
            out.append(f"parameter ki = {self.ki} must be positive for the PSMC (its proxy holds the voltage)")
        return out


def _clamp(value: float, lo: float, hi: float) -> float:
    return lo if value < lo else hi if value > hi else value


class Tracker:
    """Common interface of the pressure trackers."""

    name = "tracker"
    _state_fields: tuple[str, ...] = ()

    def __init__(self, params: TrackerParams | None = None):
        self.params = params if params is not None else TrackerParams()
        self.started = False
        self.voltage = 0.0
        self.reset()

    def reset(self) -> None:
        """Forget the history; the next :meth:`step` starts bumplessly."""
        self.started = False

    def holding_voltage(self, p: float) -> float:
        """Voltage that holds pressure ``p`` in steady state [V]."""
        return p / self.params.valve_gain

    def step(self, p_ref: float, p: float) -> float:
        """One controller period.

        Parameters
        ----------
        p_ref : float
            Desired pressure [bar].
        p : float
            Measured pressure [bar].

        Returns
        -------
        float
            Valve voltage in ``[u_min, u_max]`` [V].
        """
        if not self.started:
            self._start(p_ref, p)
            self.started = True
        self.voltage = self._update(p_ref, p)
        return self.voltage

    def _start(self, p_ref: float, p: float) -> None:
        raise NotImplementedError

    def _update(self, p_ref: float, p: float) -> float:
        raise NotImplementedError

    def get_state(self) -> dict:
        """The complete internal state as a plain dict."""
        state = {f: getattr(self, f) for f in self._state_fields}
        state.update(started=self.started, voltage=self.voltage)
        return state

    def set_state(self, state: dict) -> None:
        """Restore a state exported by :meth:`get_state`."""
        for f in self._state_fields + ("voltage",):
            setattr(self, f, float(state[f]))
        self.started = bool(state["started"])


class PSMC(Tracker):
    """Proxy-based sliding mode controller (Kikuuwe et al. 2010), discrete form.

    A proxy tracks the reference with the sliding mode law and the valve tracks
    the proxy with a PID on ``a``, the integral of the proxy error. Backward Euler
    and the solution of the algebraic loop ``tau = F sgn(.)`` give:

    .. math::

        \\sigma_k &= e_k + \\lambda (e_k - e_{k-1})/T \\\\
        f^*_k &= \\frac{K_d + K_p T + K_i T^2}{\\lambda + T}\\sigma_k
              + \\frac{K_p\\lambda - K_d + K_i T(2\\lambda + T)}{(\\lambda + T)T} a_{k-1}
              - \\frac{K_p\\lambda - K_d + K_i\\lambda T}{(\\lambda + T)T} a_{k-2} \\\\
        \\tau_k &= \\mathrm{clamp}(f^*_k, -F, F) \\\\
        a_k &= \\frac{(2K_d + K_p T) a_{k-1} - K_d a_{k-2} + T^2\\tau_k}{K_d + K_p T + K_i T^2}

    and the voltage is ``clamp(tau_k, u_min, u_max)``. While ``|f*| < F`` it is
    exactly the discrete PID ``K_p e + K_i sum(e) T + K_d (e_k - e_{k-1})/T``.
    The start sets ``a_{-1} = a_{-2} = u0 / K_i`` so that ``tau_0 = u0``.
    """

    name = "psmc"
    _state_fields = ("e_prev", "a1", "a2")

    def reset(self) -> None:
        super().reset()
        self.e_prev = self.a1 = self.a2 = 0.0

    def _start(self, p_ref: float, p: float) -> None:
        self.e_prev = p_ref - p
        self.a1 = self.a2 = self.holding_voltage(p) / self.params.ki

    @property
    def proxy_error(self) -> float:
        """Proxy error e_p = p_ref - p_proxy = e - da/dt after the last step [bar].

        In the sliding phase it decays as :math:`e_{p,k} = \\lambda/(\\lambda+T)\\,e_{p,k-1}`,
        the discrete form of :math:`e_p + \\lambda\\dot e_p = 0`.
        """
        return self.e_prev - (self.a1 - self.a2) / self.params.T

    def _update(self, p_ref: float, p: float) -> float:
        P = self.params
        T, lam, kp, ki, kd = P.T, P.lambda_, P.kp, P.ki, P.kd
        e = p_ref - p
        sigma = e + lam * (e - self.e_prev) / T
        lt = (lam + T) * T
        f_star = ((kd + kp * T + ki * T * T) / (lam + T) * sigma
                  + (kp * lam - kd + ki * T * (2.0 * lam + T)) / lt * self.a1
                  - (kp * lam - kd + ki * lam * T) / lt * self.a2)
        tau = _clamp(f_star, -P.F, P.F)
        a = ((2.0 * kd + kp * T) * self.a1 - kd * self.a2 + T * T * tau) / (kd + kp * T + ki * T * T)
        self.a2, self.a1, self.e_prev = self.a1, a, e
        return _clamp(tau, P.u_min, P.u_max)


class PID(Tracker):
    """Discrete PID with conditional-integration anti-windup.

    .. math:: u_k = K_p e_k + K_i I_k + K_d (e_k - e_{k-1})/T,\\qquad I_k = I_{k-1} + T e_k

    The integral is frozen in a step where the unclamped output lies beyond a
    voltage limit and the error would drive it further out. The start sets
    ``I = u0 / K_i`` (or feeds ``u0`` forward when ``K_i = 0``).
    It uses the ``pid_*`` gains.
    """

    name = "pid"
    _state_fields = ("e_prev", "integral", "offset")

    def reset(self) -> None:
        super().reset()
        self.e_prev = self.integral = self.offset = 0.0

    def gains(self) -> tuple[float, float, float]:
        P = self.params
        return P.pid_kp, P.pid_ki, P.pid_kd

    def _start(self, p_ref: float, p: float) -> None:
        kp, ki, kd = self.gains()
        self.e_prev = p_ref - p
        u0 = self.holding_voltage(p)
        if ki > 0.0:
            self.integral, self.offset = u0 / ki, 0.0
        else:
            self.integral, self.offset = 0.0, u0

    def _update(self, p_ref: float, p: float) -> float:
        P = self.params
        kp, ki, kd = self.gains()
        e = p_ref - p
        integral = self.integral + P.T * e
        u = self.offset + kp * e + ki * integral + kd * (e - self.e_prev) / P.T
        if (u > P.u_max and e > 0.0) or (u < P.u_min and e < 0.0):
            integral = self.integral
            u = self.offset + kp * e + ki * integral + kd * (e - self.e_prev) / P.T
        self.integral, self.e_prev = integral, e
        return _clamp(u, P.u_min, P.u_max)


class PD(Tracker):
    """PD with the holding voltage of the reference as feedforward.

    .. math:: u_k = p_{ref,k}/G_v + K_p e_k + K_d (e_k - e_{k-1})/T

    with the static valve gain :math:`G_v` (``valve_gain``). It uses ``kp`` and ``kd``.
    """

    name = "pd"
    _state_fields = ("e_prev",)

    def reset(self) -> None:
        super().reset()
        self.e_prev = 0.0

    def _start(self, p_ref: float, p: float) -> None:
        self.e_prev = p_ref - p

    def _update(self, p_ref: float, p: float) -> float:
        P = self.params
        e = p_ref - p
        u = self.holding_voltage(p_ref) + P.kp * e + P.kd * (e - self.e_prev) / P.T
        self.e_prev = e
        return _clamp(u, P.u_min, P.u_max)


_CLASSES = {cls.name: cls for cls in (PSMC, PID, PD)}


def make_tracker(params: TrackerParams | None = None) -> Tracker:
    """The tracker that ``params.tracker`` selects (0 PSMC, 1 PID, 2 PD)."""
    params = params if params is not None else TrackerParams()
    problems = params.problems()
    if problems:
        raise ValueError("; ".join(problems))
    return _CLASSES[TRACKERS[params.tracker]](params)


def tracker_index(name: str) -> int:
    """Index of a tracker name in :data:`TRACKERS`."""
    try:
        return TRACKERS.index(name)
    except ValueError:
        raise ValueError(f"unknown tracker {name!r}; choose one of {', '.join(TRACKERS)}") from None

