/* plant_model.c: the PneumaticPlant C twin, equation for equation (fmu_src/plant/model.py).
 *
 * valve      p'' + b p' + c p + d_m = a sat(u)
 * line       p_c' = D/tau (|D| < D0), else sign(D) sqrt(|D| D0)/tau,   D = p - p_c
 * seal       LuGre, z' = v - sigma0 |v| z / g(v),  F_p = A p_c 1e5 - F_0 - f_seal
 * load end   m x'' = F_p + m g cos(angle) - F_contact - f_g + F_d,  with end stops
 * integrated by fixed-step RK4 in substeps of at most internal_step, retried 16 and
 * 256 times finer if the state leaves the device's range (fmu_src/plant/slave.py
 * refuses the step if it still does).
 *
 * Optional sensor noise (SensorNoise): splitmix64 and the Box-Muller transform, in
 * 64-bit unsigned arithmetic (the Python twin masks to 64 bits) and the same libm calls.
 *
 * Every expression keeps the operation order of the Python code, so with
 * -ffp-contract=off the results are the Python twin's, bit for bit.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "framework.h"

#define MAX_SUBSTEPS 1e9    /* a step needing more RK4 substeps is refused instead of run for ages */
#define PI_RAD 3.141592653589793  /* math.pi */

static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }

/* _derivative_function: the parameters bound once per step (the Python closure's cells) */
typedef struct {
    double b, c, tau_fill, tau_exh, d0;
    double a_bar, f_c0, mu_c, stiction;
    double sigma0, sigma1, sigma2, inv_vs, f_0;
    double f_g, c_g, inv_vg, inv_m;
    int workpiece;
    double k_contact, c_contact, surface, surface_rate;
    double x_min, x_max, k_stop, c_stop;
} Rhs;

static void rhs_bind(Rhs *f, const ModelInstance *comp) {
    f->b = PARAM_R(comp, b);
    f->c = PARAM_R(comp, c);
    f->tau_fill = PARAM_R(comp, tau_fill);
    f->tau_exh = PARAM_R(comp, tau_exh);
    f->d0 = PARAM_R(comp, delta0);
    f->a_bar = PARAM_R(comp, area) * BAR;
    f->f_c0 = PARAM_R(comp, f_c0);
    f->mu_c = PARAM_R(comp, mu_c);
    f->stiction = PARAM_R(comp, fs_ratio) - 1.0;
    f->sigma0 = PARAM_R(comp, sigma0);
    f->sigma1 = PARAM_R(comp, sigma1);
    f->sigma2 = PARAM_R(comp, sigma2);
    f->inv_vs = 1.0 / PARAM_R(comp, v_s);
    f->f_0 = PARAM_R(comp, f_0);
    f->f_g = PARAM_R(comp, f_g);
    f->c_g = PARAM_R(comp, c_g);
    f->inv_vg = 1.0 / PARAM_R(comp, v_g);
    f->inv_m = 1.0 / (PARAM_R(comp, m0) + PARAM_R(comp, m_l));
    f->workpiece = PARAM_I(comp, contact_mode) == CONTACT_MODE_WORKPIECE;
    f->k_contact = f->workpiece ? PARAM_R(comp, k_e) : PARAM_R(comp, k_lc);
    f->c_contact = f->workpiece ? PARAM_R(comp, c_e) : PARAM_R(comp, c_lc);
    f->surface = comp->d.model.surface;
    f->surface_rate = comp->d.model.surface_rate;
    f->x_min = PARAM_R(comp, x_min);
    f->x_max = PARAM_R(comp, x_max);
    f->k_stop = PARAM_R(comp, k_stop);
    f->c_stop = PARAM_R(comp, c_stop);
}

