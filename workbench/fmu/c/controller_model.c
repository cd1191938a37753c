/* model.c -- the controller FMU: a design's fixed-rate controller_step as an FMI 2.0 Co-Simulation slave.
 *
 * Generic over the step's signature, which config.h maps onto value references: STEP_IN_VR[i] is where
 * the step's i-th input starts in r[] (its dt is the period parameter, its t the hidden sample time,
 * every other input a variable block of the same name), STEP_OUT_VR[j] where its j-th output goes (tau,
 * and status when the step has one, are outputs; z_next a hidden block copied into z at each period).
 *
 * Timing (Mealy form, direct feedthrough): once inputs are set at the communication point t_k, reading
 * an output evaluates the step at (t_k, inputs, z_k), so tau is the torque from z_k and the inputs of
 * t_k. fmi2DoStep(t_k, m * period) runs m periods with the inputs held: each evaluates the step at the
 * current sample time and state and sets z to z_next. After a step, until an input or a parameter is set
 * again, the outputs hold the values of the last period evaluated (the torque the zero-order hold applied
 * over it); any other step size is refused (fmi2Error, logged; the instance is unchanged and may go on). No allocation here: the work arrays are made at instantiation.
 */
#include <math.h>
#include <string.h>

#include "config.h"
#include "glue.h"

typedef struct {
    const casadi_real* arg[STEP_SZ_ARG + 1];
    casadi_real* res[STEP_SZ_RES + 1];
    casadi_int* iw;
    casadi_real* w;
} Work;

int model_instantiate(Instance* c) {
    Work* m = (Work*) c->cb->allocateMemory(1, sizeof(Work));
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    if (!m) return 1;
    c->model = m;
    STEP_WORK(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > STEP_SZ_ARG || sz_res > STEP_SZ_RES) return 1;
    m->iw = (casadi_int*) c->cb->allocateMemory((size_t) sz_iw + 1, sizeof(casadi_int));
    m->w = (casadi_real*) c->cb->allocateMemory((size_t) sz_w + 1, sizeof(casadi_real));
    return !m->iw || !m->w;
}

void model_free(Instance* c) {
    Work* m = (Work*) c->model;
    if (!m) return;
    if (m->iw) c->cb->freeMemory(m->iw);
    if (m->w) c->cb->freeMemory(m->w);
    c->cb->freeMemory(m);
    c->model = NULL;
}

void model_reset(Instance* c) {
    c->r[VR_K] = 0.0;
    c->r[VR_TIME] = 0.0;
    c->r[VR_FRESH] = 0.0;
    c->r[VR_HOLD] = 0.0;
}

/* one evaluation of the step at the current sample: outputs and z_next (z unchanged) */
static int evaluate(Instance* c) {
    Work* m = (Work*) c->model;
    int i;
    for (i = 0; i < STEP_N_IN; ++i) m->arg[i] = c->r + STEP_IN_VR[i];
    for (i = 0; i < STEP_N_OUT; ++i) m->res[i] = c->r + STEP_OUT_VR[i];
    if (STEP_FN(m->arg, m->res, m->iw, m->w, 0)) return 1;
    c->r[VR_FRESH] = 1.0;
    return 0;
}

int model_exit_initialization(Instance* c) {
    if (!(c->r[VR_PERIOD] > 0.0)) {
        glue_log(c, fmi2Error, "the period must be > 0, got %g", c->r[VR_PERIOD]);
        return 1;
    }
    c->r[VR_K] = 0.0;
    c->r[VR_TIME] = c->start_time;
    c->r[VR_FRESH] = 0.0;
    c->r[VR_HOLD] = 0.0;
    return 0;
}

void model_changed(Instance* c, fmi2ValueReference vr) {
    (void) vr;
    c->r[VR_FRESH] = 0.0;
    if (c->type == fmi2CoSimulation || c->mode == MODE_INIT) c->r[VR_HOLD] = 0.0; /* ME: tau changes at events only */
}

int model_refresh(Instance* c) {
    if (c->mode == MODE_INIT) c->r[VR_TIME] = c->start_time; /* outputs read in initialization: the first sample */
    if (c->r[VR_FRESH] == 0.0 && c->r[VR_HOLD] == 0.0) return evaluate(c);
    return 0;
}

fmi2Status model_do_step(Instance* c, double t, double h) {
    double period = c->r[VR_PERIOD], q = h / period, k;
    long n = (long) floor(q + 0.5), j;
    (void) t;
    if (n < 1 || fabs(q - (double) n) > 1e-9 * (double) n) {
        glue_log(c, fmi2Error, "fmi2DoStep: the communication step %.17g s is not a whole number of periods "
                 "(the controller runs at a fixed period of %.17g s)", h, period);
        c->refused = 1;
        return fmi2Error;
    }
    for (j = 0; j < n; ++j) {
        if (c->r[VR_FRESH] == 0.0 && evaluate(c)) {
            glue_log(c, fmi2Error, "fmi2DoStep: controller_step failed at t = %g", c->r[VR_TIME]);
            return fmi2Error;
        }
        if (NZ > 0) memcpy(c->r + VR_Z, c->r + VR_ZNEXT, sizeof(double) * (NZ > 0 ? NZ : 1));
        k = c->r[VR_K] + 1.0;
        c->r[VR_K] = k;
        c->r[VR_TIME] = c->start_time + k * period;
        c->r[VR_FRESH] = 0.0;
    }
    c->r[VR_HOLD] = 1.0; /* the outputs hold the last period's values until an input is set */
    return fmi2OK;
}

#if HAS_ME
/* Model Exchange: no continuous states; a time event at every sample t_k = start + k * period. At the
 * event (fmi2NewDiscreteStates with the inputs of t_k set) the step is evaluated: tau = the torque of
 * t_k, held until the next event, and z becomes z_next. */
int model_derivatives(Instance* c, double* dx) { (void) c; (void) dx; return 0; }

void model_states_changed(Instance* c) { (void) c; }

double model_next_event(Instance* c) { return c->r[VR_TIME]; }

int model_event(Instance* c) {
    double period = c->r[VR_PERIOD], k;
    if (c->time < c->r[VR_TIME] - 1e-9 * (period + fabs(c->r[VR_TIME]))) return 0; /* not at a sample */
    if (evaluate(c)) return 1;
    if (NZ > 0) memcpy(c->r + VR_Z, c->r + VR_ZNEXT, sizeof(double) * (NZ > 0 ? NZ : 1));
    k = c->r[VR_K] + 1.0;
    c->r[VR_K] = k;
    c->r[VR_TIME] = c->start_time + k * period;
    c->r[VR_FRESH] = 0.0;
    c->r[VR_HOLD] = 1.0;
    return 0;
}
#endif
