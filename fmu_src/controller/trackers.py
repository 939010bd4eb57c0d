"""Pressure trackers: the two-degree-of-freedom PSMC (default), the classic PSMC, PID and PD.

All four share one interface: ``step(p_ref, p) -> voltage`` at a fixed period
``T``, ``reset()`` for a bumpless start from the first measurement, and
``get_state()``/``set_state()`` with plain dicts. No wall-clock time is read.

Bumpless start: on the first call after :meth:`Tracker.reset` a tracker acts as
if it had held the measured pressure ``p`` forever: its first output is the
holding voltage ``u0 = p / valve_gain`` plus what the error asks for, with no
derivative kick from the history.

Each tracker owns its gains (the ``TrackerParams`` fields named after it), so
that the comparison of the four is between tunings, each chosen by its own
written rule (``build_tools/experiments/tuning.py`` runs them; docs/model.md states them):

* ``psmc`` (2-DOF PSMC): ``F``, ``lambda``, ``kp``, ``ki``, ``kd``, ``tau_lead``,
  ``rate_limit``;
* ``pid``: ``pid_kp``, ``pid_ki``, ``pid_kd``;
* ``pd``: ``pd_kp``, ``pd_kd`` (and the holding voltage of the reference);
* ``classic_psmc`` (Kikuuwe's PSMC without feedforward, the paper's controller
  as the design first wrote it): ``classic_F``, ``classic_lambda``,
  ``classic_kp``, ``classic_ki``, ``classic_kd``.

The classic PSMC is the fourth enumeration item so that the first three keep
their FMU values (0 psmc, 1 pid, 2 pd).
"""
from __future__ import annotations

from dataclasses import dataclass

from ..parameters import param

#: tracker names, in the order of the FMU enumeration
TRACKERS = ("psmc", "pid", "pd", "classic_psmc")


