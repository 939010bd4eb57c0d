/* controller_model.h: the state of the GrindingController C twin (fmu_src/controller/model.py).
 *
 * Planner (fmu_src/controller/planner.py) with its inverse hysteresis model (fmu_src/controller/hysteresis.py)
 * and the pressure tracker (fmu_src/controller/trackers.py). The array sizes are the compile-time
 * maxima of the planner model baked into planner_data.h (generated).
 */
#ifndef CONTROLLER_MODEL_H
#define CONTROLLER_MODEL_H

#include "planner_data.h"

/* which inverse the planner runs: the static line, or the baked model of planner_data.h */
enum { INVERSE_STATIC = 0, INVERSE_BAKED = 1 };

/* HysteresisModel state: play outputs y, previous input, started flag, dRNN hidden state h */
typedef struct {
    int kind;
    int started;
    double v_prev;
    double w0, bias;                      /* the linear gain and the offset (the static line: w0 v + b) */
    double pi_w[PLANNER_MAX_OPERATORS];   /* the PI weights (weights, c or b_g); adapted online */
    double y[PLANNER_MAX_OPERATORS];
    double h[PLANNER_MAX_HIDDEN];
    double phi[PLANNER_MAX_CENTERS];      /* RBF-PI scratch */
} Inverse;

/* adaptation.Adaptation: [w0, PI weights, bias] as in HysteresisModel.linear_weights, and its memory */
#define ADAPT_WEIGHTS (PLANNER_MAX_OPERATORS + 2)
typedef struct {
    double shipped[ADAPT_WEIGHTS], weights[ADAPT_WEIGHTS], good[ADAPT_WEIGHTS], good_prev[ADAPT_WEIGHTS];
    double history[(int)ADAPT_MAX_DELAY][ADAPT_WEIGHTS + 1];  /* [v, y_1 .. y_n, 1, planned] per planned sample */
    int head, filled, fault, samples, updates;
    double force_prev, pressure_prev, pressure_moved;
} Adaptation;

typedef struct {
    /* ForcePlanner */
    int planner_started;
    double trim, integral;
    double error_filtered, error_filtered2, direction_play, force_ref_prev;
    double shaped, shaped_rate, target_prev, planned, planned_rate;  /* the reference shaper's two followers */
    double cylinder_force_ref;
    double pressure_ref;
    Inverse inverse;
    Adaptation adaptation;
    /* Tracker (PSMC, PID, PD or classic PSMC; the fields of the one in use) */
    int tracker_started;
    double tracker_voltage;
    double e_prev, a1, a2, p_prev, r, integral_pid, offset;
    /* GrindingControllerModel */
    double voltage;
} ModelData;

#endif
