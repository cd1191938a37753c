r"""The sampled-data loop in one compiled C call: ``sampling.plant_solver = "dopri5"``.

:func:`workbench.sim.sampled.run_sampled` runs the loop of :mod:`workbench.sim.sampled` sample by sample
from Python, with CVODES between events. CasADi's CVODES costs tens of microseconds per
restart however small the ODE (``bench/bench_sampled.py`` measures it on
:math:`\dot x = -x` over one millisecond, Adams, functional iteration: about 33 us), and the
plant restarts at every sample: at 1 kHz that alone is about 16x a continuous run of the UR5
example. This module runs the same
loop -- sensor, ``controller_step``, delay, actuator, plant -- as one C function compiled
from

* the design's generated ``controller_step`` (:func:`workbench.codegen.discrete.discretize`);
* the generated plant right-hand side ``wb_plant_rhs(t, x, p) -> xdot`` (the design's true
  plant, its disturbance, the held torque a parameter: :func:`workbench.sim.sampled_parts.plant_loop`);
* :data:`DRIVER`, a fixed C loop (below), with the per-sample data (reference samples, sensor
  noise draws) precomputed in numpy and passed in.

**The plant integrator** is Dormand and Prince's explicit Runge-Kutta pair 5(4) (Hairer,
Norsett and Wanner, *Solving ODEs I*, II.5 and II.4) with error control to the design's
``solver`` tolerances: a step :math:`h` is accepted when

.. math:: \mathrm{err} = \sqrt{\tfrac1n \textstyle\sum_i \big(e_i / (\mathrm{atol} +
          \mathrm{rtol}\,\max(|x_i|, |\hat x_i|))\big)^2} \le 1,

with :math:`e` the difference of the 5th- and 4th-order solutions, and the next step is
:math:`h \min(5, \max(0.2, 0.9\, \mathrm{err}^{-1/5}))`. The plant is integrated exactly up
to every event (sample instants, output grid points, the components' breaks), where the
stages restart (the torque jumps at a sample, the right-hand side at a break); the step size
carries over. It is an error-controlled continuous plant like CVODES's (the plant alone with a
held torque is not stiff: the stiff part of a loop, a high-gain observer, is in the discrete
step; a stiff plant needs ``"bdf"``). Per run the result records the steps, the rejected steps
and the right-hand side calls.

**The sensor, delay and actuator** are those of :mod:`workbench.sim.sampled` (quantization by
``nearbyint``, round half to even as numpy's ``rint``; noise added after it; continuous joints
read through ``atan2``; saturation then the rate limit), and the divergence tests the same
(:data:`workbench.sim.sampled.DIVERGED`).

The library is built once per design and settings shape (cached like
:func:`workbench.codegen.compiled`, by a hash of the source and the compiler) and called
through :mod:`ctypes` on numpy arrays: one call per run, no allocation in the loop (the
work arrays of ``controller_step`` and the stages are allocated once per call).
"""
from __future__ import annotations

import ctypes

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = ["DRIVER", "FusedLoop", "fused_loop", "STATUS"]

#: Return codes of the C loop.
STATUS = {0: "ok", 1: "the torque or the controller state", 2: "the plant state",
          3: "the plant integrator's step size underflowed", 4: "the plant integrator took too many steps"}

