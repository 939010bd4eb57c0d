/* controller_model.c: the GrindingController C twin, equation for equation.
 *
 * planner (fmu_src/controller/planner.py):
 *     F_p,ref = F_plan - m g cos(angle) + f_hat + trim  (cos(angle) = 1 with angle_compensation off),   p_ref = clamp(H^-1(F_p,ref), p_min, p_max)
 * with H^-1 the static line (F + F_0)/(A 1e5) or the baked PI / RBF-PI / dRNN-PI model;
 * the reference shaped by two followers of bounded rate and acceleration (the shaped
 * reference, and the planned force F_plan with the lead), the guide friction in the
 * direction of the shaped reference, and the force trim (a PI on the low-passed error
 * between the shaped reference and the measured force); every memory starts from the
 * plant's measured force and pressure;
 * tracker (fmu_src/controller/trackers.py): the 2-DOF PSMC (default), PID, PD or the classic PSMC;
 * FMI behaviour (fmu_src/controller/slave.py): a step of n T runs n samples with the
 * inputs held; a bad step is refused with the voltage held.
 *
 * Every expression keeps the operation order of the Python code (Python evaluates
 * a + b + c as (a + b) + c), so with -ffp-contract=off the results are the Python
 * twin's, bit for bit.
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#define PLANNER_DEFINE_TABLES  /* the baked planner's arrays, from planner_data.h */
#include "framework.h"

#define PI_RAD 3.141592653589793        /* math.pi */
#define MAX_SAMPLES_PER_STEP 1e15       /* a longer step is refused instead of run for ages */

enum { WARN_FORCE_REF = 0, WARN_PRESSURE = 1, WARN_ADAPTATION = 2 };

/* Python's max(a, b) and min(a, b): the first argument unless the second is strictly beyond it */
static double py_max(double a, double b) { return b > a ? b : a; }
static double py_min(double a, double b) { return b < a ? b : a; }
/* trackers._clamp */
static double clamp(double value, double lo, double hi) { return value < lo ? lo : value > hi ? hi : value; }

/* ============================================================ hysteresis.py */

static int n_operators(const Inverse *inv) { return inv->kind == INVERSE_STATIC ? 0 : PLANNER_N; }

/* _rest_unit: root of h - tanh(a + alpha h + beta) between 0 and the sign of tanh(a + beta) */
static double rest_unit(double a, double alpha, double beta) {
    double t0 = tanh(a + 0.0 + beta), lo, hi, h;
    int k;
    if (t0 == 0.0) return 0.0;
    if (t0 > 0.0) { lo = 0.0; hi = 1.0; } else { lo = -1.0; hi = 0.0; }
    h = t0;
    for (k = 0; k < 200; k++) {
        double t = tanh(a + alpha * h + beta);
        double g = h - t, dg, h_new;
        if (g == 0.0) return h;
        if (g < 0.0) lo = h; else hi = h;
        dg = 1.0 - alpha * (1.0 - t * t);
        h_new = dg > 0.0 ? h - g / dg : lo;
        if (!(lo < h_new && h_new < hi)) h_new = 0.5 * (lo + hi);
        if (h_new == h || fabs(h_new - h) <= 1e-17 + 2.2e-16 * fabs(h)) return h_new;
        h = h_new;
    }
    return h;
}

/* HysteresisModel.reset (and DRNNPIModel.reset): the input at rest at v0 forever */
static int inverse_reset(Inverse *inv, double v0, char *why, size_t size) {
    int i, j;
    char a[REPR_LENGTH];
    if (v0 - v0 != 0.0) {
        snprintf(why, size, "input v0 = %s is not finite", fw_repr(v0, a));
        return 0;
    }
    for (i = 0; i < n_operators(inv); i++) inv->y[i] = v0;
    inv->v_prev = v0;
    inv->started = 1;
    if (inv->kind == INVERSE_BAKED && PLANNER_MODEL == PLANNER_DRNN_PI) {
        double x0 = (inv->v_prev - PLANNER_INPUT_OFFSET) / PLANNER_INPUT_SCALE;
        for (j = 0; j < PLANNER_M; j++)
            inv->h[j] = rest_unit(PLANNER_W_HX[j][0] * x0 + PLANNER_W_HX[j][1] * 0.0, PLANNER_ALPHA[j], PLANNER_BETA[j]);
    }
    return 1;
}

/* HysteresisModel._update_plays */
static void update_plays(Inverse *inv, double v) {
    int i;
    for (i = 0; i < n_operators(inv); i++) {
        double r = PLANNER_THRESHOLDS[i];
        double hi = v + r, lo, yi = inv->y[i];
        if (yi > hi) yi = hi;
        lo = v - r;
        if (yi < lo) yi = lo;
        inv->y[i] = yi;
    }
}

