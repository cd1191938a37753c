r"""Excitation design: a Fourier trajectory whose base regressor is well conditioned.

``wb.excitation(robot, harmonics=5, base_frequency=0.1, periods=1, limits=None, seed=0)``
designs the coefficients of a finite Fourier series per joint (:mod:`workbench.ident.fourier`)
that make the identification regressor (:mod:`workbench.ident.columns`: rigid body plus the
drive-term columns) as well conditioned as the limits allow.

**The metric** (``"condition_number"``): the 2-norm condition number of the base regressor
``W_b`` stacked over the trajectory's samples with every column scaled to unit norm,
:math:`\kappa(W_b D)`, :math:`D = \mathrm{diag}(1/\lVert w_j \rVert)` (Coulomb columns
``sign(qd)``). Scaling the columns makes it independent of the parameters' units; it is the
square root of the eigenvalue ratio of the normalized information matrix
:math:`\bar A = D W_b^T W_b D` (unit diagonal).

**The optimization.** IPOPT (in CasADi) with exact gradients (CasADi's reverse mode through
the regressor at every design sample) minimizes the smooth surrogate
:math:`-\log\det \bar A` (with :math:`\operatorname{tr}\bar A = p` fixed, the log-det is largest
when the eigenvalues are equal; it is computed by a Cholesky factorisation written out in
CasADi), with the smooth Coulomb column :math:`\tanh(\dot q/v_s)`. All constraints are linear
in the coefficients, on a grid of :data:`GRID_PER_HARMONIC` points per period of the highest
harmonic: the position limits, ``|qd| <= vmax``, ``|qdd| <= amax``, and rest at ``t = 0`` (so at
the start and end of every period). IPOPT starts from ``starts`` seeded random trajectories at
half the limits; the design with the lowest true metric wins. The reported condition number
is the true metric (``sign(qd)``) on the output samples.

**Limits.** Position and velocity from the URDF (Pinocchio's ``lowerPositionLimit``,
``upperPositionLimit``, ``velocityLimit``; a bound above 1e10 or a zero velocity limit is
treated as absent: :data:`DEFAULT_VELOCITY`; so is a position range with lower >= upper), acceleration :data:`DEFAULT_ACCELERATION`.
``limits={"position": (lo, hi), "velocity": v, "acceleration": a}`` overrides them: a scalar
(a pair for position) for every joint, a list per joint, or a ``{joint name: value}`` dict
for some joints.
"""
from __future__ import annotations

import json
import time
from dataclasses import dataclass, field

import casadi as ca
import click
import numpy as np

from ..errors import WorkbenchError
from . import fourier
from .columns import SMOOTH_VELOCITY, base_set, columns

__all__ = ["DEFAULT_ACCELERATION", "DEFAULT_VELOCITY", "GRID_PER_HARMONIC", "Excitation", "excitation",
           "random_excitation", "resolve_limits", "condition_number", "excite_command"]

#: Joint acceleration limit (rad/s^2 or m/s^2) when the user gives none (URDFs have none).
DEFAULT_ACCELERATION = 10.0
#: Velocity limit when the URDF has none.
DEFAULT_VELOCITY = 2.0
#: Design and constraint grid points per period of the highest harmonic.
GRID_PER_HARMONIC = 40


def _per_joint(value, names, what, pair=False):
    n = len(names)
    if isinstance(value, dict):
        bad = sorted(set(value) - set(names))
        if bad:
            raise WorkbenchError(f"limits: unknown joint(s) {', '.join(bad)} in {what}; joints: {', '.join(names)}")
        return {names.index(k): v for k, v in value.items()}
    arr = np.asarray(value, dtype=float)
    if pair and arr.shape == (2,):
        return {k: arr for k in range(n)}
    if arr.ndim == (1 if pair else 0):
        return {k: arr for k in range(n)}
    if arr.shape[0] != n:
        raise WorkbenchError(f"limits: {what} needs one value per joint ({n}), got {arr.shape[0]}")
    return {k: arr[k] for k in range(n)}


