r"""The MuJoCo plant's sampled-data loop in C: sensor, ``controller_step``, actuator and ``mj_step``.

:func:`workbench.sim.mujoco_plant.run_mujoco` runs one of two loops with the same arithmetic: this
compiled one when it can, else its Python loop. Here the design's ``controller_step`` (CasADi's
generated C) and the loop of :mod:`workbench.sim.mujoco_plant` are one C file linked against the
``libmujoco`` of the installed ``mujoco`` wheel (its headers ship in ``mujoco/include``), called
once per run on the Python objects' ``mjModel*`` and ``mjData*`` (``._address``). Per sample::

    y_i  = Q(qpos[qadr_i]) + v_ki          (round(q / r) r, or round(q (1/r)) r when every joint is quantized,
    yd_i = qvel[vadr_i] + w_ki              as workbench.sim.sampled's sensor does)
    controller_step(dt, t_k, y, yd, qr_k, qrd_k, qrdd_k, z_k, p) -> tau_c_k, z_{k+1}
    tau_k = clip(clip(tau_c_{k-d}, -u_max, u_max), tau_{k-1} - r dt, tau_{k-1} + r dt)
    qfrc_applied[vadr] = tau_k;  mj_step x n  (stopping at the output grid's steps to copy qpos, qvel)

With a disturbance, its generated C (:attr:`workbench.ClosedLoop.disturbance_fn`) is in the same file
and MuJoCo's control callback (``mjcb_control``, set for the run and restored after) writes
``qfrc_applied[vadr] = tau_k + tau_ext(t, q, qd, p)`` at every evaluation of the dynamics: each
physics step, and each stage of RK4, at that stage's time and state.

with the same divergence tests (torque and controller state, MuJoCo's bad-state warnings, the plant
state). It serves robots without continuous joints and with the sensor's simple case (``nq == nv``);
the Python loop serves the rest. The library is built once per generated source, MuJoCo version
and compiler into :func:`workbench.codegen.cache_root` ``/compiled/mujoco_loop-<hash>/``.
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError

__all__ = ["LOOP_C", "build_loop", "FusedLoop", "fused_for", "run_fused"]

LOOP_C = r"""
#include <math.h>
#include <string.h>
#include <mujoco/mujoco.h>
/* the generated controller_step is prepended to this text (build_loop) */

typedef long long ll;

/* the disturbance (workbench.ClosedLoop.disturbance_fn, generated above when WB_DIST is defined), evaluated by
   MuJoCo's control callback at every evaluation of the dynamics (each step; each stage of RK4) at that stage's
   time and state: qfrc_applied[vadr] = tau_k + tau_ext(t, q, qd, p) */
static struct {
  ll n, nres, fail; const ll *qadr, *vadr; const double *tau, *p; double *q, *qd, *te; const double** arg; double** res;
  ll* iw; double* w;
} wb_d;

static void wb_control(const mjModel* m, mjData* d) {
#ifdef WB_DIST
  ll i;
  double t = d->time;
  for (i = 0; i < wb_d.n; i++) { wb_d.q[i] = d->qpos[wb_d.qadr[i]]; wb_d.qd[i] = d->qvel[wb_d.vadr[i]]; }
  wb_d.arg[0] = &t; wb_d.arg[1] = wb_d.q; wb_d.arg[2] = wb_d.qd; wb_d.arg[3] = wb_d.p;
  wb_d.res[0] = wb_d.te;
  for (i = 1; i < wb_d.nres; i++) wb_d.res[i] = 0;
  if (disturbance(wb_d.arg, wb_d.res, wb_d.iw, wb_d.w, 0)) wb_d.fail = 1;
  for (i = 0; i < wb_d.n; i++) d->qfrc_applied[wb_d.vadr[i]] = wb_d.tau[i] + wb_d.te[i];
#endif
}

static void snap(const mjModel* m, const mjData* d, double* SQ, double* SV, ll s) {
  memcpy(SQ + s * m->nq, d->qpos, sizeof(double) * m->nq);
  memcpy(SV + s * m->nv, d->qvel, sizeof(double) * m->nv);
}

/* out = [samples done, physics steps done, status]; status 0 ok, 1 torque or controller state,
   2 MuJoCo's bad qpos/qvel/qacc warning, 3 plant state, 4 controller_step failed, 5 the disturbance failed;
   pdist NULL: no disturbance, else its parameters, with dbuf (3 n doubles) and its work arrays */
