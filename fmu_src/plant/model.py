"""Pneumatic plant: proportional valve, line lag, cylinder with LuGre seal friction, load end.

The model is docs/model.md's plant. State: valve pressure ``p`` and its rate
``dp``, chamber pressure ``pc``, position ``x``, velocity ``v`` and the LuGre
bristle state ``z``. Units: bar, N, m, s, V.

Sign conventions: ``x`` is positive from the robot flange toward the tool and the
workpiece; gravity's axial component ``m*g*cos(angle)`` pushes the tool into the
work. The contact force is compression-positive.

Decisions where the design is silent (also in docs/model.md):

* the surface offset is held over a communication step; its rate for the contact
  damper is its change over the previous communication step;
* the end stops are unilateral spring-dampers (they push, never pull);
* the valve bounds are enforced after every RK4 substep: ``p`` is clipped to
  ``[p_min, p_supply]`` and ``dp`` stops if it points outward;
* the internal RK4 step is 0.25 ms (4 substeps per 1 ms), not the design's 0.1 ms:
  against a 25 us reference, the contact force of the tracking cases differs by less
  than 1 mN, with 2.5 times fewer substeps per step, which the real-time factor of
  the co-simulation needs (``tests/test_plant.py`` pins the 1 mN);
* optional sensor noise (``sensor_noise = gaussian``, off by default): the outputs
  ``pressure`` and ``force`` are what a sensor reads, the true value plus
  Gaussian noise of standard deviation ``pressure_noise`` and ``force_noise``,
  white at the communication step (one new sample after every step and at the
  start). A measured contact force may then read slightly below 0. The state
  and every other output stay noise-free. See :class:`SensorNoise`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from ..interface import BAR
from ..parameters import param

WORKPIECE = 0  #: contact_mode value: unilateral contact with a compliant workpiece
LOAD_CELL = 1  #: contact_mode value: signed load-cell fixture (identification bench)
NOISE_OFF, NOISE_GAUSSIAN = 0, 1  #: sensor_noise values


@dataclass
class PlantParams:
    """Parameters of the pneumatic plant, with the design's defaults (docs/model.md)."""

    # valve, paper eq. (3): p'' + b p' + c p + d_m = a sat(u)
    a: float = param(960.0, "bar/(V.s2)", "valve input gain", min=0.0)
    b: float = param(64.0, "1/s", "valve damping coefficient", min=0.0)
    c: float = param(1600.0, "1/s2", "valve stiffness coefficient", min=1e-9)
    u_min: float = param(0.0, "V", "lowest valve command voltage")
    u_max: float = param(10.0, "V", "highest valve command voltage")
    p_min: float = param(0.0, "bar", "lowest pressure the valve delivers")
    p_supply: float = param(6.5, "bar", "supply pressure, the highest the valve delivers", min=0.0)
    # line from valve to chamber
    tau_fill: float = param(0.008, "s", "line time constant while filling", min=1e-9)
    tau_exh: float = param(0.012, "s", "line time constant while exhausting", min=1e-9)
    delta0: float = param(0.5, "bar", "pressure difference where the line turns orifice-like", min=1e-9)
    # piston seal friction (LuGre, pressure dependent)
    sigma0: float = param(1e5, "N/m", "LuGre bristle stiffness", min=1e-9)
    sigma1: float = param(300.0, "N.s/m", "LuGre bristle damping", min=0.0)
    sigma2: float = param(10.0, "N.s/m", "seal viscous friction", min=0.0)
    f_c0: float = param(2.0, "N", "seal Coulomb friction at zero pressure (> 0: LuGre divides by it)", min=1e-6)
    mu_c: float = param(0.02, None, "seal Coulomb friction per unit piston force", min=0.0)
    fs_ratio: float = param(1.4, None, "seal stiction over Coulomb friction", min=1.0)
    v_s: float = param(0.005, "m/s", "Stribeck velocity", min=1e-9)
    # cylinder
    area: float = param(3.5e-4, "m2", "piston area", min=1e-9)
    f_0: float = param(60.0, "N", "rod-side preload force")
    # guide friction
    f_g: float = param(1.0, "N", "guide Coulomb friction", min=0.0)
    c_g: float = param(20.0, "N.s/m", "guide viscous friction", min=0.0)
    v_g: float = param(0.001, "m/s", "guide friction smoothing velocity", min=1e-9)
    # load end, paper eq. (1)
    m0: float = param(1.5, "kg", "mass of the moving end", min=1e-9)
    m_l: float = param(2.0, "kg", "mass of the tool load", min=0.0)
    g: float = param(9.81, "m/s2", "gravitational acceleration")
    # contact
    contact_mode: int = param(WORKPIECE, None, "contact model", enum=("workpiece", "load_cell"))
    k_e: float = param(2e4, "N/m", "workpiece (polishing pad) stiffness", min=0.0)
    c_e: float = param(300.0, "N.s/m", "workpiece damping", min=0.0)
    k_lc: float = param(1e6, "N/m", "load-cell stiffness", min=0.0)
    c_lc: float = param(2000.0, "N.s/m", "load-cell damping", min=0.0)
    # stroke end stops
    x_min: float = param(-0.01, "m", "retracted end of the stroke")
    x_max: float = param(0.02, "m", "extended end of the stroke")
    k_stop: float = param(1e6, "N/m", "end-stop stiffness", min=0.0)
    c_stop: float = param(2000.0, "N.s/m", "end-stop damping", min=0.0)
    # initialization and integration
    equilibrium_start: bool = param(True, None, "start at rest touching the work with zero force")
    initial_pressure: float = param(0.0, "bar", "initial pressure when equilibrium_start is false", min=0.0)
    internal_step: float = param(2.5e-4, "s", "fixed RK4 step of the internal integrator", min=1e-7)
    # sensors
    sensor_noise: int = param(NOISE_OFF, None, "noise on the measured pressure and force",
                              enum=("off", "gaussian"))
    pressure_noise: float = param(0.005, "bar", "standard deviation of the pressure sensor's noise", min=0.0)
    force_noise: float = param(0.3, "N", "standard deviation of the force sensor's noise", min=0.0)
    noise_seed: int = param(1, None, "seed of the sensor noise", min=0)

    @property
    def mass(self) -> float:
        """Total moving mass m0 + m_l [kg]."""
        return self.m0 + self.m_l

    @property
    def valve_gain(self) -> float:
        """Static valve gain a/c [bar/V]."""
        return self.a / self.c

    def problems(self) -> list[str]:
        """Relations between parameters that bounds alone cannot express."""
        out = []
        if self.u_min >= self.u_max:
            out.append(f"parameter u_min = {self.u_min} must be below u_max = {self.u_max}")
        if self.p_min >= self.p_supply:
            out.append(f"parameter p_min = {self.p_min} must be below p_supply = {self.p_supply}")
        if self.x_min >= self.x_max:
            out.append(f"parameter x_min = {self.x_min} must be below x_max = {self.x_max}")
        if self.contact_mode not in (WORKPIECE, LOAD_CELL):
            out.append(f"parameter contact_mode = {self.contact_mode} is not 0 (workpiece) or 1 (load_cell)")
        if self.sensor_noise not in (NOISE_OFF, NOISE_GAUSSIAN):
            out.append(f"parameter sensor_noise = {self.sensor_noise} is not 0 (off) or 1 (gaussian)")
        return out