#: The C loop (compiled with the generated ``controller_step`` and ``wb_plant_rhs``).
DRIVER = r"""
#include <math.h>
#include <stdlib.h>
#include <string.h>

/* Dormand-Prince 5(4) coefficients (Hairer, Norsett, Wanner, Table II.5.2). */
static const double DP_C[7] = {0.0, 1.0/5, 3.0/10, 4.0/5, 8.0/9, 1.0, 1.0};
static const double DP_A[7][6] = {
  {0}, {1.0/5}, {3.0/40, 9.0/40}, {44.0/45, -56.0/15, 32.0/9},
  {19372.0/6561, -25360.0/2187, 64448.0/6561, -212.0/729},
  {9017.0/3168, -355.0/33, 46732.0/5247, 49.0/176, -5103.0/18656},
  {35.0/384, 0.0, 500.0/1113, 125.0/192, -2187.0/6784, 11.0/84}};
/* e = x5 - x4 */
static const double DP_E[7] = {71.0/57600, 0.0, -71.0/16695, 71.0/1920, -17253.0/339200, 22.0/525, -1.0/40};

typedef struct {
  const casadi_real* arg[16]; casadi_real* res[16]; casadi_int* iw; casadi_real* w;
} wb_work;

static int wb_rhs(wb_work* W, double t, const double* x, const double* p, double* xdot) {
  W->arg[0] = &t; W->arg[1] = x; W->arg[2] = p; W->res[0] = xdot;
  return wb_plant_rhs(W->arg, W->res, W->iw, W->w, 0);
}

/* Integrate x from t0 to t1 (DP5(4), error control); h carries the step size. */
static int wb_integrate(wb_work* W, double t0, double t1, double* x, const double* p, int nx,
                        double rtol, double atol, double* h, double* k, double* xs, double* x5,
                        long* nsteps, long* nrej, long* nrhs, long max_steps) {
  double t = t0;
  long steps = 0;
  if (wb_rhs(W, t, x, p, k)) return 5;
  (*nrhs)++;
  while (t1 - t > 1e-14 * fabs(t1) + 1e-300) {
    double hh = *h, err = 0.0;
    int last = 0, s, j, i;
    if (t + hh >= t1 || t + 1.01 * hh >= t1) { hh = t1 - t; last = 1; }
    for (s = 1; s < 7; s++) {
      for (i = 0; i < nx; i++) {
        double acc = x[i];
        for (j = 0; j < s; j++) acc += hh * DP_A[s][j] * k[j * nx + i];
        xs[i] = acc;
      }
      if (wb_rhs(W, t + DP_C[s] * hh, xs, p, k + s * nx)) return 5;
      (*nrhs)++;
    }
    /* stage 7 is at x5 = xs (the last row of A is the 5th-order weights) */
    for (i = 0; i < nx; i++) {
      double e = 0.0, sc;
      for (s = 0; s < 7; s++) e += DP_E[s] * k[s * nx + i];
      e *= hh;
      x5[i] = xs[i];
      sc = atol + rtol * (fabs(x[i]) > fabs(x5[i]) ? fabs(x[i]) : fabs(x5[i]));
      err += (e / sc) * (e / sc);
    }
    err = sqrt(err / nx);
    if (!(err == err)) return 2;
    if (err <= 1.0) {
      double fac = err > 0 ? 0.9 * pow(err, -0.2) : 5.0;
      memcpy(x, x5, sizeof(double) * nx);
      memcpy(k, k + 6 * nx, sizeof(double) * nx); /* FSAL: f(t + h, x5) */
      t = last ? t1 : t + hh;
      (*nsteps)++;
      fac = fac > 5.0 ? 5.0 : (fac < 0.2 ? 0.2 : fac);
      if (!last || hh * fac < *h) *h = hh * fac; /* a step cut short at an event keeps the longer size */
    } else {
      double fac = 0.9 * pow(err, -0.2);
      *h = hh * (fac < 0.2 ? 0.2 : fac);
      (*nrej)++;
      if (*h < 1e-14 * (fabs(t) + 1.0)) return 3;
    }
    if (++steps > max_steps) return 4;
  }
  return 0;
}

/* The sampled-data loop (workbench.sim.sampled_loop). Returns a STATUS code; *t_fail the time. */
int wb_sampled_loop(int nq, int nv, int nz, int nx, int np_plant, int np_step, int K, int n_ev,
                    const double* ev_t, const int* ev_k, const int* ev_g, double dt, int delay,
                    const double* QR0, const double* QR1, const double* QR2,
                    const double* NP, const double* NV, const double* res, const int* jcont, const int* jiq,
                    const double* umax, const double* rl, const double* pstep, double* P, int tau_off,
                    double* x, double* Z, double* Y, double* YD, double* TC, double* TA, double* XG,
                    double rtol, double atol, double h0, double bound, long max_steps,
                    double* t_fail, long* stats) {
  casadi_int sz_arg, sz_res, sz_iw, sz_w, a2, r2, i2, w2;
  wb_work W, WS;
  double *k, *xs, *x5, h = h0, dtv = dt, tk;
  int i, e, code = 0;
  long nsteps = 0, nrej = 0, nrhs = 0, nint = 0;
  memset(&W, 0, sizeof W); memset(&WS, 0, sizeof WS); /* outputs not asked for (a step's status) stay NULL */
  controller_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w);
  wb_plant_rhs_work(&a2, &r2, &i2, &w2);
  if (sz_arg > 16 || sz_res > 16 || a2 > 16 || r2 > 16) return 6;
  WS.iw = (casadi_int*)malloc(sizeof(casadi_int) * (sz_iw + 1)); WS.w = (casadi_real*)malloc(sizeof(casadi_real) * (sz_w + 1));
  W.iw = (casadi_int*)malloc(sizeof(casadi_int) * (i2 + 1)); W.w = (casadi_real*)malloc(sizeof(casadi_real) * (w2 + 1));
  k = (double*)malloc(sizeof(double) * 7 * nx); xs = (double*)malloc(sizeof(double) * nx); x5 = (double*)malloc(sizeof(double) * nx);
  *t_fail = 0.0;
  for (e = 0; e < n_ev; e++) {
    int g = ev_g[e], s = ev_k[e];
    if (g >= 0) memcpy(XG + (long)g * nx, x, sizeof(double) * nx);
    if (s >= 0) {
      double *y = Y + (long)s * nq, *yd = YD + (long)s * nv, *tc = TC + (long)s * nv, *ta = TA + (long)s * nv;
      const double* src;
      double v = 0.0;
      tk = s * dt;
      for (i = 0; i < nv; i++) {
        int iq = jiq[i];
        double a = jcont[i] ? atan2(x[iq + 1], x[iq]) : x[iq];
        if (res[i] > 0) a = nearbyint(a / res[i]) * res[i];
        if (NP) a += NP[(long)s * nv + i];
        if (jcont[i]) { y[iq] = cos(a); y[iq + 1] = sin(a); } else y[iq] = a;
        yd[i] = x[nq + i] + (NV ? NV[(long)s * nv + i] : 0.0);
      }
      WS.arg[0] = &dtv; WS.arg[1] = &tk; WS.arg[2] = y; WS.arg[3] = yd;
      WS.arg[4] = QR0 + (long)s * nq; WS.arg[5] = QR1 + (long)s * nv; WS.arg[6] = QR2 + (long)s * nv;
      WS.arg[7] = Z + (long)s * nz; WS.arg[8] = pstep;
      WS.res[0] = tc; WS.res[1] = Z + (long)(s + 1) * nz;
      if (controller_step(WS.arg, WS.res, WS.iw, WS.w, 0)) { code = 1; *t_fail = tk; break; }
      src = s >= delay ? TC + (long)(s - delay) * nv : TC;
      for (i = 0; i < nv; i++) {
        double a = src[i];
        if (umax) a = a > umax[i] ? umax[i] : (a < -umax[i] ? -umax[i] : a);
        if (rl && s > 0) {
          double lo = TA[(long)(s - 1) * nv + i] - rl[i], hi = TA[(long)(s - 1) * nv + i] + rl[i];
          a = a > hi ? hi : (a < lo ? lo : a);
        }
        ta[i] = a;
        P[tau_off + i] = a;
        v += a * a;
      }
      for (i = 0; i < nz; i++) v += Z[(long)(s + 1) * nz + i] * Z[(long)(s + 1) * nz + i];
      if (!(v <= bound * bound)) { code = 1; *t_fail = tk; break; }
    }
    if (e + 1 == n_ev) break;
    code = wb_integrate(&W, ev_t[e], ev_t[e + 1], x, P, nx, rtol, atol, &h, k, xs, x5, &nsteps, &nrej, &nrhs, max_steps);
    if (code == 5) code = 2;
    if (code) { *t_fail = ev_t[e]; break; }
    nint++;
    {
      double v = 0.0;
      for (i = 0; i < nx; i++) v += x[i] * x[i];
      if (!(v <= bound * bound)) { code = 2; *t_fail = ev_t[e + 1]; break; }
    }
  }
  stats[0] = nint; stats[1] = nsteps; stats[2] = nrej; stats[3] = nrhs;
  free(WS.iw); free(WS.w); free(W.iw); free(W.w); free(k); free(xs); free(x5);
  return code;
}
"""