/* HysteresisModel.step: one sample, force v [N] -> pressure [bar]; 0 (why set) if v0 is not finite */
static int inverse_step(Inverse *inv, double v, double *out, char *why, size_t size) {
    double acc = 0.0;
    int i, j;
    if (!inv->started && !inverse_reset(inv, v, why, size)) return 0;
    if (inv->kind == INVERSE_STATIC || PLANNER_MODEL == PLANNER_PI) {
        inv->v_prev = v;
        update_plays(inv, v);
        for (i = 0; i < n_operators(inv); i++) acc += inv->pi_w[i] * inv->y[i];
        *out = inv->w0 * v + acc + inv->bias;
    } else if (PLANNER_MODEL == PLANNER_RBF_PI) {
        double rate = (v - inv->v_prev) / PLANNER_SAMPLE_PERIOD;
        inv->v_prev = v;
        for (j = 0; j < PLANNER_J; j++) {
            double z = (rate - PLANNER_CENTERS[j]) / PLANNER_WIDTH;
            inv->phi[j] = exp(-(z * z));
        }
        update_plays(inv, v);
        for (i = 0; i < PLANNER_N; i++) {
            double s = 0.0;
            for (j = 0; j < PLANNER_J; j++) s += PLANNER_RBF_W[i][j] * inv->phi[j];
            acc += (s + inv->pi_w[i]) * inv->y[i];
        }
        *out = inv->w0 * v + acc + inv->bias;
    } else {  /* PLANNER_DRNN_PI: the RBF-PI's rate weights (PLANNER_RBF_W = V) plus the recurrent correction */
        double rate = (v - inv->v_prev) / PLANNER_SAMPLE_PERIOD;
        double x0 = (v - PLANNER_INPUT_OFFSET) / PLANNER_INPUT_SCALE;
        double x1 = rate / PLANNER_RATE_SCALE;
        inv->v_prev = v;
        for (j = 0; j < PLANNER_J; j++) {
            double z = (rate - PLANNER_CENTERS[j]) / PLANNER_WIDTH;
            inv->phi[j] = exp(-(z * z));
        }
        for (j = 0; j < PLANNER_M; j++)
            inv->h[j] = tanh(PLANNER_W_HX[j][0] * x0 + PLANNER_W_HX[j][1] * x1 + PLANNER_ALPHA[j] * inv->h[j]
                             + PLANNER_BETA[j]);
        update_plays(inv, v);
        for (i = 0; i < PLANNER_N; i++) {
            double s = 0.0;
            for (j = 0; j < PLANNER_J; j++) s += PLANNER_RBF_W[i][j] * inv->phi[j];
            for (j = 0; j < PLANNER_M; j++) s += PLANNER_W[i][j] * inv->h[j];
            acc += (s + inv->pi_w[i]) * inv->y[i];
        }
        *out = inv->w0 * v + acc + inv->bias;
    }
    return 1;
}

/* HysteresisModel.rest_at: the output at rest at v0 with the play memory of a last reversal at v0 + d */
static double rest_output(const Inverse *rest, double v0, double d) {
    Inverse probe = *rest;
    double out = 0.0;
    char unused[128];
    int i;
    for (i = 0; i < n_operators(&probe); i++) {
        double r = PLANNER_THRESHOLDS[i];
        probe.y[i] = v0 + (d > r ? r : d < -r ? -r : d);
    }
    inverse_step(&probe, v0, &out, unused, sizeof unused);  /* started: it cannot fail */
    return out;
}

/* HysteresisModel.rest_at: rest at v0 with the play memory whose output is nearest y0; 0 (why set) if not finite */
static int inverse_rest_at(Inverse *inv, double v0, double y0, char *why, size_t size) {
    Inverse rest;
    double at_zero, closest = 0.0, closest_miss, crossing = 0.0, best, side;
    int has_crossing = 0, i, s;
    char a[REPR_LENGTH];
    if (!inverse_reset(inv, v0, why, size)) return 0;
    v0 = inv->v_prev;
    if (y0 - y0 != 0.0) {
        snprintf(why, size, "input y0 = %s is not finite", fw_repr(y0, a));
        return 0;
    }
    rest = *inv;
    at_zero = rest_output(&rest, v0, 0.0);
    closest_miss = fabs(at_zero - y0);
    for (s = 0; s < 2; s++) {
        double d0 = 0.0, y_0 = at_zero, r0 = 0.0;
        side = s == 0 ? 1.0 : -1.0;
        while (closest_miss > 0.0) {  /* walk the corners of this side outward */
            double r1 = -1.0, d1, y_1, miss;
            for (i = 0; i < n_operators(inv); i++) {  /* the next larger threshold */
                double r = PLANNER_THRESHOLDS[i];
                if (r > r0 && (r1 < 0.0 || r < r1)) r1 = r;
            }
            if (r1 < 0.0) break;
            d1 = side * r1;
            y_1 = rest_output(&rest, v0, d1);
            if ((y_0 - y0) * (y_1 - y0) <= 0.0) {
                double d = d0 + (y0 - y_0) * (d1 - d0) / (y_1 - y_0);
                if (!has_crossing || fabs(d) < fabs(crossing)) crossing = d;
                has_crossing = 1;
                break;
            }
            miss = fabs(y_1 - y0);
            if (miss < closest_miss) {
                closest = d1;
                closest_miss = miss;
            }
            d0 = d1;
            y_0 = y_1;
            r0 = r1;
        }
    }
    best = has_crossing ? crossing : closest;
    *inv = rest;
    for (i = 0; i < n_operators(inv); i++) {
        double r = PLANNER_THRESHOLDS[i];
        inv->y[i] = v0 + (best > r ? r : best < -r ? -r : best);
    }
    return 1;
}