MASK64 = 0xFFFFFFFFFFFFFFFF  #: the 64-bit integer ring of the noise generator


class SensorNoise:
    """Seeded Gaussian noise, bit-identical to the C twin's (``plant_model.c``).

    The generator is splitmix64 (Steele, Lea and Flood 2014) on a 64-bit state,
    each draw mapped to a uniform double on ``[0, 1)`` by its top 53 bits; two
    uniforms give two independent standard normals by the Box-Muller transform:

    .. math::

        s_{k+1} &= s_k + \\mathtt{0x9E3779B97F4A7C15} \\pmod{2^{64}} \\\\
        z &= \\mathrm{mix}(s_{k+1}),\\qquad u = \\lfloor z / 2^{11} \\rfloor \\, 2^{-53} \\\\
        n_1 &= \\sqrt{-2\\ln(1 - u_1)}\\,\\cos(2\\pi u_2),\\qquad
        n_2 = \\sqrt{-2\\ln(1 - u_1)}\\,\\sin(2\\pi u_2)

    with mix the splitmix64 finalizer (xor-shifts by 30, 27 and 31, multiplications
    by 0xBF58476D1CE4E5B9 and 0x94D049BB133111EB). ``n_1`` goes to the pressure,
    ``n_2`` to the force. Integer arithmetic is masked to 64 bits, as C's
    ``uint64_t`` wraps, and the doubles use the same libm calls in the same order.
    The seed is the initial state.
    """

    def __init__(self, seed: int = 0):
        self.state = int(seed) & MASK64

    def uniform(self) -> float:
        """One uniform double on [0, 1)."""
        self.state = (self.state + 0x9E3779B97F4A7C15) & MASK64
        z = self.state
        z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & MASK64
        z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & MASK64
        z = z ^ (z >> 31)
        return (z >> 11) * (1.0 / 9007199254740992.0)

    def normal_pair(self) -> tuple[float, float]:
        """Two independent standard normal doubles (Box-Muller)."""
        u1 = self.uniform()
        u2 = self.uniform()
        radius = math.sqrt(-2.0 * math.log(1.0 - u1))
        angle = 2.0 * math.pi * u2
        return radius * math.cos(angle), radius * math.sin(angle)