def resolve_limits(robot, limits=None):
    """``{"position": [[lo, hi], ...], "velocity": [...], "acceleration": [...]}`` (per joint, SI)."""
    m = robot.model
    names = robot.joint_names
    lo, hi = np.array(m.lowerPositionLimit, float), np.array(m.upperPositionLimit, float)
    none = (np.abs(lo) > 1e10) | (np.abs(hi) > 1e10) | (lo >= hi)  # no limit (a URDF without <limit> gives 0, 0)
    lo[none], hi[none] = -np.inf, np.inf
    v = np.array(m.velocityLimit, float)
    v[(v <= 0) | (v > 1e10)] = DEFAULT_VELOCITY
    a = np.full(robot.nv, DEFAULT_ACCELERATION)
    limits = dict(limits or {})
    bad = sorted(set(limits) - {"position", "velocity", "acceleration"})
    if bad:
        raise WorkbenchError(f"limits: unknown key(s) {', '.join(bad)}; known: position, velocity, acceleration")
    for k, val in _per_joint(limits.get("position", {}), names, "position", pair=True).items():
        val = np.asarray(val, float)
        if val.shape != (2,) or not val[0] < val[1]:
            raise WorkbenchError(f"limits: position of {names[k]} must be a pair lo < hi, got {val.tolist()}")
        lo[k], hi[k] = val
    for key, arr in (("velocity", v), ("acceleration", a)):
        for k, val in _per_joint(limits.get(key, {}), names, key).items():
            if not (np.isfinite(val) and float(val) > 0):
                raise WorkbenchError(f"limits: {key} of {names[k]} must be a positive number, got {val}")
            arr[k] = float(val)
    return {"position": np.column_stack([lo, hi]), "velocity": v, "acceleration": a}