/* ============================================================ adaptation.py */

enum { FAULT_NONE = 0, FAULT_NOT_FINITE = 1, FAULT_JUMP = 2, FAULT_STUCK = 3 };
/* adaptation.FAULT_TEXT, formats of the fault's threshold (extra arguments are ignored) */
static const char *const FAULT_TEXT[] = {"", "is not finite", "jumped by more than %g N in one sample",
                                         "is stuck while the pressure moved by more than %g bar"};

/* len(linear_weights()): w0, the PI weights, the bias */
static int n_weights(const Inverse *inv) { return n_operators(inv) + 2; }

/* HysteresisModel.set_linear_weights */
static void set_linear_weights(Inverse *inv, const double *w) {
    int i, n = n_operators(inv);
    inv->w0 = w[0];
    for (i = 0; i < n; i++) inv->pi_w[i] = w[1 + i];
    inv->bias = w[n + 1];
}

/* Adaptation.reset: the shipped weights, no fault, no plan yet */
static void adaptation_reset(Adaptation *a, Inverse *inv) {
    int L = n_weights(inv);
    memcpy(a->weights, a->shipped, L * sizeof(double));
    memcpy(a->good, a->shipped, L * sizeof(double));
    memcpy(a->good_prev, a->shipped, L * sizeof(double));
    set_linear_weights(inv, a->weights);
    memset(a->history, 0, sizeof a->history);
    a->head = a->filled = 0;
    a->force_prev = a->pressure_prev = NAN;
    a->pressure_moved = 0.0;
    a->fault = FAULT_NONE;
    a->samples = a->updates = 0;
}

/* Adaptation.remember: the regressor and the unclamped plan of the sample just planned */
static void adaptation_remember(Adaptation *a, const Inverse *inv, double planned) {
    int i, n = n_operators(inv);
    double *row = a->history[a->head];
    row[0] = inv->v_prev;
    for (i = 0; i < n; i++) row[1 + i] = inv->y[i];
    row[n + 1] = 1.0;
    row[n + 2] = planned;
    a->head = (a->head + 1) % (int)ADAPT_MAX_DELAY;
    a->filled = a->filled + 1 < (int)ADAPT_MAX_DELAY ? a->filled + 1 : (int)ADAPT_MAX_DELAY;
}

/* Adaptation._check: the fault the force measurement shows now */
static int adaptation_check(Adaptation *a, double force, double pressure, double contact) {
    double prev = a->force_prev;
    if (!(force - force == 0.0 && pressure - pressure == 0.0)) return FAULT_NOT_FINITE;
    if (prev == prev) {
        if (fabs(force - prev) > ADAPT_FORCE_JUMP && force > contact && prev > contact) return FAULT_JUMP;
        if (force == prev && force > contact) {
            a->pressure_moved += fabs(pressure - a->pressure_prev);
            if (a->pressure_moved > ADAPT_STUCK_PRESSURE) return FAULT_STUCK;
        } else {
            a->pressure_moved = 0.0;
        }
    }
    return FAULT_NONE;
}