/* f(p, dp, pc, x, v, z, drive, f_ext): the six derivatives, the contact force and the cylinder force */
static void rhs(const Rhs *f, double p, double dp, double pc, double x, double v, double z, double drive,
                double f_ext, double d[6], double *contact_force, double *cylinder_force) {
    double delta = p - pc;
    double tau = delta > 0.0 ? f->tau_fill : f->tau_exh;
    double dpc, piston, fc, vn, dz, f_cyl, f_contact, f_net;
    if (-f->d0 < delta && delta < f->d0)
        dpc = delta / tau;
    else
        dpc = copysign(sqrt(fabs(delta) * f->d0), delta) / tau;
    piston = f->a_bar * pc;
    fc = f->f_c0 + f->mu_c * fabs(piston);
    vn = v * f->inv_vs;
    dz = v - f->sigma0 * fabs(v) * z / (fc + f->stiction * fc * exp(-vn * vn));
    f_cyl = piston - f->f_0 - f->sigma0 * z - f->sigma1 * dz - f->sigma2 * v;
    f_contact = 0.0;
    if (f->workpiece) {
        double depth = x - f->surface;
        if (depth > 0.0) {
            f_contact = f->k_contact * depth + f->c_contact * (v - f->surface_rate);
            if (f_contact < 0.0) f_contact = 0.0;
        }
    } else {
        f_contact = f->k_contact * x + f->c_contact * v;
    }
    f_net = f_cyl + f_ext - f_contact - f->f_g * tanh(v * f->inv_vg) - f->c_g * v;
    if (x < f->x_min) {
        double fs = f->k_stop * (x - f->x_min) + f->c_stop * v;
        if (fs < 0.0) f_net -= fs;
    } else if (x > f->x_max) {
        double fs = f->k_stop * (x - f->x_max) + f->c_stop * v;
        if (fs > 0.0) f_net -= fs;
    }
    d[0] = dp;
    d[1] = drive - f->b * dp - f->c * p;
    d[2] = dpc;
    d[3] = v;
    d[4] = f_net * f->inv_m;
    d[5] = dz;
    *contact_force = f_contact;
    *cylinder_force = f_cyl;
}

/* _integrate: n RK4 substeps from the model's state; the valve bounds enforced after each */
static void integrate(const Rhs *f, const ModelData *m, double h, long long n, double drive, double f_ext,
                      double lo, double hi, double s[6]) {
    double dt = h / (double)n;
    double half = 0.5 * dt, sixth = dt / 6.0;
    double p = m->p, dp = m->dp, pc = m->pc, x = m->x, v = m->v, z = m->z;
    double k1[6], k2[6], k3[6], k4[6], unused_contact, unused_cylinder;
    long long k;
    for (k = 0; k < n; k++) {
        rhs(f, p, dp, pc, x, v, z, drive, f_ext, k1, &unused_contact, &unused_cylinder);
        rhs(f, p + half * k1[0], dp + half * k1[1], pc + half * k1[2],
            x + half * k1[3], v + half * k1[4], z + half * k1[5], drive, f_ext, k2, &unused_contact, &unused_cylinder);
        rhs(f, p + half * k2[0], dp + half * k2[1], pc + half * k2[2],
            x + half * k2[3], v + half * k2[4], z + half * k2[5], drive, f_ext, k3, &unused_contact, &unused_cylinder);
        rhs(f, p + dt * k3[0], dp + dt * k3[1], pc + dt * k3[2],
            x + dt * k3[3], v + dt * k3[4], z + dt * k3[5], drive, f_ext, k4, &unused_contact, &unused_cylinder);
        p += sixth * (k1[0] + 2.0 * (k2[0] + k3[0]) + k4[0]);
        dp += sixth * (k1[1] + 2.0 * (k2[1] + k3[1]) + k4[1]);
        pc += sixth * (k1[2] + 2.0 * (k2[2] + k3[2]) + k4[2]);
        x += sixth * (k1[3] + 2.0 * (k2[3] + k3[3]) + k4[3]);
        v += sixth * (k1[4] + 2.0 * (k2[4] + k3[4]) + k4[4]);
        z += sixth * (k1[5] + 2.0 * (k2[5] + k3[5]) + k4[5]);
        if (p <= lo) {
            p = lo;
            dp = py_max(dp, 0.0);
        } else if (p >= hi) {
            p = hi;
            dp = py_min(dp, 0.0);
        }
    }
    s[0] = p; s[1] = dp; s[2] = pc; s[3] = x; s[4] = v; s[5] = z;
}

/* _physical: finite and within reach of the device */
static int physical(const double s[6]) {
    int k;
    for (k = 0; k < 6; k++)
        if (!(s[k] - s[k] == 0.0)) return 0;
    return fabs(s[3]) < 1.0 && fabs(s[4]) < 100.0 && fabs(s[5]) < 1.0 && fabs(s[2]) < 1e3;
}

/* substeps: at most internal_step long, and short enough for the stiff bristles (NaN if the state is) */
static double substeps(const ModelInstance *comp, double h) {
    const ModelData *m = &comp->d.model;
    double n = ceil(h / PARAM_R(comp, internal_step) - 1e-9);
    double fc, stiff, bristles;
    if (!(n > 1.0)) n = 1.0;  /* max(1, n) */
    fc = PARAM_R(comp, f_c0) + PARAM_R(comp, mu_c) * fabs(PARAM_R(comp, area) * m->pc * BAR);
    stiff = h * PARAM_R(comp, sigma0) * fabs(m->v) / fc;
    bristles = ceil(stiff);
    if (bristles != bristles) return bristles;
    if (1000000.0 < bristles) bristles = 1000000.0;  /* min(ceil(stiff), 1_000_000) */
    return bristles > n ? bristles : n;             /* max(n, ...) */
}