@dataclass
class TrackerParams:
    """Gains and limits of the pressure trackers (docs/model.md).

    The defaults are the output of ``grindfmu tune`` (:mod:`build_tools.experiments.tuning`):
    the 2-DOF PSMC scored on the design plant and on eight corner plants, the
    PID and the PD by their rules on the design plant. The classic PSMC keeps
    the design's first gains (F = 10 V, lambda = 0.03 s, K_p = 3, K_i = 30, K_d = 0.02).
    """

    tracker: int = param(0, None, "pressure tracker", enum=TRACKERS, tunable=False)
    T: float = param(0.001, "s", "controller sample period", min=1e-6)
    # the two-degree-of-freedom PSMC
    F: float = param(6.0, "V", "PSMC bound on the voltage beyond the proxy's holding voltage", min=1e-9,
                     tunable=True)
    lambda_: float = param(0.03, "s", "PSMC sliding time constant", min=1e-6, tunable=True)
    kp: float = param(15.0, "V/bar", "PSMC proportional gain (proxy to pressure)", min=0.0, tunable=True)
    ki: float = param(20.0, "V/(bar.s)", "PSMC integral gain (proxy to pressure)", min=0.0, tunable=True)
    kd: float = param(0.05, "V.s/bar", "PSMC derivative gain (proxy to pressure)", min=0.0, tunable=True)
    tau_lead: float = param(0.05, "s", "PSMC lead on the proxy's rate (valve lag)", min=0.0, tunable=True)
    rate_limit: float = param(100.0, "bar/s", "PSMC bound on the rate of the reference its proxy follows",
                              min=1e-6, tunable=True)
    # the baselines
    pid_kp: float = param(15.0, "V/bar", "PID baseline proportional gain", min=0.0, tunable=True)
    pid_ki: float = param(240.0, "V/(bar.s)", "PID baseline integral gain", min=0.0, tunable=True)
    pid_kd: float = param(0.1, "V.s/bar", "PID baseline derivative gain", min=0.0, tunable=True)
    pd_kp: float = param(13.0, "V/bar", "PD baseline proportional gain", min=0.0, tunable=True)
    pd_kd: float = param(0.3, "V.s/bar", "PD baseline derivative gain", min=0.0, tunable=True)
    classic_F: float = param(10.0, "V", "classic PSMC sliding gain (bound on the proxy force)", min=1e-9,
                             tunable=True)
    classic_lambda: float = param(0.03, "s", "classic PSMC sliding time constant", min=1e-6, tunable=True)
    classic_kp: float = param(3.0, "V/bar", "classic PSMC proportional gain", min=0.0, tunable=True)
    classic_ki: float = param(30.0, "V/(bar.s)", "classic PSMC integral gain", min=0.0, tunable=True)
    classic_kd: float = param(0.02, "V.s/bar", "classic PSMC derivative gain", min=0.0, tunable=True)
    # limits and plant knowledge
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
        elif TRACKERS[self.tracker] == "classic_psmc" and self.classic_ki <= 0.0:
            out.append(f"parameter classic_ki = {self.classic_ki} must be positive for the classic PSMC "
                       "(its proxy holds the voltage)")
        elif TRACKERS[self.tracker] == "psmc" and self.kp == self.ki == self.kd == self.tau_lead == 0.0:
            out.append("parameters kp, ki, kd and tau_lead are all 0: the PSMC's proxy is tied to nothing")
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
        """Forget the history (every field of ``_state_fields`` to 0); the next :meth:`step` starts bumplessly."""
        self.started = False
        for f in self._state_fields:
            setattr(self, f, 0.0)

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
    """Two-degree-of-freedom proxy-based sliding mode controller (the default tracker).

    A proxy pressure :math:`p_p` follows the reference with the sliding-mode law
    of Kikuuwe et al. (2010) and is tied to the measured pressure :math:`p` by a
    PID on :math:`a = \\int (p_p - p)\\,dt`. The voltage is the holding voltage of
    the proxy plus what the PID and a lead on the proxy's rate add, and the
    sliding-mode bound ``F`` limits that addition:

    .. math::

        \\tau = F\\,\\mathrm{sgn}(\\sigma - \\dot a - \\lambda\\ddot a),\\qquad
        \\sigma = e + \\lambda\\dot e,\\quad e = r - p,\\quad p_p = p + \\dot a \\\\
        \\tau = K_p\\dot a + K_i a + K_d\\ddot a + \\frac{\\tau_L}{G_v}\\dot p_p,\\qquad
        u = \\frac{p_p}{G_v} + \\tau
          = K_p(p_p - p) + K_i\\!\\int\\!(p_p - p) + K_d(\\dot p_p - \\dot p)
            + \\frac{p_p + \\tau_L\\dot p_p}{G_v}

    So the voltage is the feedforward of the proxy's holding voltage with a lead
    ``tau_lead`` (about the valve's ``2 zeta / omega``) plus a PID on the
    proxy-to-pressure error, and it never departs from the proxy's holding
    voltage by more than ``F``. In the sliding phase (:math:`|\\tau| < F`) the
    proxy error :math:`r - p_p` decays as :math:`e^{-t/\\lambda}` whatever the
    plant does, so the proxy cannot overshoot the reference. When the plant lags
    too far behind, ``tau`` saturates and the proxy is held back toward the
    measured pressure, as in the classic PSMC.

    The reference the proxy follows is the planned pressure with its rate bounded
    by ``rate_limit`` (R, 100 bar/s, about the fastest rise the valve makes on a
    full-scale 0 -> 10 V step). It passes the smooth references of the cases
    unchanged (they change by at most 7 bar/s) and turns a step, or a one-sample
    spike of the planner, into a ramp the valve can follow; a sliding surface fed
    with such a step would otherwise see a rate of (step / T).

    Discrete form (backward Euler of the two force laws, then the exact solution
    of ``tau = F sgn(.)``, which is linear in ``a_k``), with
    :math:`L = \\tau_L/G_v`, :math:`K = K_d + L`, :math:`D = K + K_p T + K_i T^2`:

    .. math::

        r_k &= r_{k-1} + \\mathrm{clamp}(p_{ref,k} - r_{k-1}, -RT, RT),\\qquad e_k = r_k - p_k \\\\
        \\sigma_k &= e_k + \\lambda (e_k - e_{k-1})/T,\\qquad q_k = L\\,T\\,(p_k - p_{k-1}) \\\\
        a^*_k &= \\frac{T^2\\sigma_k + (T + 2\\lambda) a_{k-1} - \\lambda a_{k-2}}{\\lambda + T}
              \\quad\\text{(the proxy on the sliding surface)} \\\\
        f^*_k &= \\frac{D a^*_k - (2K + K_p T) a_{k-1} + K a_{k-2} + q_k}{T^2},\\qquad
        \\tau_k = \\mathrm{clamp}(f^*_k, -F, F) \\\\
        a_k &= \\frac{T^2\\tau_k + (2K + K_p T) a_{k-1} - K a_{k-2} - q_k}{D},\\qquad
        p_{p,k} = p_k + (a_k - a_{k-1})/T \\\\
        u_k &= \\mathrm{clamp}(p_{p,k}/G_v + \\tau_k, u_{min}, u_{max})

    With ``tau_lead = 0`` the first five lines are exactly Kikuuwe's form of
    :class:`ClassicPSMC`. In the sliding phase :math:`p_{p,k} = r_k -
    \\lambda/(\\lambda + T)\\,(r_{k-1} - p_{p,k-1})`: the proxy does not depend on
    the measured pressure, so pressure noise reaches the voltage only through the
    PID. The bound ``F`` is on the voltage beyond the proxy's holding voltage, and
    the proxy's rate relative to the plant is at most ``F / K``, so a reference
    step moves the voltage by at most about ``F`` at once and never as a
    one-sample spike.

    Start: as if the pressure ``p_0`` had been held forever: :math:`r_{-1} =
    p_{-1} = p_0`, :math:`e_{-1} = 0`, :math:`a_{-1} = a_{-2} = 0`, so ``tau``
    carries only what the feedforward misses and the first voltage is the
    holding voltage of ``p_0`` when ``p_ref = p_0``.
    """

    name = "psmc"
    _state_fields = ("e_prev", "a1", "a2", "p_prev", "r")


    def _start(self, p_ref: float, p: float) -> None:
        self.e_prev = self.a1 = self.a2 = 0.0
        self.p_prev = self.r = p

    @property
    def proxy_error(self) -> float:
        """Proxy error r - p_p after the last step [bar] (r: the rate-bounded reference).

        In the sliding phase it decays as :math:`e_{p,k} = \\lambda/(\\lambda+T)\\,e_{p,k-1}`.
        """
        return self.e_prev - (self.a1 - self.a2) / self.params.T

    def _update(self, p_ref: float, p: float) -> float:
        P = self.params
        T, lam, kp, ki = P.T, P.lambda_, P.kp, P.ki
        lead = P.tau_lead / P.valve_gain
        k = P.kd + lead
        den = k + kp * T + ki * T * T
        step = P.rate_limit * T
        r = self.r + _clamp(p_ref - self.r, -step, step)
        e = r - p
        sigma = e + lam * (e - self.e_prev) / T
        q = lead * T * (p - self.p_prev)
        a_star = (T * T * sigma + (T + 2.0 * lam) * self.a1 - lam * self.a2) / (lam + T)
        f_star = (den * a_star - (2.0 * k + kp * T) * self.a1 + k * self.a2 + q) / (T * T)
        tau = _clamp(f_star, -P.F, P.F)
        a = (T * T * tau + (2.0 * k + kp * T) * self.a1 - k * self.a2 - q) / den
        proxy = p + (a - self.a1) / T
        self.a2, self.a1, self.e_prev, self.p_prev, self.r = self.a1, a, e, p, r
        return _clamp(proxy / P.valve_gain + tau, P.u_min, P.u_max)