/* Adaptation.update: one sample of the law, before the planner plans */
static void adaptation_update(ModelInstance *comp, double force, double pressure, double error, int valve_free,
                             double T) {
    ModelData *m = &comp->d.model;
    Adaptation *a = &m->adaptation;
    Inverse *inv = &m->inverse;
    int fault, i, L = n_weights(inv), delay, n = n_operators(inv);
    double *w = a->weights, *w0 = a->shipped, *reg = NULL;
    double dead = PARAM_R(comp, adaptation_deadzone), e_force, k_force, leak, bound, bias_bound, wi;
    double p_min = PARAM_R(comp, p_min), p_max = PARAM_R(comp, p_max);
    if (a->fault) return;
    fault = adaptation_check(a, force, pressure, PARAM_R(comp, adaptation_min_force));
    a->force_prev = force;
    a->pressure_prev = pressure;
    if (fault) {
        a->fault = fault;
        memcpy(a->weights, a->good_prev, L * sizeof(double));
        set_linear_weights(inv, a->weights);
        return;
    }
    delay = (int)nearbyint(PARAM_R(comp, lead_time) / T);  /* Python's round(): half to even */
    delay = delay < 1 ? 1 : delay > (int)ADAPT_MAX_DELAY ? (int)ADAPT_MAX_DELAY : delay;
    if (delay <= a->filled)
        reg = a->history[((a->head - delay) % (int)ADAPT_MAX_DELAY + (int)ADAPT_MAX_DELAY) % (int)ADAPT_MAX_DELAY];
    e_force = error - py_min(py_max(error, -dead), dead);
    k_force = 1.0 / (PARAM_R(comp, area) * BAR);
    if (reg != NULL && e_force != 0.0 && valve_free && force > PARAM_R(comp, adaptation_min_force)
        && p_min < reg[n + 2] && reg[n + 2] < p_max) {
        double e_p = k_force * e_force, s = ADAPT_FORCE_SCALE, norm = 1.0, g;
        for (i = 0; i < L - 1; i++) norm += (reg[i] / s) * (reg[i] / s);
        g = T * PARAM_R(comp, adaptation_gain) * e_p / norm;
        for (i = 0; i < L - 1; i++) w[i] += g * reg[i] / (s * s);
        w[L - 1] += g;
        a->updates += 1;
    }
    leak = T * PARAM_R(comp, adaptation_leakage);
    bound = PARAM_R(comp, adaptation_bound) * k_force;
    for (i = 0; i < L - 1; i++) {
        wi = w[i] - leak * (w[i] - w0[i]);
        w[i] = py_min(py_max(wi, w0[i] - bound), w0[i] + bound);
    }
    bias_bound = PARAM_R(comp, adaptation_bound) * (p_max - p_min);
    wi = w[L - 1] - leak * (w[L - 1] - w0[L - 1]);
    w[L - 1] = py_min(py_max(wi, w0[L - 1] - bias_bound), w0[L - 1] + bias_bound);
    set_linear_weights(inv, w);
    a->samples += 1;
    if (a->samples >= (int)ADAPT_SNAPSHOT_SAMPLES) {
        a->samples = 0;
        memcpy(a->good_prev, a->good, L * sizeof(double));
        memcpy(a->good, w, L * sizeof(double));
    }
}

/* ============================================================ planner.py */

/* hysteresis.play: one sample of the play operator */
static double play(double v, double y_prev, double r) {
    double hi = v + r, y = y_prev > hi ? hi : y_prev, lo = v - r;
    return y < lo ? lo : y;
}

/* ForcePlanner.cylinder_force_for: force_ref - mass g cos(angle) + friction_estimate, mass = m0 + m_l;
 * cos(angle) is 1 with the angle compensation off */
static double cylinder_force_for(const ModelInstance *comp, double force_ref, double angle) {
    double cos_angle = PARAM_B(comp, angle_compensation) ? cos(angle) : 1.0;
    return force_ref - (PARAM_R(comp, m0) + PARAM_R(comp, m_l)) * PARAM_R(comp, g) * cos_angle
           + PARAM_R(comp, friction_estimate);
}

/* planner.CREEP: the least speed of the shaper's approach, as a fraction of its rate bound */
#define CREEP 1e-3

/* planner.follow: one sample of the reference shaper */
static void follow(double target, double target_prev, double rate, double *shaped, double *shaped_rate,
                   double rate_limit, double time_constant, double T) {
    double behind = target_prev - *shaped;
    double a = rate_limit * T / time_constant;
    double creep = CREEP * rate_limit;
    double feedforward, approach, wanted, v;
    if (fabs(behind) <= creep * T && -rate_limit <= rate && rate <= rate_limit && -a <= rate - *shaped_rate
        && rate - *shaped_rate <= a) {
        *shaped = target;
        *shaped_rate = rate;
        return;
    }
    feedforward = py_min(py_max(rate, -rate_limit), rate_limit);
    approach = behind / (time_constant + T);
    if (fabs(approach) < creep) /* the last stretch at the creep speed, never past the reference */
        approach = copysign(py_min(creep, fabs(behind) / T), behind);
    wanted = py_min(py_max(feedforward + approach, -rate_limit), rate_limit);
    v = *shaped_rate + py_min(py_max(wanted - *shaped_rate, -a), a);
    *shaped = *shaped + T * v;
    *shaped_rate = v;
}

/* ForcePlanner.start: every memory from the plant's measured force and pressure; 0 (why set) if not finite */
static int planner_start(ModelInstance *comp, double angle, double force, double pressure, char *why, size_t size) {
    ModelData *m = &comp->d.model;
    m->shaped = m->planned = m->target_prev = m->force_ref_prev = m->direction_play = force;
    m->shaped_rate = m->planned_rate = 0.0;
    m->error_filtered = m->error_filtered2 = m->trim = m->integral = 0.0;
    if (!inverse_rest_at(&m->inverse, cylinder_force_for(comp, force, angle), pressure, why, size)) return 0;
    m->planner_started = 1;
    return 1;
}