def condition_number(W, cols=None):
    """:math:`\\kappa(W D)`, ``W``'s columns (``cols``, default all) scaled to unit norm."""
    W = W if cols is None else W[:, cols]
    nrm = np.linalg.norm(W, axis=0)
    if np.any(nrm == 0):
        return float("inf")
    s = np.linalg.svd(W / nrm, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


@dataclass
class Excitation:
    """A designed excitation trajectory.

    Attributes
    ----------
    robot : workbench.Robot
    coefficients : ndarray, shape (2 L + 1, n)
        Per joint (column): ``a_1..a_L, b_1..b_L, q0`` (:mod:`workbench.ident.fourier`).
    harmonics, base_frequency, periods
    limits : dict
        The limits used (:func:`resolve_limits`).
    condition_number : float
        The metric on the output samples (module docstring).
    terms : tuple of str
        The drive terms whose columns were included.
    info : dict
        Solver details (starts, IPOPT status, seconds, the metric of every start).
    """

    robot: object
    coefficients: np.ndarray
    harmonics: int
    base_frequency: float
    periods: int
    limits: dict
    condition_number: float
    terms: tuple
    rate: float = 100.0
    info: dict = field(default_factory=dict)

    @property
    def duration(self):
        return self.periods / self.base_frequency

    def samples(self, rate=None):
        """``(t, q, qd, qdd)`` at ``rate`` Hz (default :attr:`rate`) over the whole duration, both ends included."""
        rate = float(rate or self.rate)
        n = int(round(self.duration * rate))
        t = np.arange(n + 1) / rate
        return (t, *fourier.evaluate(self.coefficients, t, self.harmonics, self.base_frequency))

    def reference(self):
        """The trajectory as a :class:`workbench.Reference` (closed form; held at rest after the end)."""
        from ..components.base import Reference

        X, L, f0, T = self.coefficients, self.harmonics, self.base_frequency, self.duration
        n = X.shape[1]

        def law(c):
            if c.n != n:
                raise WorkbenchError(f"reference excitation: {n} joints, the robot has {c.n}")
            tt = ca.fmin(ca.fmax(c.t, 0), T)
            inside = ca.if_else((c.t >= 0) * (c.t <= T), 1, 0)
            w = 2 * np.pi * f0 * np.arange(1, L + 1)
            s, co = ca.sin(ca.DM(w) * tt), ca.cos(ca.DM(w) * tt)
            q, qd, qdd = [], [], []
            for k in range(n):
                a, b, q0 = ca.DM(X[:L, k]), ca.DM(X[L:2 * L, k]), float(X[-1, k])
                q.append(q0 + ca.sum1(a / w * s - b / w * co))
                qd.append(inside * ca.sum1(a * co + b * s))
                qdd.append(inside * ca.sum1(ca.DM(w) * (b * co - a * s)))
            return ca.vertcat(*q), ca.vertcat(*qd), ca.vertcat(*qdd)

        return Reference("excitation", law, params={},
                         doc=f"Fourier excitation, {L} harmonics of {f0:g} Hz, {self.periods} period(s)")

    def to_json(self):
        names = self.robot.joint_names
        L = self.harmonics
        return {
            "robot": self.robot.name,
            "joints": names,
            "condition_number": self.condition_number,
            "metric": "2-norm condition number of the base regressor over the samples of excitation.csv, "
                      "columns scaled to unit norm; drive-term columns " + ", ".join(self.terms),
            "harmonics": L,
            "base_frequency": self.base_frequency,
            "periods": self.periods,
            "duration": self.duration,
            "rate": self.rate,
            "coefficients": {j: {"a": self.coefficients[:L, k].tolist(), "b": self.coefficients[L:2 * L, k].tolist(),
                                 "q0": float(self.coefficients[-1, k])} for k, j in enumerate(names)},
            "limits": {"position": {j: [float(x) if np.isfinite(x) else None for x in self.limits["position"][k]]
                                    for k, j in enumerate(names)},
                       "velocity": dict(zip(names, map(float, self.limits["velocity"]))),
                       "acceleration": dict(zip(names, map(float, self.limits["acceleration"])))},
            "solver": self.info,
        }

    def write(self, folder):
        """Write ``excitation.csv`` and ``excitation.json`` into ``folder`` (an existing folder)."""
        from pathlib import Path

        folder = Path(folder)
        t, q, qd, qdd = self.samples()
        names = self.robot.joint_names
        header = ["t"] + [f"{p}_{j}" for p in ("q", "qd", "qdd") for j in names]
        data = np.column_stack([t, q, qd, qdd])
        lines = [",".join(header)] + [",".join(f"{x:.10g}" for x in row) for row in data]
        (folder / "excitation.csv").write_text("\n".join(lines) + "\n")
        (folder / "excitation.json").write_text(json.dumps(self.to_json(), indent=2) + "\n")


def _cholesky_logdet(p):
    """SX Function ``S -> log det(D S D)``, ``D = diag(S)^{-1/2}``: the normalized information matrix's log-det."""
    S = ca.SX.sym("S", p, p)
    d = 1 / ca.sqrt(ca.diag(S))
    A = S * (d @ d.T)
    L = [[None] * p for _ in range(p)]
    out = 0
    for j in range(p):
        s = A[j, j]
        for k in range(j):
            s = s - L[j][k] ** 2
        L[j][j] = ca.sqrt(s)
        out = out + ca.log(s)
        for i in range(j + 1, p):
            s = A[i, j]
            for k in range(j):
                s = s - L[i][k] * L[j][k]
            L[i][j] = s / L[j][j]
    return ca.Function("logdet", [S], [out])


def _design_grid(harmonics, base_frequency):
    n = GRID_PER_HARMONIC * int(harmonics)
    return np.arange(n) / (n * float(base_frequency))


def _check_args(harmonics, base_frequency, periods):
    if not (isinstance(harmonics, (int, np.integer)) and 1 <= harmonics <= 50):
        raise WorkbenchError(f"excitation: harmonics must be an integer in 1..50, got {harmonics!r}")
    if not (np.isfinite(base_frequency) and base_frequency > 0):
        raise WorkbenchError(f"excitation: base_frequency must be a positive number (Hz), got {base_frequency!r}")
    if not (isinstance(periods, (int, np.integer)) and periods >= 1):
        raise WorkbenchError(f"excitation: periods must be a positive integer, got {periods!r}")


def _metric(cols, base, X, harmonics, base_frequency, t):
    q, qd, qdd = fourier.evaluate(X, t, harmonics, base_frequency)
    return condition_number(cols.numeric(q.T, qd.T, qdd.T), base.columns)


def random_excitation(robot, harmonics=5, base_frequency=0.1, periods=1, limits=None, seed=0, *, fraction=0.5,
                      friction=("viscous", "coulomb"), armature=True, rate=100.0):
    """A seeded random Fourier trajectory scaled to ``fraction`` of the limits (the baseline of the design)."""
    _check_args(harmonics, base_frequency, periods)
    cols = columns(robot, friction, armature)
    base = base_set(cols)
    lim = resolve_limits(robot, limits)
    grid = _design_grid(harmonics, base_frequency)
    X = fourier.random_coefficients(robot.nv, harmonics, np.random.default_rng(seed))
    X = fourier.scale_to_limits(X, grid, harmonics, base_frequency, lim["position"][:, 0], lim["position"][:, 1],
                                lim["velocity"], lim["acceleration"], fraction)
    ex = Excitation(robot, X, harmonics, float(base_frequency), periods, lim, 0.0, cols.terms, rate,
                    {"method": f"random, {fraction:g} of the limits", "seed": seed})
    ex.condition_number = _metric(cols, base, X, harmonics, base_frequency, ex.samples()[0])
    return ex


def excitation(robot, harmonics=5, base_frequency=0.1, periods=1, limits=None, seed=0, *,
               friction=("viscous", "coulomb"), armature=True, starts=1, rate=100.0, max_iter=100):
    """Design an excitation trajectory (module docstring).

    Parameters
    ----------
    robot : workbench.Robot or str
    harmonics : int
        ``L``, harmonics per joint.
    base_frequency : float
        :math:`f_0` (Hz); one period lasts ``1 / f0`` s.
    periods : int
        Periods in the output (the trajectory is periodic; the design is over one).
    limits : dict, optional
        Overrides of the URDF's limits (:func:`resolve_limits`).
    seed : int
        Seeds the random starting trajectories.
    friction, armature
        The drive-term columns included (:func:`workbench.ident.columns.drive_terms`).
    starts : int
        IPOPT runs from different seeded starts; the best is kept.
    rate : float
        Sample rate (Hz) of :meth:`Excitation.samples` and ``excitation.csv``.

    Returns
    -------
    Excitation
    """
    from ..model.robots import Robot, load_robot

    robot = robot if isinstance(robot, Robot) else load_robot(robot)
    _check_args(harmonics, base_frequency, periods)
    t0 = time.perf_counter()
    L, n = int(harmonics), robot.nv
    cols = columns(robot, friction, armature)
    base = base_set(cols)
    lim = resolve_limits(robot, limits)
    grid = _design_grid(L, base_frequency)
    P, Pd, Pdd = fourier.basis(grid, L, base_frequency)
    nc = 2 * L + 1
    # objective: -logdet of the normalized information matrix over the design grid
    x = ca.MX.sym("x", nc * n)
    Xm = ca.reshape(x, nc, n)
    q, qd, qdd = (ca.mtimes(ca.DM(B), Xm).T for B in (P, Pd, Pdd))
    qs, vs, as_ = ca.SX.sym("q", n), ca.SX.sym("v", n), ca.SX.sym("a", n)
    Yt = ca.Function("Ybt", [qs, vs, as_], [cols.symbolic(qs, vs, as_)[:, base.columns].T])
    WT = Yt.map(grid.size)(q, qd, qdd)  # p x (n N)
    S = ca.mtimes(WT, WT.T)
    f = -_cholesky_logdet(base.rank)(S)
    # linear constraints: limits on the grid, rest at t = 0
    E = fourier.rest_constraints(L)
    blocks, lbg, ubg = [], [], []
    for k in range(n):
        lo, hi = lim["position"][k]
        for B, lb, ub in ((P, lo, hi), (Pd, -lim["velocity"][k], lim["velocity"][k]),
                          (Pdd, -lim["acceleration"][k], lim["acceleration"][k]), (E, 0.0, 0.0)):
            G = np.zeros((B.shape[0], nc * n))
            G[:, k * nc:(k + 1) * nc] = B
            blocks.append(G)
            lbg += [lb if np.isfinite(lb) else -1e20] * B.shape[0]
            ubg += [ub if np.isfinite(ub) else 1e20] * B.shape[0]
    G = np.vstack(blocks)
    g = ca.mtimes(ca.DM(ca.sparsify(ca.DM(G))), x)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.hessian_approximation": "limited-memory",
            "ipopt.max_iter": int(max_iter), "ipopt.tol": 1e-5, "ipopt.sb": "yes"}
    solver = ca.nlpsol("excite", "ipopt", {"x": x, "f": f, "g": g}, opts)
    rng = np.random.default_rng(seed)
    out_t = np.arange(int(round(rate / base_frequency)) + 1) / rate
    fine = np.linspace(0, 1 / base_frequency, 20 * grid.size + 1)
    runs, best = [], None
    for s in range(max(1, int(starts))):
        X0 = fourier.scale_to_limits(fourier.random_coefficients(n, L, rng), grid, L, base_frequency,
                                     lim["position"][:, 0], lim["position"][:, 1], lim["velocity"],
                                     lim["acceleration"], 0.5)
        sol = solver(x0=X0.T.ravel(), lbg=lbg, ubg=ubg)
        X = np.asarray(sol["x"]).reshape(n, nc).T
        # the limits hold on the grid; between its points a limit may be crossed by a hair: shrink the
        # harmonic part of that joint (q0 is the mean of q, inside its bounds, so positions stay inside)
        ratio = fourier.limit_ratio(X, fine, L, base_frequency, lim["position"][:, 0], lim["position"][:, 1],
                                    lim["velocity"], lim["acceleration"])
        X[:-1] /= np.maximum(ratio, 1.0) * (1 + 1e-9)
        kappa = _metric(cols, base, X, L, base_frequency, out_t)
        status = solver.stats()["return_status"]
        runs.append({"start": s, "status": status, "iterations": int(solver.stats()["iter_count"]),
                     "condition_number": kappa})
        if best is None or kappa < best[0]:
            best = (kappa, X)
    kappa, X = best
    info = {"method": "IPOPT (CasADi, exact gradients, limited-memory Hessian) on -logdet of the normalized "
                      "information matrix", "seed": seed, "starts": runs, "design_grid": int(grid.size),
            "smooth_coulomb_velocity": SMOOTH_VELOCITY, "seconds": round(time.perf_counter() - t0, 2)}
    ex = Excitation(robot, X, L, float(base_frequency), int(periods), lim, kappa, cols.terms, float(rate), info)
    ex.condition_number = _metric(cols, base, X, L, base_frequency, ex.samples()[0])
    return ex


@click.command("excite")
@click.option("--robot", "robot_name", required=True, help="Robot name or URDF path.")
@click.option("--out", required=True, type=click.Path(), help="Output folder (excitation.csv, excitation.json).")
@click.option("--harmonics", default=5, show_default=True, type=int, help="Harmonics per joint.")
@click.option("--base-frequency", default=0.1, show_default=True, type=float, help="Base frequency (Hz).")
@click.option("--periods", default=1, show_default=True, type=int, help="Periods in the output.")
@click.option("--seed", default=0, show_default=True, type=int, help="Seed of the random starts.")
def excite_command(robot_name, out, harmonics, base_frequency, periods, seed):
    """Design an excitation trajectory for identification (Fourier series, well-conditioned base regressor)."""
    from ..io.output import output_dir

    ex = excitation(robot_name, harmonics=harmonics, base_frequency=base_frequency, periods=periods, seed=seed)
    with output_dir(out, command="workbench excite") as folder:
        ex.write(folder)
    click.echo(f"condition number {ex.condition_number:.2f} ({harmonics} harmonics of {base_frequency:g} Hz, "
               f"{ex.info['seconds']:.1f} s): {out}")
