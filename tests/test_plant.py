"""Plant: static gain, equilibrium start, rate-dependent hysteresis, load cell, state and substeps."""
import math

import pytest

from grindfmu.fmu_src.plant.model import LOAD_CELL, PlantParams, PneumaticPlantModel


@pytest.mark.parametrize("voltage", [2.0, 5.0, 8.0])
def test_static_valve_gain_is_0_6_bar_per_volt(voltage):
    plant = PneumaticPlantModel(PlantParams(contact_mode=LOAD_CELL))
    for _ in range(3000):
        plant.step(1e-3, voltage)
    assert plant.pressure / voltage == pytest.approx(0.6, abs=1e-6)


@pytest.mark.parametrize("angle", [0.0, 0.6, -1.2, math.pi / 2, 2.4, math.pi, -math.pi])
def test_equilibrium_start_holds_zero_contact_force_for_1s(angle):
    plant = PneumaticPlantModel()
    plant.reset(angle=angle, surface_offset=0.003)
    p0 = plant.pressure
    assert p0 == pytest.approx((60.0 - 3.5 * 9.81 * math.cos(angle)) / 35.0, rel=1e-12)
    u0 = plant.holding_voltage(p0)
    forces = []
    for _ in range(1000):
        plant.step(1e-3, u0, angle=angle, surface_offset=0.003)
        forces.append(plant.force)
    assert max(abs(f) for f in forces) <= 0.01
    assert plant.position == pytest.approx(0.003, abs=1e-6)


@pytest.mark.parametrize("angle", [0.0, 1.0, -0.5, math.pi / 2, 2.8])
def test_at_rest_under_load_the_contact_force_balances_the_rod_force_and_gravity_at_the_angle(angle):
    # paper eq. (1) at rest: F_contact = F_p + m g cos(angle) (no guide friction without motion)
    plant = PneumaticPlantModel()
    plant.reset(angle=angle)
    u = plant.holding_voltage(plant.pressure + 0.6)  # about 21 N more rod force than the start's
    for _ in range(3000):
        plant.step(1e-3, u, angle=angle)
    force, cylinder_force = plant.output_forces()
    assert abs(plant.v) < 1e-9
    assert force == pytest.approx(cylinder_force + 3.5 * 9.81 * math.cos(angle), abs=1e-5)
    assert 15.0 < force < 25.0  # loaded: the 21 N less what the seal holds


def loop_width_at_3bar(frequency, cycles=3, settle=4.0):
    """Width of the contact-force/pressure loop at 3 bar under a 3 +- 2 bar voltage sine [N]."""
    plant = PneumaticPlantModel()
    T = 1e-3
    rising, falling = [], []
    p_prev = f_prev = None
    for k in range(int((settle + cycles / frequency) / T)):
        t = k * T
        plant.step(T, (3.0 + 2.0 * math.sin(2 * math.pi * frequency * t)) / 0.6)
        p, f = plant.pressure, plant.force
        if t > settle and (p_prev - 3.0) * (p - 3.0) < 0.0:
            f_cross = f_prev + (3.0 - p_prev) / (p - p_prev) * (f - f_prev)
            (rising if p > p_prev else falling).append(f_cross)
        p_prev, f_prev = p, f
    assert len(rising) >= cycles - 1 and len(falling) >= cycles - 1
    return sum(falling) / len(falling) - sum(rising) / len(rising)


def test_force_pressure_loop_widens_with_frequency():
    widths = [loop_width_at_3bar(f) for f in (0.5, 2.0, 5.0)]
    assert 5.0 < widths[0] < widths[1] < widths[2]
    assert widths[2] > 2.5 * widths[0]


def test_load_cell_force_is_signed():
    plant = PneumaticPlantModel(PlantParams(contact_mode=LOAD_CELL))
    assert plant.force == pytest.approx(0.0, abs=1e-9)
    for _ in range(2000):
        plant.step(1e-3, 0.0)
    pulled = plant.force
    for _ in range(2000):
        plant.step(1e-3, 6.0)
    pushed = plant.force
    # at 0 bar the preload pulls: -(F_0 - m g) plus at most the friction
    assert -27.0 < pulled < -20.0
    # at 3.6 bar it pushes: A p - F_0 + m g = 126 - 60 + 34.3, less the friction
    assert 95.0 < pushed < 101.0


def test_workpiece_force_is_never_negative():
    plant = PneumaticPlantModel()
    for _ in range(1500):
        plant.step(1e-3, 0.0)
        assert plant.force >= 0.0
    assert plant.position < -0.005  # retracted, away from the work