class ClassicPSMC(Tracker):
    """Proxy-based sliding mode controller (Kikuuwe et al. 2010) without feedforward, discrete form.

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
    It uses the ``classic_*`` gains.
    """

    name = "classic_psmc"
    _state_fields = ("e_prev", "a1", "a2")


    def _start(self, p_ref: float, p: float) -> None:
        self.e_prev = p_ref - p
        self.a1 = self.a2 = self.holding_voltage(p) / self.params.classic_ki

    @property
    def proxy_error(self) -> float:
        """Proxy error e_p = p_ref - p_proxy = e - da/dt after the last step [bar].

        In the sliding phase it decays as :math:`e_{p,k} = \\lambda/(\\lambda+T)\\,e_{p,k-1}`,
        the discrete form of :math:`e_p + \\lambda\\dot e_p = 0`.
        """
        return self.e_prev - (self.a1 - self.a2) / self.params.T

    def _update(self, p_ref: float, p: float) -> float:
        P = self.params
        T, lam, kp, ki, kd = P.T, P.classic_lambda, P.classic_kp, P.classic_ki, P.classic_kd
        e = p_ref - p
        sigma = e + lam * (e - self.e_prev) / T
        lt = (lam + T) * T
        f_star = ((kd + kp * T + ki * T * T) / (lam + T) * sigma
                  + (kp * lam - kd + ki * T * (2.0 * lam + T)) / lt * self.a1
                  - (kp * lam - kd + ki * lam * T) / lt * self.a2)
        tau = _clamp(f_star, -P.classic_F, P.classic_F)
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

    with the static valve gain :math:`G_v` (``valve_gain``). It uses ``pd_kp`` and ``pd_kd``.
    """

    name = "pd"
    _state_fields = ("e_prev",)


    def _start(self, p_ref: float, p: float) -> None:
        self.e_prev = p_ref - p

    def _update(self, p_ref: float, p: float) -> float:
        P = self.params
        e = p_ref - p
        u = self.holding_voltage(p_ref) + P.pd_kp * e + P.pd_kd * (e - self.e_prev) / P.T
        self.e_prev = e
        return _clamp(u, P.u_min, P.u_max)


_CLASSES = {cls.name: cls for cls in (PSMC, PID, PD, ClassicPSMC)}


def make_tracker(params: TrackerParams | None = None) -> Tracker:
    """The tracker that ``params.tracker`` selects (0 PSMC, 1 PID, 2 PD, 3 classic PSMC)."""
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