/* SensorNoise.uniform: splitmix64, the top 53 bits as a double on [0, 1) */
static double noise_uniform(uint64_t *state) {
    uint64_t z;
    *state += UINT64_C(0x9E3779B97F4A7C15);
    z = *state;
    z = (z ^ (z >> 30)) * UINT64_C(0xBF58476D1CE4E5B9);
    z = (z ^ (z >> 27)) * UINT64_C(0x94D049BB133111EB);
    z = z ^ (z >> 31);
    return (double)(z >> 11) * (1.0 / 9007199254740992.0);
}

/* PneumaticPlantModel._draw_sensor_noise: new sensor errors (none, and no draw, with the noise off) */
static void draw_sensor_noise(ModelInstance *comp) {
    ModelData *m = &comp->d.model;
    if (PARAM_I(comp, sensor_noise) == SENSOR_NOISE_GAUSSIAN) {
        double u1 = noise_uniform(&m->noise_state);
        double u2 = noise_uniform(&m->noise_state);
        double radius = sqrt(-2.0 * log(1.0 - u1));
        double angle = 2.0 * PI_RAD * u2;
        m->pressure_error = PARAM_R(comp, pressure_noise) * (radius * cos(angle));
        m->force_error = PARAM_R(comp, force_noise) * (radius * sin(angle));
    } else {
        m->pressure_error = m->force_error = 0.0;
    }
}

/* the outputs from the same equations as the motion, with the sensor errors */
static void plant_outputs(ModelInstance *comp) {
    const ModelData *m = &comp->d.model;
    Rhs f;
    double d[6], contact, cylinder;
    rhs_bind(&f, comp);
    rhs(&f, m->p, m->dp, m->pc, m->x, m->v, m->z, 0.0, 0.0, d, &contact, &cylinder);
    VALUE_R(comp, force) = contact + m->force_error;
    VALUE_R(comp, cylinder_force) = cylinder;
    VALUE_R(comp, pressure) = m->p + m->pressure_error;
    VALUE_R(comp, position) = m->x;
}

/* PlantParams.problems */
static void plant_problems(const ModelInstance *comp, char *out, size_t size) {
    char a[REPR_LENGTH], b[REPR_LENGTH];
    if (VALUE_R(comp, u_min) >= VALUE_R(comp, u_max))
        fw_append(out, size, "parameter u_min = %s must be below u_max = %s", fw_repr(VALUE_R(comp, u_min), a),
                  fw_repr(VALUE_R(comp, u_max), b));
    if (VALUE_R(comp, p_min) >= VALUE_R(comp, p_supply))
        fw_append(out, size, "parameter p_min = %s must be below p_supply = %s", fw_repr(VALUE_R(comp, p_min), a),
                  fw_repr(VALUE_R(comp, p_supply), b));
    if (VALUE_R(comp, x_min) >= VALUE_R(comp, x_max))
        fw_append(out, size, "parameter x_min = %s must be below x_max = %s", fw_repr(VALUE_R(comp, x_min), a),
                  fw_repr(VALUE_R(comp, x_max), b));
    if (VALUE_I(comp, contact_mode) != CONTACT_MODE_WORKPIECE && VALUE_I(comp, contact_mode) != CONTACT_MODE_LOAD_CELL)
        fw_append(out, size, "parameter contact_mode = %d is not 0 (workpiece) or 1 (load_cell)",
                  (int)VALUE_I(comp, contact_mode));
    if (VALUE_I(comp, sensor_noise) != SENSOR_NOISE_OFF && VALUE_I(comp, sensor_noise) != SENSOR_NOISE_GAUSSIAN)
        fw_append(out, size, "parameter sensor_noise = %d is not 0 (off) or 1 (gaussian)",
                  (int)VALUE_I(comp, sensor_noise));
}

static int take_parameters(ModelInstance *comp, char *why, size_t size) {
    why[0] = '\0';
    fw_check_bounds(comp, GROUP_PlantParams, why, size);
    plant_problems(comp, why, size);
    if (why[0]) return 1;
    fw_apply_group(comp, GROUP_PlantParams);
    return 0;
}

/* equilibrium_pressure: p0 = (F_0 - m g cos(angle)) / (A 1e5), within the valve's range */
static double equilibrium_pressure(const ModelInstance *comp, double angle) {
    double p0 = (PARAM_R(comp, f_0) - (PARAM_R(comp, m0) + PARAM_R(comp, m_l)) * PARAM_R(comp, g) * cos(angle))
                / (PARAM_R(comp, area) * BAR);
    return py_min(py_max(p0, PARAM_R(comp, p_min)), PARAM_R(comp, p_supply));
}

