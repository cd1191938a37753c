/* model.c -- the plant FMU: a design's true plant (model error, disturbance) as an FMI 2.0 Co-Simulation slave.
 *
 * The right-hand side is the same CasADi Function the workbench's compiled sampled-data loop integrates
 * (workbench.sim.sampled_parts.plant_loop: the true plant with the held torque a parameter), generated
 * into plant_rhs.c; the integrator is that loop's Dormand-Prince 5(4) with error control (dopri5.h, the
 * same C text), to the design's tolerances RTOL/ATOL. fmi2DoStep(t, h) integrates from t to t + h with the
 * input tau held (plus, for a design whose limits say gravity = "robot", the robot's own gravity
 * compensation g(q) at the step's start, as the workbench's sampled runs add it at the reading; then
 * clamped to the design's saturation when it has one), stopping exactly at the design's
 * breaks inside the step; the step size carries over between calls. The state x (q, then qd) is a hidden
 * block of r[], started at the fixed parameters q0, qd0 (the design's initial state by default) when the
 * initialization ends; the outputs q and qd are copied from it after each step (they depend on no input).
 * No allocation in a step: the stages and work arrays are made at instantiation.
 */
#include <math.h>
#include <string.h>

#include "config.h"
#include "glue.h"
#include "dopri5.h"

typedef struct {
    wb_work W;
    double *k, *xs, *x5, *P;
#if ROBOT_GRAVITY
    wb_work G;
    double g[NV];
#endif
} Work;

int model_instantiate(Instance* c) {
    Work* m = (Work*) c->cb->allocateMemory(1, sizeof(Work));
    casadi_int sz_arg, sz_res, sz_iw, sz_w;
    if (!m) return 1;
    c->model = m;
    wb_plant_rhs_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > 16 || sz_res > 16) return 1;
    m->W.iw = (casadi_int*) c->cb->allocateMemory((size_t) sz_iw + 1, sizeof(casadi_int));
    m->W.w = (casadi_real*) c->cb->allocateMemory((size_t) sz_w + 1, sizeof(casadi_real));
    m->k = (double*) c->cb->allocateMemory(7 * NX, sizeof(double));
    m->xs = (double*) c->cb->allocateMemory(NX, sizeof(double));
    m->x5 = (double*) c->cb->allocateMemory(NX, sizeof(double));
    m->P = (double*) c->cb->allocateMemory(NP_PLANT + 1, sizeof(double));
#if ROBOT_GRAVITY
    GRAV_WORK(&sz_arg, &sz_res, &sz_iw, &sz_w);
    if (sz_arg > 16 || sz_res > 16) return 1;
    m->G.iw = (casadi_int*) c->cb->allocateMemory((size_t) sz_iw + 1, sizeof(casadi_int));
    m->G.w = (casadi_real*) c->cb->allocateMemory((size_t) sz_w + 1, sizeof(casadi_real));
    if (!m->G.iw || !m->G.w) return 1;
#endif
    return !m->W.iw || !m->W.w || !m->k || !m->xs || !m->x5 || !m->P;
}

void model_free(Instance* c) {
    Work* m = (Work*) c->model;
    if (!m) return;
    if (m->W.iw) c->cb->freeMemory(m->W.iw);
    if (m->W.w) c->cb->freeMemory(m->W.w);
    if (m->k) c->cb->freeMemory(m->k);
    if (m->xs) c->cb->freeMemory(m->xs);
    if (m->x5) c->cb->freeMemory(m->x5);
    if (m->P) c->cb->freeMemory(m->P);
#if ROBOT_GRAVITY
    if (m->G.iw) c->cb->freeMemory(m->G.iw);
    if (m->G.w) c->cb->freeMemory(m->G.w);
#endif
    c->cb->freeMemory(m);
    c->model = NULL;
}

static void outputs(Instance* c) {
    memcpy(c->r + VR_Q, c->r + VR_X, sizeof(double) * NQ);
    memcpy(c->r + VR_QD, c->r + VR_X + NQ, sizeof(double) * NV);
}

void model_reset(Instance* c) {
    c->r[VR_H] = 0.0;
    outputs(c);
}

int model_exit_initialization(Instance* c) {
    /* the start: the fixed parameters q0, qd0 (the design's initial state unless the importer set them) */
    memcpy(c->r + VR_X, c->r + VR_Q0, sizeof(double) * NQ);
    memcpy(c->r + VR_X + NQ, c->r + VR_QD0, sizeof(double) * NV);
    c->r[VR_H] = 0.0;
    outputs(c);
    return 0;
}