STATE_NAMES = ("p", "dp", "pc", "x", "v", "z")
#: further state: model time, the surface and its rate, the current sensor errors
_OUTPUT_STATE = ("time", "surface", "surface_rate", "pressure_error", "force_error")
MAX_SUBSTEPS = 1e9  #: a step that needs more would hang the host


def _physical(state: tuple) -> bool:
    """True if the state is finite and within reach of the device (an unstable step is not)."""
    p, dp, pc, x, v, z = state
    return (all(value - value == 0.0 for value in state)
            and abs(x) < 1.0 and abs(v) < 100.0 and abs(z) < 1.0 and abs(pc) < 1e3)


class PneumaticPlantModel:
    """Valve, line, cylinder and load end, integrated with fixed-step RK4.

    Parameters
    ----------
    params : PlantParams, optional
        Plant parameters; the design's defaults if omitted.

    Notes
    -----
    The valve (paper eq. 3), the line and the load end (paper eq. 1):

    .. math::

        \\ddot p + b\\dot p + c p + d_m = a\\,\\mathrm{sat}(u),\\qquad
        \\dot p_c = \\begin{cases}\\Delta/\\tau & |\\Delta|<\\Delta_0\\\\
        \\mathrm{sign}(\\Delta)\\sqrt{|\\Delta|\\Delta_0}/\\tau & \\text{else}\\end{cases},\\qquad
        m\\ddot x = F_p + m g\\cos\\alpha - F_{contact} - f_g + F_d

    with :math:`\\Delta = p - p_c` and :math:`F_p = A p_c - F_0 - f_{seal}`.
    """

    def __init__(self, params: PlantParams | None = None):
        self.params = params if params is not None else PlantParams()
        self.time = 0.0
        self.p = self.dp = self.pc = self.x = self.v = self.z = 0.0
        self.surface = 0.0
        self.surface_rate = 0.0
        self.noise = SensorNoise()
        self.pressure_error = self.force_error = 0.0
        self.reset()

    # ------------------------------------------------------------------ set-up
    def equilibrium_pressure(self, angle: float = 0.0) -> float:
        """Pressure that holds the load end at rest with zero contact force [bar].

        .. math:: p_0 = (F_0 - m g \\cos\\alpha) / A
        """
        P = self.params
        p0 = (P.f_0 - P.mass * P.g * math.cos(angle)) / (P.area * BAR)
        return min(max(p0, P.p_min), P.p_supply)

    def holding_voltage(self, pressure: float) -> float:
        """Valve voltage whose static pressure is ``pressure`` [V]."""
        return pressure / self.params.valve_gain

    def reset(self, angle: float = 0.0, surface_offset: float = 0.0, time: float = 0.0) -> None:
        """Start at rest: touching the work (or the unloaded load cell) with zero force.

        Parameters
        ----------
        angle : float
            Angle between the tool axis and gravity [rad].
        surface_offset : float
            Workpiece surface position at the start [m].
        time : float
            Start time [s].
        """
        P = self.params
        self.time = time
        self.x = surface_offset if P.contact_mode == WORKPIECE else 0.0
        self.v = self.z = self.dp = 0.0
        p0 = self.equilibrium_pressure(angle) if P.equilibrium_start else P.initial_pressure
        self.p = self.pc = p0
        self.surface = surface_offset
        self.surface_rate = 0.0
        self.noise = SensorNoise(P.noise_seed)
        self.pressure_error = self.force_error = 0.0
        self._draw_sensor_noise()

    def _draw_sensor_noise(self) -> None:
        """New sensor errors for the outputs (with ``sensor_noise`` off: none, and no draw)."""
        P = self.params
        if P.sensor_noise == NOISE_GAUSSIAN:
            n_p, n_f = self.noise.normal_pair()
            self.pressure_error, self.force_error = P.pressure_noise * n_p, P.force_noise * n_f
        else:
            self.pressure_error = self.force_error = 0.0

    # --------------------------------------------------------------- dynamics
    def _derivative_function(self):
        """The right-hand side f(p, dp, pc, x, v, z, drive, f_ext) with the parameters bound.

        It returns the six state derivatives, then the contact force and the
        cylinder force, so the outputs come from the same equations as the motion.

        Built once per step from :attr:`params` (so a parameter change takes effect
        at the next step); everything in the hot loop is a local or a closure cell.
        """
        P = self.params
        b, c, tau_fill, tau_exh, d0 = P.b, P.c, P.tau_fill, P.tau_exh, P.delta0
        a_bar, f_c0, mu_c, stiction = P.area * BAR, P.f_c0, P.mu_c, P.fs_ratio - 1.0
        sigma0, sigma1, sigma2, inv_vs, f_0 = P.sigma0, P.sigma1, P.sigma2, 1.0 / P.v_s, P.f_0
        f_g, c_g, inv_vg, inv_m = P.f_g, P.c_g, 1.0 / P.v_g, 1.0 / P.mass
        workpiece = P.contact_mode == WORKPIECE
        k_contact, c_contact = (P.k_e, P.c_e) if workpiece else (P.k_lc, P.c_lc)
        surface, surface_rate = self.surface, self.surface_rate
        x_min, x_max, k_stop, c_stop = P.x_min, P.x_max, P.k_stop, P.c_stop
        exp, tanh, sqrt, copysign = math.exp, math.tanh, math.sqrt, math.copysign

        def f(p, dp, pc, x, v, z, drive, f_ext):
            delta = p - pc
            tau = tau_fill if delta > 0.0 else tau_exh
            if -d0 < delta < d0:
                dpc = delta / tau
            else:
                dpc = copysign(sqrt(abs(delta) * d0), delta) / tau
            piston = a_bar * pc
            fc = f_c0 + mu_c * abs(piston)
            vn = v * inv_vs
            dz = v - sigma0 * abs(v) * z / (fc + stiction * fc * exp(-vn * vn))
            f_cyl = piston - f_0 - sigma0 * z - sigma1 * dz - sigma2 * v
            f_contact = 0.0
            if workpiece:
                depth = x - surface
                if depth > 0.0:
                    f_contact = k_contact * depth + c_contact * (v - surface_rate)
                    if f_contact < 0.0:
                        f_contact = 0.0
            else:
                f_contact = k_contact * x + c_contact * v
            f_net = f_cyl + f_ext - f_contact - f_g * tanh(v * inv_vg) - c_g * v
            if x < x_min:
                fs = k_stop * (x - x_min) + c_stop * v
                if fs < 0.0:
                    f_net -= fs
            elif x > x_max:
                fs = k_stop * (x - x_max) + c_stop * v
                if fs > 0.0:
                    f_net -= fs
            return dp, drive - b * dp - c * p, dpc, v, f_net * inv_m, dz, f_contact, f_cyl

        return f

    def step(self, h: float, voltage: float, angle: float = 0.0, surface_offset: float = 0.0,
             disturbance_force: float = 0.0, valve_disturbance: float = 0.0) -> None:
        """Advance by one communication step with the inputs held.

        Parameters
        ----------
        h : float
            Communication step [s], > 0. It is split into equal RK4 substeps (see
            :meth:`substeps`); a step whose state still diverges raises FloatingPointError
            and leaves the state as it was, and so does one that needs more than
            ``MAX_SUBSTEPS`` substeps.
        voltage : float
            Valve command [V]; saturated to ``[u_min, u_max]``.
        angle : float
            Angle between the tool axis and gravity [rad].
        surface_offset : float
            Workpiece surface position [m].
        disturbance_force : float
            External force on the load end, positive toward the work [N].
        valve_disturbance : float
            Valve disturbance d_m [bar/s^2].
        """
        P = self.params
        if not h > 0.0:
            raise ValueError(f"step size h = {h} must be positive")
        u = min(max(voltage, P.u_min), P.u_max)
        drive = P.a * u - valve_disturbance
        f_ext = P.mass * P.g * math.cos(angle) + disturbance_force
        surface = self.surface, self.surface_rate
        self.surface_rate = (surface_offset - self.surface) / h
        self.surface = surface_offset
        f = self._derivative_function()
        n = self.substeps(h)
        if n > MAX_SUBSTEPS:
            self.surface, self.surface_rate = surface
            raise FloatingPointError(f"a {h} s step needs more than 1e9 RK4 substeps")
        for _attempt in range(3):
            state = self._integrate(f, h, n, drive, f_ext)
            if _physical(state):
                break
            n *= 16  # a transient stiffer than the estimate: retry finer from the same start
        else:
            self.surface, self.surface_rate = surface
            raise FloatingPointError(f"the plant state diverged in a {h} s step even with {n // 16} substeps; "
                                     "the inputs are beyond the model's range")
        self.p, self.dp, self.pc, self.x, self.v, self.z = state
        self.time += h
        self._draw_sensor_noise()

    def substeps(self, h: float) -> int:
        """RK4 substeps for a step ``h``: at most ``internal_step`` long, and short enough for the bristles.

        The LuGre bristle equation is stiff at speed, with rate
        :math:`\\sigma_0|v|/g(v)`; explicit RK4 is stable below 2.78 of it per
        substep. The substep keeps that product below 1 at the step's start.
        """
        P = self.params
        n = max(1, math.ceil(h / P.internal_step - 1e-9))
        fc = P.f_c0 + P.mu_c * abs(P.area * self.pc * BAR)
        stiff = h * P.sigma0 * abs(self.v) / fc
        return max(n, min(math.ceil(stiff), 1_000_000))

    def _integrate(self, f, h: float, n: int, drive: float, f_ext: float) -> tuple:
        P = self.params
        dt = h / n
        half, sixth = 0.5 * dt, dt / 6.0
        lo, hi = P.p_min, P.p_supply
        p, dp, pc, x, v, z = self.p, self.dp, self.pc, self.x, self.v, self.z
        for _ in range(n):
            k1 = f(p, dp, pc, x, v, z, drive, f_ext)
            k2 = f(p + half * k1[0], dp + half * k1[1], pc + half * k1[2],
                   x + half * k1[3], v + half * k1[4], z + half * k1[5], drive, f_ext)
            k3 = f(p + half * k2[0], dp + half * k2[1], pc + half * k2[2],
                   x + half * k2[3], v + half * k2[4], z + half * k2[5], drive, f_ext)
            k4 = f(p + dt * k3[0], dp + dt * k3[1], pc + dt * k3[2],
                   x + dt * k3[3], v + dt * k3[4], z + dt * k3[5], drive, f_ext)
            p += sixth * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0])
            dp += sixth * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1])
            pc += sixth * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2])
            x += sixth * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3])
            v += sixth * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4])
            z += sixth * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5])
            if p <= lo:
                p, dp = lo, max(dp, 0.0)
            elif p >= hi:
                p, dp = hi, min(dp, 0.0)
        return p, dp, pc, x, v, z

    # ---------------------------------------------------------------- outputs
    @property
    def pressure(self) -> float:
        """Valve pressure, as the valve measures it (with the sensor noise, if on) [bar]."""
        return self.p + self.pressure_error

    def output_forces(self) -> tuple[float, float]:
        """Measured contact force (with the sensor noise, if on) and cylinder (rod) force [N]."""
        r = self._derivative_function()(self.p, self.dp, self.pc, self.x, self.v, self.z, 0.0, 0.0)
        return r[6] + self.force_error, r[7]

    @property
    def force(self) -> float:
        """Measured contact force: >= 0 on a workpiece without noise, signed on a load cell [N]."""
        return self.output_forces()[0]

    @property
    def cylinder_force(self) -> float:
        """Cylinder (rod) force F_p = A p_c - F_0 - f_seal [N]."""
        return self.output_forces()[1]

    @property
    def position(self) -> float:
        """Position of the moving end [m]."""
        return self.x

    # ------------------------------------------------------------------ state
    def get_state(self) -> dict:
        """The complete internal state as a plain, JSON-serializable dict."""
        state = {name: getattr(self, name) for name in STATE_NAMES + _OUTPUT_STATE}
        state["noise_state"] = self.noise.state
        return state

    def set_state(self, state: dict) -> None:
        """Restore a state exported by :meth:`get_state`."""
        for name in STATE_NAMES + _OUTPUT_STATE:
            setattr(self, name, float(state[name]))
        self.noise.state = int(state["noise_state"]) & MASK64