/* ForcePlanner.step: the desired pressure [bar]; 0 (why set) if the inverse refuses its input */
static int planner_step(ModelInstance *comp, double force_ref, double angle, double force, double pressure, double T,
                        int valve_free, char *why, size_t size) {
    ModelData *m = &comp->d.model;
    double p, rate, lead, target, direction, c, x;
    if (!m->planner_started && !planner_start(comp, angle, force, pressure, why, size)) return 0;
    rate = (force_ref - m->force_ref_prev) / T;
    lead = py_min(py_max(PARAM_R(comp, lead_time) * rate, -PARAM_R(comp, lead_limit)), PARAM_R(comp, lead_limit));
    target = force_ref + lead;
    if (PARAM_B(comp, paper_configuration)) {  /* the reference as it comes */
        m->shaped = force_ref;
        m->shaped_rate = rate;
        m->planned = target;
        m->planned_rate = rate;
    } else {
        double R = PARAM_R(comp, force_rate_limit), tau = PARAM_R(comp, force_time_constant);
        follow(force_ref, m->force_ref_prev, rate, &m->shaped, &m->shaped_rate, R, tau, T);
        follow(target, m->target_prev, rate, &m->planned, &m->planned_rate, R, tau, T);
    }
    m->force_ref_prev = force_ref;
    m->target_prev = target;
    m->direction_play = play(m->shaped, m->direction_play, PARAM_R(comp, friction_band));
    x = (m->shaped - m->direction_play) / PARAM_R(comp, friction_band);
    direction = x * (1.5 - 0.5 * x * x);  /* smoothstep: the turn-over starts and ends at zero rate */
    c = T / (PARAM_R(comp, force_filter_time) + T);
    m->error_filtered += c * (m->shaped - force - m->error_filtered);
    m->error_filtered2 += c * (m->error_filtered - m->error_filtered2);
    if (PARAM_B(comp, planner_adaptation))  /* the plan is what it is meant to be only while the shaper passes the reference */
        adaptation_update(comp, force, pressure, m->error_filtered2, valve_free && m->shaped == force_ref, T);
    if (!PARAM_B(comp, paper_configuration)) {
        double error = m->error_filtered2, band = PARAM_R(comp, force_trim_band);
        double dead = PARAM_R(comp, force_trim_deadband);
        x = error / band;
        if (PARAM_R(comp, force_trim_gain) > 0.0 && fabs(error) > dead && error * (force_ref - m->shaped) <= 0.0) {
            double weight = (1.0 - (dead / error) * (dead / error)) / ((1.0 + x * x) * (1.0 + x * x));
            double integral = m->integral + T * PARAM_R(comp, force_trim_gain) * weight * error;
            m->integral = py_min(py_max(integral, -PARAM_R(comp, trim_limit)), PARAM_R(comp, trim_limit));
        }
        m->trim = m->integral + PARAM_R(comp, force_trim_kp) * band * tanh(x);
    } else {
        m->trim = 0.0;
    }
    m->cylinder_force_ref = cylinder_force_for(comp, m->planned, angle) + PARAM_R(comp, guide_friction) * direction
                            + m->trim;
    if (!inverse_step(&m->inverse, m->cylinder_force_ref, &p, why, size)) return 0;
    adaptation_remember(&m->adaptation, &m->inverse, p);
    m->pressure_ref = py_min(py_max(p, PARAM_R(comp, p_min)), PARAM_R(comp, p_max));
    return 1;
}

/* ============================================================ trackers.py */

static double holding_voltage(const ModelInstance *comp, double p) { return p / PARAM_R(comp, valve_gain); }

static void tracker_start(ModelInstance *comp, double p_ref, double p) {
    ModelData *m = &comp->d.model;
    switch (PARAM_I(comp, tracker)) {
    case TRACKER_PSMC:
        m->e_prev = m->a1 = m->a2 = 0.0;
        m->p_prev = m->r = p;
        break;
    case TRACKER_CLASSIC_PSMC:
        m->e_prev = p_ref - p;
        m->a1 = m->a2 = holding_voltage(comp, p) / PARAM_R(comp, classic_ki);
        break;
    case TRACKER_PID: {
        double u0;
        m->e_prev = p_ref - p;
        u0 = holding_voltage(comp, p);
        if (PARAM_R(comp, pid_ki) > 0.0) { m->integral_pid = u0 / PARAM_R(comp, pid_ki); m->offset = 0.0; }
        else { m->integral_pid = 0.0; m->offset = u0; }
        break;
    }
    default:  /* TRACKER_PD */
        m->e_prev = p_ref - p;
        break;
    }
}