void model_changed(Instance* c, fmi2ValueReference vr) { (void) c; (void) vr; }

#if HAS_ME
int model_derivatives(Instance* c, double* dx);
/* the derivative variables der(q[i]), der(qd[i]) at the current time and state */
int model_refresh(Instance* c) { return model_derivatives(c, c->r + VR_DER); }
#else
int model_refresh(Instance* c) { (void) c; return 0; }
#endif

#if HAS_ME
/* Model Exchange: the states are x; tau held by the importer, clamped as in a step */
static void held_parameters(Instance* c) {
    Work* m = (Work*) c->model;
    int i;
    memcpy(m->P, P_PLANT, sizeof(double) * (NP_PLANT > 0 ? NP_PLANT : 1));
    for (i = 0; i < NV; ++i) {
        double a = c->r[VR_TAU + i];
        if (HAS_UMAX) a = a > UMAX[i] ? UMAX[i] : (a < -UMAX[i] ? -UMAX[i] : a);
        m->P[TAU_OFF + i] = a;
    }
}

int model_derivatives(Instance* c, double* dx) {
    Work* m = (Work*) c->model;
    held_parameters(c);
    return wb_rhs(&m->W, c->time, c->r + VR_X, m->P, dx);
}

/* the importer set the states (r[VR_STATES] = q, qd): the hidden state follows */
void model_states_changed(Instance* c) {
    memcpy(c->r + VR_X, c->r + VR_STATES, sizeof(double) * N_STATES);
}

int model_event(Instance* c) { (void) c; return 0; }

double model_next_event(Instance* c) {
    int i;
    for (i = 0; i < N_BREAKS; ++i)
        if (BREAKS[i] > c->time + 1e-14 * (fabs(BREAKS[i]) + 1.0)) return BREAKS[i];
    return -1.0;
}
#endif

static const char* failure(int code) {
    switch (code) {
        case 2: case 5: return "the plant state is not finite";
        case 3: return "the integrator's step size underflowed";
        case 4: return "the integrator took too many steps";
        default: return "the integrator failed";
    }
}

fmi2Status model_do_step(Instance* c, double t, double h) {
    Work* m = (Work*) c->model;
    double t0 = t, t1 = t + h, *x = c->r + VR_X, hs;
    long nsteps = 0, nrej = 0, nrhs = 0;
    int i, code = 0;
    memcpy(m->P, P_PLANT, sizeof(double) * (NP_PLANT > 0 ? NP_PLANT : 1));
#if ROBOT_GRAVITY
    /* the robot compensates gravity itself: its model's g at the configuration of this step's start */
    m->G.arg[0] = x;
    m->G.res[0] = m->g;
    if (GRAV_FN(m->G.arg, m->G.res, m->G.iw, m->G.w, 0)) {
        glue_log(c, fmi2Error, "fmi2DoStep: the robot's gravity compensation failed at t = %g", t);
        return fmi2Error;
    }
#endif
    for (i = 0; i < NV; ++i) {
        double a = c->r[VR_TAU + i];
#if ROBOT_GRAVITY
        a += m->g[i];
#endif
        if (HAS_UMAX) a = a > UMAX[i] ? UMAX[i] : (a < -UMAX[i] ? -UMAX[i] : a);
        m->P[TAU_OFF + i] = a;
    }
    hs = c->r[VR_H] > 0.0 ? c->r[VR_H] : STEP0 * h;
    for (i = 0; i < N_BREAKS && !code; ++i) {
        double b = BREAKS[i];
        if (b - t0 > 1e-14 * (fabs(b) + 1.0) && t1 - b > 1e-14 * (fabs(b) + 1.0)) {
            code = wb_integrate(&m->W, t0, b, x, m->P, NX, RTOL, ATOL, &hs, m->k, m->xs, m->x5, &nsteps, &nrej, &nrhs,
                                MAX_STEPS);
            t0 = b;
        }
    }
    if (!code)
        code = wb_integrate(&m->W, t0, t1, x, m->P, NX, RTOL, ATOL, &hs, m->k, m->xs, m->x5, &nsteps, &nrej, &nrhs,
                            MAX_STEPS);
    c->r[VR_H] = hs;
    for (i = 0; i < NX && !code; ++i)
        if (!(x[i] - x[i] == 0.0)) code = 2;
    outputs(c);
    if (code) {
        glue_log(c, fmi2Error, "fmi2DoStep: %s on [%g, %g] s", failure(code), t, t1);
        return fmi2Error;
    }
    return fmi2OK;
}