_D, _I, _L = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int), ctypes.POINTER(ctypes.c_long)
_ARGTYPES = ([ctypes.c_int] * 8 + [_D, _I, _I, ctypes.c_double, ctypes.c_int] + [_D] * 5 + [_D, _I, _I]
             + [_D] * 4 + [ctypes.c_int] + [_D] * 7 + [ctypes.c_double] * 4 + [ctypes.c_long] + [_D, _L])


def _source(step_fun, rhs_fun):
    """The C text: the generated ``controller_step`` and ``wb_plant_rhs``, then :data:`DRIVER`."""
    if step_fun.name() != "controller_step":
        raise WorkbenchError(f"internal: the fused loop needs controller_step, got {step_fun.name()}")
    gen = ca.CodeGenerator("wb_loop.c", {"with_header": False, "casadi_real": "double"})
    gen.add(step_fun)
    gen.add(rhs_fun)
    return gen.dump() + DRIVER


class FusedLoop:
    """The compiled loop of one design (module docstring); :meth:`run` is one run."""

    def __init__(self, lib_path):
        self.path = str(lib_path)
        self.lib = ctypes.CDLL(self.path)
        self.fn = self.lib.wb_sampled_loop
        self.fn.argtypes = _ARGTYPES
        self.fn.restype = ctypes.c_int

    def run(self, *, nq, nv, nz, nx, ev, ev_k, ev_g, dt, delay, QR, NP, NV, res, jcont, jiq, umax, rl,
            pstep, P, tau_off, x, Z, Y, YD, TC, TA, XG, rtol, atol, h0, bound, max_steps):
        """Run the loop in place on the arrays; returns ``(code, t_fail, stats)``."""
        def d(a):
            return None if a is None else a.ctypes.data_as(_D)

        def i32(a):
            return a.ctypes.data_as(_I)

        arrays = [np.ascontiguousarray(a, dtype=float) for a in QR]
        ev = np.ascontiguousarray(ev, dtype=float)
        ev_k = np.ascontiguousarray(ev_k, dtype=np.int32)
        ev_g = np.ascontiguousarray(ev_g, dtype=np.int32)
        jcont = np.ascontiguousarray(jcont, dtype=np.int32)
        jiq = np.ascontiguousarray(jiq, dtype=np.int32)
        for a in (x, Z, Y, YD, TC, TA, XG, P):
            if not (a.flags.c_contiguous and a.dtype == np.float64):
                raise WorkbenchError("internal: the fused loop writes into C-contiguous float64 arrays")
        t_fail = ctypes.c_double(0.0)
        stats = np.zeros(4, dtype=np.int64)
        K = Z.shape[0] - 1
        code = self.fn(nq, nv, nz, nx, P.size, pstep.size, K, ev.size, d(ev), i32(ev_k), i32(ev_g), float(dt), int(delay),
                       d(arrays[0]), d(arrays[1]), d(arrays[2]), d(NP), d(NV), d(np.ascontiguousarray(res, dtype=float)),
                       i32(jcont), i32(jiq), d(umax), d(rl), d(np.ascontiguousarray(pstep, dtype=float)), d(P), int(tau_off),
                       d(x), d(Z), d(Y), d(YD), d(TC), d(TA), d(XG), float(rtol), float(atol), float(h0), float(bound),
                       int(max_steps), ctypes.byref(t_fail), stats.ctypes.data_as(_L))
        return int(code), float(t_fail.value), {"intervals": int(stats[0]), "steps": int(stats[1]),
                                               "rejected_steps": int(stats[2]), "rhs_calls": int(stats[3])}


def _compile(step_fun, rhs_fun):
    from ..codegen import cached_library

    src = _source(step_fun, rhs_fun)
    return cached_library("wb_loop", src, progress=f"workbench: compiling the sampled-data loop ({len(src) // 1024} kB of C) ...")


def fused_loop(design, step_fun, pl):
    """The :class:`FusedLoop` of ``design`` for ``step_fun`` (a ``controller_step`` Function) and the
    plant loop ``pl`` (cached on the design's closed loop)."""
    cl = design.closed_loop()
    cache = cl.cached("sampled_fused", dict)
    key = id(step_fun)
    if key not in cache or cache[key][0] is not step_fun:
        sym = ca.SX if pl.rhs.is_a("SXFunction") else ca.MX
        t, x, p = sym.sym("t"), sym.sym("x", pl.nx), sym.sym("p", pl.np)
        rhs = ca.Function("wb_plant_rhs", [t, x, p], [pl.rhs(t, x, p)], ["t", "x", "p"], ["xdot"])
        cache[key] = (step_fun, FusedLoop(_compile(step_fun, rhs)))
    return cache[key][1]