/* PSMC._update: the two-degree-of-freedom PSMC */
static double psmc_update(ModelInstance *comp, double p_ref, double p) {
    ModelData *m = &comp->d.model;
    double T = PARAM_R(comp, T), lam = PARAM_R(comp, lambda), kp = PARAM_R(comp, kp), ki = PARAM_R(comp, ki);
    double lead = PARAM_R(comp, tau_lead) / PARAM_R(comp, valve_gain);
    double k = PARAM_R(comp, kd) + lead;
    double den = k + kp * T + ki * T * T;
    double step = PARAM_R(comp, rate_limit) * T;
    double r = m->r + clamp(p_ref - m->r, -step, step);
    double e = r - p;
    double sigma = e + lam * (e - m->e_prev) / T;
    double q = lead * T * (p - m->p_prev);
    double a_star = (T * T * sigma + (T + 2.0 * lam) * m->a1 - lam * m->a2) / (lam + T);
    double f_star = (den * a_star - (2.0 * k + kp * T) * m->a1 + k * m->a2 + q) / (T * T);
    double tau = clamp(f_star, -PARAM_R(comp, F), PARAM_R(comp, F));
    double a = (T * T * tau + (2.0 * k + kp * T) * m->a1 - k * m->a2 - q) / den;
    double proxy = p + (a - m->a1) / T;
    m->a2 = m->a1;
    m->a1 = a;
    m->e_prev = e;
    m->p_prev = p;
    m->r = r;
    return clamp(proxy / PARAM_R(comp, valve_gain) + tau, PARAM_R(comp, u_min), PARAM_R(comp, u_max));
}

/* ClassicPSMC._update: Kikuuwe's discrete PSMC without feedforward */
static double classic_psmc_update(ModelInstance *comp, double p_ref, double p) {
    ModelData *m = &comp->d.model;
    double T = PARAM_R(comp, T), lam = PARAM_R(comp, classic_lambda), kp = PARAM_R(comp, classic_kp);
    double ki = PARAM_R(comp, classic_ki), kd = PARAM_R(comp, classic_kd);
    double e = p_ref - p;
    double sigma = e + lam * (e - m->e_prev) / T;
    double lt = (lam + T) * T;
    double f_star = ((kd + kp * T + ki * T * T) / (lam + T) * sigma
                     + (kp * lam - kd + ki * T * (2.0 * lam + T)) / lt * m->a1
                     - (kp * lam - kd + ki * lam * T) / lt * m->a2);
    double tau = clamp(f_star, -PARAM_R(comp, classic_F), PARAM_R(comp, classic_F));
    double a = ((2.0 * kd + kp * T) * m->a1 - kd * m->a2 + T * T * tau) / (kd + kp * T + ki * T * T);
    m->a2 = m->a1;
    m->a1 = a;
    m->e_prev = e;
    return clamp(tau, PARAM_R(comp, u_min), PARAM_R(comp, u_max));
}

static double pid_update(ModelInstance *comp, double p_ref, double p) {
    ModelData *m = &comp->d.model;
    double kp = PARAM_R(comp, pid_kp), ki = PARAM_R(comp, pid_ki), kd = PARAM_R(comp, pid_kd);
    double T = PARAM_R(comp, T);
    double e = p_ref - p;
    double integral = m->integral_pid + T * e;
    double u = m->offset + kp * e + ki * integral + kd * (e - m->e_prev) / T;
    if ((u > PARAM_R(comp, u_max) && e > 0.0) || (u < PARAM_R(comp, u_min) && e < 0.0)) {
        integral = m->integral_pid;
        u = m->offset + kp * e + ki * integral + kd * (e - m->e_prev) / T;
    }
    m->integral_pid = integral;
    m->e_prev = e;
    return clamp(u, PARAM_R(comp, u_min), PARAM_R(comp, u_max));
}

static double pd_update(ModelInstance *comp, double p_ref, double p) {
    ModelData *m = &comp->d.model;
    double e = p_ref - p;
    double u = holding_voltage(comp, p_ref) + PARAM_R(comp, pd_kp) * e
               + PARAM_R(comp, pd_kd) * (e - m->e_prev) / PARAM_R(comp, T);
    m->e_prev = e;
    return clamp(u, PARAM_R(comp, u_min), PARAM_R(comp, u_max));
}

/* Tracker.step */
static double tracker_step(ModelInstance *comp, double p_ref, double p) {
    ModelData *m = &comp->d.model;
    if (!m->tracker_started) {
        tracker_start(comp, p_ref, p);
        m->tracker_started = 1;
    }
    switch (PARAM_I(comp, tracker)) {
    case TRACKER_PSMC: m->tracker_voltage = psmc_update(comp, p_ref, p); break;
    case TRACKER_PID: m->tracker_voltage = pid_update(comp, p_ref, p); break;
    case TRACKER_CLASSIC_PSMC: m->tracker_voltage = classic_psmc_update(comp, p_ref, p); break;
    default: m->tracker_voltage = pd_update(comp, p_ref, p); break;
    }
    return m->tracker_voltage;
}

/* ============================================================ parameters */