def test_state_round_trip_is_bit_identical():
    plant = PneumaticPlantModel()
    drive = [3.0 + 2.0 * math.sin(k / 50.0) for k in range(600)]
    for u in drive[:300]:
        plant.step(1e-3, u)
    saved = plant.get_state()
    first = []
    for u in drive[300:]:
        plant.step(1e-3, u)
        first.append((plant.pressure, plant.force, plant.position, plant.cylinder_force))
    plant.set_state(saved)
    again = []
    for u in drive[300:]:
        plant.step(1e-3, u)
        again.append((plant.pressure, plant.force, plant.position, plant.cylinder_force))
    assert again == first


def test_any_positive_step_is_substepped_to_the_internal_step():
    coarse, fine = PneumaticPlantModel(PlantParams(internal_step=1e-4)), PneumaticPlantModel()
    coarse.step(0.0137, 4.0)          # one call: ceil(137) substeps of 0.1 ms
    for _ in range(137):
        fine.step(0.0001, 4.0)
    assert coarse.pressure == pytest.approx(fine.pressure, rel=1e-9)
    with pytest.raises(ValueError, match="step size"):
        coarse.step(0.0, 4.0)


def test_default_internal_step_is_as_accurate_as_a_25us_reference_within_1mN():
    from grindfmu.build_tools.experiments.cases import get_case
    from grindfmu.fmu_src.closed_loop import run_closed_loop
    case = get_case("disturbance")
    default = run_closed_loop(case.signals, case.stop_time)
    fine = run_closed_loop(case.signals, case.stop_time, plant=PneumaticPlantModel(PlantParams(internal_step=2.5e-5)))
    assert max(abs(a - b) for a, b in zip(default["force"], fine["force"])) < 1e-3
    # the pressure to the same 1 mN, of piston force: 1 mN / A = 2.9e-5 bar
    bound_bar = 1e-3 / PlantParams().area / 1e5
    assert max(abs(a - b) for a, b in zip(default["pressure"], fine["pressure"])) < bound_bar


def test_sensor_noise_generator_is_splitmix64_with_box_muller():
    from grindfmu.fmu_src.plant.model import SensorNoise
    noise = SensorNoise(0)
    noise.uniform()
    # the published first outputs of splitmix64 from state 0: 0xE220A8397B1DCDAF, 0x6E789E6AA1B965F4
    assert noise.state == 0x9E3779B97F4A7C15
    assert SensorNoise(0).uniform() == (0xE220A8397B1DCDAF >> 11) * 2.0 ** -53
    noise = SensorNoise(0)
    u1, u2 = noise.uniform(), noise.uniform()
    assert u2 == (0x6E789E6AA1B965F4 >> 11) * 2.0 ** -53
    r = math.sqrt(-2.0 * math.log(1.0 - u1))
    assert SensorNoise(0).normal_pair() == (r * math.cos(2.0 * math.pi * u2), r * math.sin(2.0 * math.pi * u2))


def test_sensor_noise_is_off_by_default_and_seeded_gaussian_when_on():
    quiet, noisy = PneumaticPlantModel(), PneumaticPlantModel(PlantParams(sensor_noise=1))
    assert quiet.pressure == quiet.p and quiet.force == quiet.output_forces()[0]
    errors_p, errors_f = [], []
    for _ in range(4000):
        for plant in (quiet, noisy):
            plant.step(1e-3, 1.2)
        assert noisy.p == quiet.p  # the noise is on the sensors, not in the state
        errors_p.append(noisy.pressure - noisy.p)
        errors_f.append(noisy.force - quiet.force)
        assert noisy.cylinder_force == quiet.cylinder_force
    for errors, sigma in ((errors_p, 0.005), (errors_f, 0.3)):
        mean = sum(errors) / len(errors)
        std = math.sqrt(sum((e - mean) ** 2 for e in errors) / len(errors))
        assert abs(mean) < 4 * sigma / math.sqrt(len(errors))
        assert std == pytest.approx(sigma, rel=0.05)
        lag1 = sum(a * b for a, b in zip(errors, errors[1:])) / (len(errors) * std * std)
        assert abs(lag1) < 0.05  # white at the communication step
    assert abs(sum(a * b for a, b in zip(errors_p, errors_f))) / (len(errors_p) * 0.005 * 0.3) < 0.05
    again = PneumaticPlantModel(PlantParams(sensor_noise=1))
    again.step(1e-3, 1.2)
    other = PneumaticPlantModel(PlantParams(sensor_noise=1, noise_seed=2))
    other.step(1e-3, 1.2)
    assert again.pressure - again.p == errors_p[0] != other.pressure - other.p


def test_sensor_noise_state_round_trip_is_bit_identical():
    plant = PneumaticPlantModel(PlantParams(sensor_noise=1))
    for _ in range(50):
        plant.step(1e-3, 2.0)
    saved = plant.get_state()
    first = []
    for _ in range(50):
        plant.step(1e-3, 2.0)
        first.append((plant.pressure, plant.force))
    plant.set_state(saved)
    second = []
    for _ in range(50):
        plant.step(1e-3, 2.0)
        second.append((plant.pressure, plant.force))
    assert first == second