int wb_mujoco_loop(const mjModel* m, mjData* d, ll K, ll nsub, ll n, ll nz, double dt, const double* ts,
                   const ll* qadr, const ll* vadr, const double* res, const double* inv, ll all_q,
                   const double* NP, const double* NV, const double* QR0, const double* QR1, const double* QR2,
                   const double* pstep, double* Y, double* YD, double* TC, double* TA, double* Z,
                   const double* umax, const double* rl, ll delay, const ll* stops, ll nstops,
                   double* SQ, double* SV, double bound2, ll* out, const double** arg, double** resv, ll* iw, double* w,
                   const double* pdist, ll dnres, double* dbuf, const double** darg, double** dres, ll* diw, double* dw) {
  ll cur = 0, s = 0, k = 0, i, status = 0;
  double dtv = dt, tk;
  mjfGeneric prev = mjcb_control;
  if (pdist) {
    wb_d.n = n; wb_d.nres = dnres; wb_d.fail = 0; wb_d.qadr = qadr; wb_d.vadr = vadr; wb_d.p = pdist;
    wb_d.q = dbuf; wb_d.qd = dbuf + n; wb_d.te = dbuf + 2 * n; wb_d.arg = darg; wb_d.res = dres; wb_d.iw = diw; wb_d.w = dw;
    wb_d.tau = TA;
    mjcb_control = wb_control;
  }
  while (s < nstops && stops[s] <= 0) { if (stops[s] == 0) snap(m, d, SQ, SV, s); s++; }
  for (k = 0; k < K; k++) {
    double *y = Y + k * n, *yd = YD + k * n, *tc = TC + k * n, *ta = TA + k * n, *z = Z + k * nz, *zn = Z + (k + 1) * nz;
    for (i = 0; i < n; i++) {
      double q = d->qpos[qadr[i]], v = d->qvel[vadr[i]];
      if (res[i] > 0) q = all_q ? rint(q * inv[i]) * res[i] : rint(q / res[i]) * res[i];
      if (NP) q += NP[k * n + i];
      if (NV) v += NV[k * n + i];
      y[i] = q; yd[i] = v;
    }
    tk = ts[k];
    arg[0] = &dtv; arg[1] = &tk; arg[2] = y; arg[3] = yd; arg[4] = QR0 + k * n; arg[5] = QR1 + k * n;
    arg[6] = QR2 + k * n; arg[7] = z; arg[8] = pstep; resv[0] = tc; resv[1] = zn;
    if (controller_step(arg, resv, iw, w, 0)) { status = 4; break; }
    const double* src = k >= delay ? TC + (k - delay) * n : TC;
    double v2 = 0;
    for (i = 0; i < n; i++) {
      double a = src[i];
      if (umax) { if (a < -umax[i]) a = -umax[i]; if (a > umax[i]) a = umax[i]; }
      if (rl && k > 0) { double p = TA[(k - 1) * n + i]; if (a < p - rl[i]) a = p - rl[i]; if (a > p + rl[i]) a = p + rl[i]; }
      ta[i] = a; v2 += a * a;
    }
    for (i = 0; i < nz; i++) v2 += zn[i] * zn[i];
    if (!(v2 <= bound2)) { status = 1; break; }
    if (pdist) wb_d.tau = ta; else for (i = 0; i < n; i++) d->qfrc_applied[vadr[i]] = ta[i];
    ll end = cur + nsub;
    while (cur < end) {
      ll nxt = (s < nstops && stops[s] > cur && stops[s] < end) ? stops[s] : end;
      for (; cur < nxt; cur++) mj_step(m, d);
      if (pdist && wb_d.fail) { status = 5; goto done; }
      if (d->warning[mjWARN_BADQPOS].number || d->warning[mjWARN_BADQVEL].number || d->warning[mjWARN_BADQACC].number) {
        status = 2; goto done;
      }
      while (s < nstops && stops[s] <= cur) { if (stops[s] == cur) snap(m, d, SQ, SV, s); s++; }
    }
    v2 = 0;
    for (i = 0; i < n; i++) v2 += d->qpos[qadr[i]] * d->qpos[qadr[i]] + d->qvel[vadr[i]] * d->qvel[vadr[i]];
    if (!(v2 <= bound2)) { status = 3; break; }
  }
done:
  if (pdist) mjcb_control = prev;
  out[0] = k; out[1] = cur; out[2] = status;
  return 0;
}
"""

_LIBS = {}


def build_loop(step_fun, dist_fun=None):
    """The loop's shared library for ``step_fun`` (the design's ``controller_step`` Function) and
    ``dist_fun`` (its :attr:`workbench.ClosedLoop.disturbance_fn`, or None), or a string saying why
    there is none (no compiler, no MuJoCo headers, a failed build)."""
    import casadi as ca
    import mujoco

    from ..codegen import cached_library

    cc = shutil.which(os.environ.get("CC", "gcc"))
    pkg = Path(mujoco.__file__).resolve().parent
    inc = pkg / "include"
    libs = sorted(pkg.glob("libmujoco.so*"))
    if cc is None or not (inc / "mujoco" / "mujoco.h").is_file() or not libs:
        return "no C compiler or no MuJoCo headers and library in the mujoco package"
    cg = ca.CodeGenerator("wb_mujoco_step.c", {"with_header": False})
    cg.add(step_fun)
    if dist_fun is not None:
        cg.add(dist_fun)
    src = cg.dump() + ("\n#define WB_DIST 1\n" if dist_fun is not None else "") + LOOP_C
    try:
        lib = cached_library("wb_mujoco_loop", src, args=("-I", str(inc), str(libs[-1]), f"-Wl,-rpath,{pkg}"),
                             key=f"{mujoco.__version__} {libs[-1].name}")
    except WorkbenchError as exc:
        return f"the loop's C did not compile or has no cache ({exc})"
    if lib not in _LIBS:
        try:
            _LIBS[lib] = FusedLoop(lib)
        except (OSError, AttributeError) as exc:
            return f"the loop's library did not load ({exc})"
    return _LIBS[lib]


def _p(a):
    """The data pointer of a C-contiguous array (None for None)."""
    if a is None:
        return None
    assert a.flags.c_contiguous, "internal: a loop buffer is not contiguous"
    return a.ctypes.data


class FusedLoop:
    """The compiled loop (module docstring): ``run(...)`` returns ``(samples done, steps done, status)``."""

    def __init__(self, lib):
        self.lib = ctypes.PyDLL(str(lib))  # the GIL stays held: MuJoCo's warning callback is Python
        self.fn = self.lib.wb_mujoco_loop
        self.fn.restype = ctypes.c_int
        work = self.lib.controller_step_work
        n = [ctypes.c_longlong() for _ in range(4)]
        work(*[ctypes.byref(x) for x in n])
        self.sz = [max(1, int(x.value)) for x in n]
        self.dsz = None
        if hasattr(self.lib, "disturbance_work"):
            n = [ctypes.c_longlong() for _ in range(4)]
            self.lib.disturbance_work(*[ctypes.byref(x) for x in n])
            self.dsz = [max(1, int(x.value)) for x in n]

    def run(self, m, d, *, K, nsub, n, nz, dt, ts, qadr, vadr, res, inv, all_q, NP, NV, QR, pstep, Y, YD, TC, TA, Z,
            umax, rl, delay, stops, SQ, SV, bound2, pdist=None, dnres=2):
        if (pdist is None) != (self.dsz is None):
            raise WorkbenchError("internal: the MuJoCo loop's library and the run disagree on the disturbance")
        arg = (ctypes.c_void_p * self.sz[0])()
        resv = (ctypes.c_void_p * self.sz[1])()
        iw = np.zeros(self.sz[2], dtype=np.int64)
        w = np.zeros(self.sz[3])
        out = np.zeros(3, dtype=np.int64)
        dz = self.dsz or [1, 1, 1, 1]
        darg, dres = (ctypes.c_void_p * dz[0])(), (ctypes.c_void_p * max(dz[1], dnres))()
        diw, dw, dbuf = np.zeros(dz[2], dtype=np.int64), np.zeros(dz[3]), np.zeros(3 * n)
        if pdist is not None:  # never NULL with a disturbance (NULL says: none), even without parameters
            pdist = np.ascontiguousarray(pdist, dtype=float) if np.size(pdist) else np.zeros(1)
        ll, dbl = ctypes.c_longlong, ctypes.c_double
        ints = lambda a: np.ascontiguousarray(a, dtype=np.int64)  # noqa: E731
        qadr, vadr, stops = ints(qadr), ints(vadr), ints(stops)
        P = ctypes.c_void_p
        args = [P(m._address), P(d._address), ll(K), ll(nsub), ll(n), ll(nz), dbl(dt), P(_p(ts)), P(_p(qadr)), P(_p(vadr)),
                P(_p(res)), P(_p(inv)), ll(int(all_q)), P(_p(NP)), P(_p(NV)), P(_p(QR[0])), P(_p(QR[1])), P(_p(QR[2])),
                P(_p(pstep)), P(_p(Y)), P(_p(YD)), P(_p(TC)), P(_p(TA)), P(_p(Z)), P(_p(umax)), P(_p(rl)), ll(delay),
                P(_p(stops)), ll(len(stops)), P(_p(SQ)), P(_p(SV)), dbl(bound2), P(_p(out)), arg, resv, P(_p(iw)), P(_p(w)),
                P(_p(pdist)),
                ll(dnres), P(_p(dbuf)), darg, dres, P(_p(diw)), P(_p(dw))]
        self.fn(*args)
        return int(out[0]), int(out[1]), int(out[2])


def fused_for(step, plant, sensor, backend, dist=None):
    """The compiled loop for this run (``dist``: the disturbance Function, or None), or a string saying
    why the Python loop runs."""
    if backend == "vm":
        return "backend 'vm'"
    if plant.cont or not sensor.simple:
        return "continuous joints"
    from .sampled_parts import robot_side_step

    return build_loop(robot_side_step(step), dist)  # with gravity = "robot": the robot adds g(y)


def run_fused(fused, m, d, plant, sensor, v, snaps, said):
    """Run the compiled loop on the run's buffers ``v`` (:func:`workbench.sim.mujoco_plant.run_mujoco`'s locals); returns
    ``(last sample, physics steps)`` or raises :class:`workbench.sim.sampled.Diverged` (with ``k_cur``)."""
    from . import sampled_parts as sp

    stops, K, ts, h = v["stops"], v["K"], v["ts"], v["h"]
    SQ, SV = np.full((len(stops), m.nq), np.nan), np.full((len(stops), m.nv), np.nan)
    k, cur, code = fused.run(m, d, K=K, nsub=v["nsub"], n=plant.robot.nv, nz=v["nz"], dt=v["dt"], ts=ts,
                             qadr=plant.qadr, vadr=plant.vadr, res=sensor.res, inv=sensor.inv, all_q=sensor.all_quantized,
                             NP=sensor.Npos if sensor.pos_noise else None, NV=sensor.Nvel if sensor.vel_noise else None,
                             QR=(v["QR0"], v["QR1"], v["QR2"]), pstep=v["pstep"], Y=v["Y"], YD=v["YD"], TC=v["TC"], TA=v["TA"],
                             Z=v["Z"], umax=v["umax"], rl=v["rl"], delay=v["dl"], stops=stops, SQ=SQ, SV=SV, bound2=v["bound2"],
                             pdist=v["pdist"], dnres=v["dist"].n_out() if v["dist"] is not None else 2)
    for i in range(len(stops)):
        if stops[i] <= cur and np.all(np.isfinite(SQ[i])):
            snaps[int(stops[i])] = (SQ[i], SV[i])
    if code == 0:
        return K - 1, cur
    if code in (1, 4):
        a, z = v["TA"][k], v["Z"][k + 1]
        x = float(np.dot(a, a) + np.dot(z, z))
        why = "controller_step failed" if code == 4 else "the torque or the controller state is " + (
            "not finite" if not math.isfinite(x) else f"beyond {sp.DIVERGED:g}")
        exc = sp.Diverged(ts[k], why)
    elif code == 5:
        exc = sp.Diverged(cur * h, "the disturbance failed")
    elif code == 2:
        exc = sp.Diverged(cur * h, "MuJoCo: " + (said[0] if said else "a bad position, velocity or acceleration"))
    else:
        x = float(np.sum(d.qpos[plant.qadr] ** 2) + np.sum(d.qvel[plant.vadr] ** 2))
        exc = sp.Diverged(cur * h, "the plant state is " + ("not finite" if not math.isfinite(x) else f"beyond {sp.DIVERGED:g}"))
    exc.k_cur = (k, cur)
    raise exc