/* TrackerParams.problems */
static void tracker_problems(const ModelInstance *comp, char *out, size_t size) {
    char a[REPR_LENGTH], b[REPR_LENGTH];
    int tracker = VALUE_I(comp, tracker);
    if (VALUE_R(comp, u_min) >= VALUE_R(comp, u_max))
        fw_append(out, size, "parameter u_min = %s must be below u_max = %s", fw_repr(VALUE_R(comp, u_min), a),
                  fw_repr(VALUE_R(comp, u_max), b));
    if (!(0 <= tracker && tracker < ENUM_COUNT_tracker))
        fw_append(out, size, "parameter tracker = %d is not one of %s", tracker, ENUM_CHOICES_tracker);
    else if (tracker == TRACKER_CLASSIC_PSMC && VALUE_R(comp, classic_ki) <= 0.0)
        fw_append(out, size, "parameter classic_ki = %s must be positive for the classic PSMC "
                  "(its proxy holds the voltage)", fw_repr(VALUE_R(comp, classic_ki), a));
    else if (tracker == TRACKER_PSMC && VALUE_R(comp, kp) == 0.0 && VALUE_R(comp, ki) == 0.0
             && VALUE_R(comp, kd) == 0.0 && VALUE_R(comp, tau_lead) == 0.0)
        fw_append(out, size, "parameters kp, ki, kd and tau_lead are all 0: the PSMC's proxy is tied to nothing");
}

/* PlannerParams.problems */
static void planner_problems(const ModelInstance *comp, char *out, size_t size) {
    char a[REPR_LENGTH], b[REPR_LENGTH];
    if (VALUE_R(comp, p_min) >= VALUE_R(comp, p_max))
        fw_append(out, size, "parameter p_min = %s must be below p_max = %s", fw_repr(VALUE_R(comp, p_min), a),
                  fw_repr(VALUE_R(comp, p_max), b));
}

/* SpecSlave.params_of for each dataclass in turn: check, then take over; 1 (why set) at the first bad group */
static int take_parameters(ModelInstance *comp, char *why, size_t size) {
    why[0] = '\0';
    fw_check_bounds(comp, GROUP_TrackerParams, why, size);
    tracker_problems(comp, why, size);
    if (why[0]) return 1;
    fw_check_bounds(comp, GROUP_PlannerParams, why, size);
    planner_problems(comp, why, size);
    if (why[0]) return 1;
    fw_apply_group(comp, GROUP_TrackerParams);  /* both groups or neither, as the Python twin */
    fw_apply_group(comp, GROUP_PlannerParams);
    return 0;
}

/* ============================================================ hooks */

FW_INTERNAL int model_start(ModelInstance *comp, char *why, size_t size) {
    ModelData *m = &comp->d.model;
    const char *name = VALUE_S(comp, planner_model);
    int kind;
    ModelData saved;
    if (name[0] == '\0') {
        kind = INVERSE_STATIC;
    } else if (PLANNER_BAKED && strcmp(name, PLANNER_NAME) == 0) {
        kind = INVERSE_BAKED;
    } else {
        snprintf(why, size, "parameter planner_model = '%s': no planner model of that name is baked into "
                 "this FMU (%s%s%s; empty = the static line)", name, PLANNER_BAKED ? "it has '" : "it has none",
                 PLANNER_BAKED ? PLANNER_NAME : "", PLANNER_BAKED ? "'" : "");
        return 1;
    }
    if (take_parameters(comp, why, size)) return 1;
    /* GrindingControllerModel(...): a fresh planner and tracker */
    memset(m, 0, sizeof *m);
    m->inverse.kind = kind;
    if (kind == INVERSE_STATIC) {  /* static_inverse(area, f_0) */
        m->adaptation.shipped[0] = 1.0 / (PARAM_R(comp, area) * BAR);
        m->adaptation.shipped[1] = PARAM_R(comp, f_0) / (PARAM_R(comp, area) * BAR);
    } else {  /* the baked model's linear_weights() */
        int i;
        m->adaptation.shipped[0] = PLANNER_W0;
        for (i = 0; i < PLANNER_N; i++)
            m->adaptation.shipped[1 + i] = PLANNER_MODEL == PLANNER_PI ? PLANNER_WEIGHTS[i]
                                           : PLANNER_MODEL == PLANNER_RBF_PI ? PLANNER_C[i] : PLANNER_B_G[i];
        m->adaptation.shipped[PLANNER_N + 1] = PLANNER_BIAS;
    }
    adaptation_reset(&m->adaptation, &m->inverse);
    /* _initial_outputs: the plan for the current inputs, then the planner as it was */
    saved = *m;
    if (!planner_step(comp, VALUE_R(comp, force_ref), VALUE_R(comp, angle), VALUE_R(comp, force),
                      VALUE_R(comp, pressure), PARAM_R(comp, T), 1, why, size))
        return 1;
    VALUE_R(comp, pressure_ref) = m->pressure_ref;
    VALUE_R(comp, cylinder_force_ref) = m->cylinder_force_ref;
    *m = saved;
    VALUE_R(comp, voltage) = py_min(py_max(holding_voltage(comp, VALUE_R(comp, pressure)), PARAM_R(comp, u_min)),
                                    PARAM_R(comp, u_max));
    return 0;
}