@pytest.mark.parametrize("voltage, end", [(10.0, "x_max"), (0.0, "x_min")])
def test_an_end_stop_holds_the_tool_where_its_spring_balances_the_rod_force_and_gravity(voltage, end):
    # the surface moves 5 cm away, so the tool runs into a stop: x_max at full pressure, x_min vented
    P = PlantParams()
    plant = PneumaticPlantModel()
    plant.reset()
    for _ in range(3000):
        plant.step(1e-3, voltage, surface_offset=0.05)
    assert plant.force == 0.0 and abs(plant.v) < 1e-9
    # at rest: k_stop (x - x_end) = F_p + m g (no contact, no guide friction)
    expected = getattr(P, end) + (plant.cylinder_force + (P.m0 + P.m_l) * P.g) / P.k_stop
    assert plant.position == pytest.approx(expected, abs=1e-9)
    assert 1e-5 < abs(plant.position - getattr(P, end)) < 2e-4


def test_the_rod_force_is_the_piston_force_less_preload_and_lugre_seal_friction_while_moving():
    # the design's rod force: F_p = A p_c 1e5 - F_0 - (sigma0 z + sigma1 dz/dt + sigma2 v), with the LuGre
    # dz/dt = v - sigma0 |v| z / g(v), g(v) = F_c + (F_s - F_c) exp(-(v/v_s)^2), F_c = F_c0 + mu_c A p_c 1e5
    P = PlantParams()
    plant = PneumaticPlantModel()
    plant.reset()
    speeds = []
    for k in range(400):
        plant.step(1e-3, 2.0 + 3.0 * math.sin(2 * math.pi * 4.0 * k * 1e-3))
        if k % 40 == 39:
            piston = P.area * 1e5 * plant.pc
            fc = P.f_c0 + P.mu_c * abs(piston)
            g = fc + (P.fs_ratio * fc - fc) * math.exp(-(plant.v / P.v_s) ** 2)
            dz = plant.v - P.sigma0 * abs(plant.v) * plant.z / g
            seal = P.sigma0 * plant.z + P.sigma1 * dz + P.sigma2 * plant.v
            assert plant.cylinder_force == pytest.approx(piston - P.f_0 - seal, rel=1e-12, abs=1e-9)
            speeds.append(abs(plant.v))
    assert max(speeds) > 0.01  # moving: the viscous and bristle-rate terms count (sigma2 v > 0.1 N)


@pytest.mark.parametrize("state, physical", [
    ((1.0, 0.0, 1.0, 0.005, 0.01, 1e-5), True),
    ((1.0, 0.0, 1.0, 1.5, 0.0, 0.0), False),      # a metre and a half out of the cylinder
    ((1.0, 0.0, 1.0, 0.0, 150.0, 0.0), False),    # 150 m/s
    ((1.0, 0.0, 1.0, 0.0, 0.0, 2.0), False),      # a bristle 2 m long
    ((1.0, 0.0, 2e3, 0.0, 0.0, 0.0), False),      # 2000 bar in the chamber
    ((float("nan"), 0.0, 1.0, 0.0, 0.0, 0.0), False),
])
def test_an_unstable_state_is_told_apart_from_a_physical_one(state, physical):
    from grindfmu.fmu_src.plant.model import _physical
    assert _physical(state) is physical


def test_the_load_end_accelerates_by_paper_eq_1_with_guide_friction_and_a_unilateral_contact():
    # m dv/dt = F_p + m g cos(angle) - F_contact - F_g tanh(v / v_g) - c_g v + F_d, F_contact = max(0, k d + c dd/dt)
    P = PlantParams()
    f = PneumaticPlantModel()._derivative_function()
    f_ext = P.mass * P.g * math.cos(0.7) + 3.0
    for x, v in ((0.002, 0.0004), (0.001, -0.03), (-0.001, 0.1), (0.0005, -0.035), (0.003, 0.002)):
        out = f(1.0, 0.0, 1.2, x, v, 1e-5, 0.0, f_ext)
        contact = max(0.0, P.k_e * x + P.c_e * v) if x > 0.0 else 0.0
        assert out[6] == contact  # no pull (k d + c v = -0.5 N at 0.5 mm, -35 mm/s), no contact when off it
        expected = (out[7] + f_ext - contact - P.f_g * math.tanh(v / P.v_g) - P.c_g * v) / P.mass
        assert out[4] == pytest.approx(expected, rel=1e-12, abs=1e-9), (x, v)


def test_vented_to_0_bar_the_valve_pressure_rests_there_with_no_falling_rate_left():
    # the design: the valve cannot deliver below 0 bar: saturate p and stop its rate at the bound
    plant = PneumaticPlantModel()
    plant.reset()
    for _ in range(300):
        plant.step(1e-3, 0.0)
    assert plant.p == 0.0 and plant.dp == 0.0