FW_INTERNAL int model_start(ModelInstance *comp, char *why, size_t size) {
    ModelData *m = &comp->d.model;
    double angle = VALUE_R(comp, angle), surface_offset = VALUE_R(comp, surface_offset), p0;
    if (take_parameters(comp, why, size)) return 1;
    /* reset(angle, surface_offset): at rest, touching the work with zero force */
    memset(m, 0, sizeof *m);
    m->time = 0.0;
    m->x = PARAM_I(comp, contact_mode) == CONTACT_MODE_WORKPIECE ? surface_offset : 0.0;
    m->v = m->z = m->dp = 0.0;
    p0 = PARAM_B(comp, equilibrium_start) ? equilibrium_pressure(comp, angle) : PARAM_R(comp, initial_pressure);
    m->p = m->pc = p0;
    m->surface = surface_offset;
    m->surface_rate = 0.0;
    m->noise_state = (uint64_t)PARAM_I(comp, noise_seed);
    draw_sensor_noise(comp);
    plant_outputs(comp);
    return 0;
}

FW_INTERNAL int model_apply_params(ModelInstance *comp, char *why, size_t size) {
    return take_parameters(comp, why, size);
}

FW_INTERNAL void model_safe_outputs(ModelInstance *comp) {
    (void)comp;  /* the plant has no safe state of its own; its outputs keep their last values */
}

FW_INTERNAL FwStatus model_do_step(ModelInstance *comp, double current_time, double step_size) {
    ModelData *m = &comp->d.model;
    char why[MESSAGE_LENGTH] = "", t[REPR_LENGTH], a[REPR_LENGTH];
    double u, drive, f_ext, s[6], n, saved_surface, saved_surface_rate;
    long long substep_count;
    int attempt;
    Rhs f;
    if (fw_refuse_step(comp, step_size, why, sizeof why)) {
        fw_log(comp, FW_ERROR, "doStep at t = %s refused: %s", fw_repr(current_time, t), why);
        return FW_ERROR;
    }
    /* step(h, voltage, angle, surface_offset, disturbance_force, valve_disturbance) */
    u = py_min(py_max(VALUE_R(comp, voltage), PARAM_R(comp, u_min)), PARAM_R(comp, u_max));
    drive = PARAM_R(comp, a) * u - VALUE_R(comp, valve_disturbance);
    f_ext = (PARAM_R(comp, m0) + PARAM_R(comp, m_l)) * PARAM_R(comp, g) * cos(VALUE_R(comp, angle))
            + VALUE_R(comp, disturbance_force);
    n = substeps(comp, step_size);
    if (n != n) {
        char message[MESSAGE_LENGTH];
        snprintf(message, sizeof message, "doStep at t = %s failed: the plant state is not finite "
                 "(was an input not finite at initialization?)", fw_repr(current_time, t));
        fw_fail(comp, message);
        return FW_ERROR;
    }
    if (!(n <= MAX_SUBSTEPS)) {
        fw_log(comp, FW_ERROR, "doStep at t = %s refused: communication step %s s needs more than 1e9 RK4 "
               "substeps; the outputs hold their last values", fw_repr(current_time, t), fw_repr(step_size, a));
        return FW_ERROR;
    }
    saved_surface = m->surface;
    saved_surface_rate = m->surface_rate;
    m->surface_rate = (VALUE_R(comp, surface_offset) - m->surface) / step_size;
    m->surface = VALUE_R(comp, surface_offset);
    rhs_bind(&f, comp);
    substep_count = (long long)n;
    for (attempt = 0; attempt < 3; attempt++) {
        integrate(&f, m, step_size, substep_count, drive, f_ext, PARAM_R(comp, p_min), PARAM_R(comp, p_supply), s);
        if (physical(s)) break;
        substep_count *= 16;  /* a transient stiffer than the estimate: retry finer from the same start */
    }
    if (attempt == 3) {
        m->surface = saved_surface;  /* the state is left as it was */
        m->surface_rate = saved_surface_rate;
        fw_log(comp, FW_ERROR, "doStep at t = %s refused: the plant state diverged in a %s s step even with %lld "
               "substeps; the inputs are beyond the model's range; the outputs hold their last values",
               fw_repr(current_time, t), fw_repr(step_size, a), substep_count / 16);
        return FW_ERROR;
    }
    m->p = s[0]; m->dp = s[1]; m->pc = s[2]; m->x = s[3]; m->v = s[4]; m->z = s[5];
    m->time += step_size;
    draw_sensor_noise(comp);
    plant_outputs(comp);
    return FW_OK;
}