FW_INTERNAL int model_apply_params(ModelInstance *comp, char *why, size_t size) {
    return take_parameters(comp, why, size);
}

FW_INTERNAL void model_safe_outputs(ModelInstance *comp) {
    VALUE_R(comp, voltage) = MIN_voltage;  /* the valve vents, the tool backs off */
}

FW_INTERNAL FwStatus model_do_step(ModelInstance *comp, double current_time, double step_size) {
    ModelData *m = &comp->d.model;
    char why[MESSAGE_LENGTH] = "", t[REPR_LENGTH], a[REPR_LENGTH], b[REPR_LENGTH], c[REPR_LENGTH];
    double period = PARAM_R(comp, T), n, k, force_ref, pressure, angle, force, voltage = 0.0;
    double lo = PARAM_R(comp, p_min), hi = PARAM_R(comp, p_max);
    int refused = fw_refuse_step(comp, step_size, why, sizeof why);
    n = nearbyint(step_size / period);  /* Python's round(): half to even */
    if (!refused && (n < 1.0 || fabs(step_size - n * period) > STEP_TOLERANCE * step_size)) {
        snprintf(why, sizeof why, "communication step %s s is not a positive multiple of the controller period T = %s s",
                 fw_repr(step_size, a), fw_repr(period, b));
        refused = 1;
    }
    if (!refused && !(n <= MAX_SAMPLES_PER_STEP)) {
        snprintf(why, sizeof why, "communication step %s s is more than 1e15 controller periods",
                 fw_repr(step_size, a));
        refused = 1;
    }
    if (!refused && !(-PI_RAD <= VALUE_R(comp, angle) && VALUE_R(comp, angle) <= PI_RAD)) {
        snprintf(why, sizeof why, "input angle = %s rad is outside [-pi, pi] (degrees given for radians?)",
                 fw_repr(VALUE_R(comp, angle), a));
        refused = 1;
    }
    if (refused) {
        fw_log(comp, FW_ERROR, "doStep at t = %s refused: %s; voltage held at %s V", fw_repr(current_time, t), why,
               fw_repr(VALUE_R(comp, voltage), a));
        return FW_ERROR;
    }
    /* _plausible: force_ref and pressure clamped, with a warning per episode */
    force_ref = VALUE_R(comp, force_ref);
    pressure = VALUE_R(comp, pressure);
    if (force_ref < 0.0) {
        fw_warn_once(comp, WARN_FORCE_REF, "t = %s: input force_ref = %s N is negative (a contact force cannot pull); "
                     "using 0 N", fw_repr(current_time, t), fw_repr(force_ref, a));
        force_ref = 0.0;
    } else {
        fw_clear_warning(comp, WARN_FORCE_REF);
    }
    if (!(lo <= pressure && pressure <= hi)) {
        fw_warn_once(comp, WARN_PRESSURE, "t = %s: input pressure = %s bar is outside the valve range [%s, %s] bar; "
                     "clamped", fw_repr(current_time, t), fw_repr(pressure, a), fw_repr(lo, b), fw_repr(hi, c));
        pressure = py_min(py_max(pressure, lo), hi);
    } else {
        fw_clear_warning(comp, WARN_PRESSURE);
    }
    angle = VALUE_R(comp, angle);
    force = VALUE_R(comp, force);
    for (k = 0.0; k < n; k += 1.0) {
        /* GrindingControllerModel.step */
        if (!planner_step(comp, force_ref, angle, force, pressure, period,
                          PARAM_R(comp, u_min) < m->voltage && m->voltage < PARAM_R(comp, u_max), why, sizeof why)) {
            char message[MESSAGE_LENGTH];
            snprintf(message, sizeof message, "doStep at t = %s failed: ValueError: %s", fw_repr(current_time, t), why);
            fw_fail(comp, message);
            return FW_ERROR;
        }
        voltage = tracker_step(comp, m->pressure_ref, pressure);
        m->voltage = voltage;
    }
    VALUE_R(comp, voltage) = voltage;
    VALUE_R(comp, pressure_ref) = m->pressure_ref;
    VALUE_R(comp, cylinder_force_ref) = m->cylinder_force_ref;
    if (m->adaptation.fault) {  /* the slave's warning, once until reset */
        char fault[128];
        double threshold = m->adaptation.fault == FAULT_JUMP ? ADAPT_FORCE_JUMP : ADAPT_STUCK_PRESSURE;
        snprintf(fault, sizeof fault, FAULT_TEXT[m->adaptation.fault], threshold);
        fw_warn_once(comp, WARN_ADAPTATION, "t = %s: the measured force %s: the planner's adaptation is frozen until "
                     "reset, with the last good weights", fw_repr(current_time, t), fault);
    }
    return FW_OK;
}
