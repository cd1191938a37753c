r"""Robots drawn from an identified region: every draw a physically consistent robot.

An identification's region (:meth:`workbench.ident.identify.Identification.region`) bounds the
*base* parameters :math:`\beta` (combinations of the standard ones, ``beta = G x``). A draw is a
point :math:`\beta` of the ellipsoid :math:`(\beta - \hat\beta)^T \Sigma^{-1} (\beta - \hat\beta)
\le \chi^2_p(\text{level})`:

- ``distribution="normal"`` (default): the normal :math:`\mathcal N(\hat\beta, \Sigma)` conditioned
  on the ellipsoid (a direction uniform on the sphere, a squared radius from the
  :math:`\chi^2_p` distribution truncated at the level, by its inverse CDF: no draw is lost);
- ``distribution="uniform"``: uniform in the ellipsoid (most draws lie near its boundary).

**The robot of a draw.** The base parameters do not determine the standard ones. The robot of
:math:`\beta` is the standard-parameter vector nearest the identified consistent fit
:math:`x_{id}` that has these base parameters and is physically consistent,

.. math::

    x(\beta) = \arg\min_x \Big\lVert \frac{x - x_{id}}{s} \Big\rVert^2
    \quad\text{s.t.}\quad G x = \beta,\quad J_k(x) \succeq \epsilon_k \mathbb 1,\quad
    I_{a,k}, F_{v,k}, F_{c,k} \ge 0

(``s``: :func:`workbench.ident.consistent.parameter_scales`; :math:`J_k` the pseudo-inertia;
:math:`\epsilon_k` = :data:`MARGIN` times the largest eigenvalue of :math:`J_k(x_{id})`, so that
a URDF written with 15 significant digits stays consistent). Its solution without the
inequalities is the null-space correction :math:`x_{id} + S (G S)^+ (\beta - G x_{id})`; when that
is consistent it is the answer (``"how": "null-space"``), otherwise cvxpy with Clarabel solves
the problem (``"projected"``). A draw for which no consistent robot has these base parameters
(the problem is infeasible) is **rejected** and replaced by the next draw of the same seeded
stream; :attr:`Draws.rejected` counts them and :meth:`Draws.info` reports the share. A projected
robot whose base parameters (``G x``, what is recorded) fall outside the region by rounding is
rejected too.

**Drive terms.** The draws carry the drive terms of ``x`` (armature, viscous and Coulomb
friction, the offset: those the region identifies) in their records and files, and a region
sweep simulates them: they are the plant parameters ``plant.armature``, ``plant.viscous``,
``plant.coulomb``, ``plant.offset`` (:func:`plant_drive`, :mod:`workbench.loop.plant`) beside
the rigid part's ``plant.dpi`` (:func:`plant_offsets`). The plant keeps its robot's drive terms
that the region does not identify, and its robot's Coulomb smoothing ``coulomb_velocity``. So a
draw's run is the run of ``plant_robot=`` the robot of ``draws/<i>.urdf`` (its damping and
friction) with the armature (and offset) of ``draws/<i>.json`` as a ``drive`` table.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError
from .consistent import identified_urdf, parameter_scales, pseudo_inertia

__all__ = ["MARGIN", "DISTRIBUTIONS", "Draws", "RobotMap", "robot_map", "draw", "plant_offsets", "plant_drive",
           "check_region_robot"]

#: Smallest pseudo-inertia eigenvalue of a drawn robot, relative to the largest of the identified fit's.
MARGIN = 1e-7
#: How the points of the region are drawn (module docstring).
DISTRIBUTIONS = ("normal", "uniform")
_DRIVE_FILE = {"Ia": "armature", "Fv": "damping", "Fc": "friction", "Fo": "offset"}


def check_region_robot(region, robot, what="design"):
    """A one-line error unless ``region`` was identified on a robot with ``robot``'s joints and kinematics
    (its inertial parameters may differ: a design may use the identified URDF as its model)."""
    if getattr(region, "robot", None) is None or getattr(region, "columns", None) is None:
        raise WorkbenchError("the region has no robot: use an identification's region (ident.region(level))")
    r = region.robot
    if list(r.joint_names) != list(robot.joint_names) or r.nv != robot.nv:
        raise WorkbenchError(f"the region is of robot '{r.name}' ({', '.join(r.joint_names)}), "
                             f"the {what} of robot '{robot.name}' ({', '.join(robot.joint_names)})")
    a, b = r.model, robot.model
    same = a.njoints == b.njoints and all(
        np.allclose(a.jointPlacements[i].homogeneous, b.jointPlacements[i].homogeneous, rtol=1e-9, atol=1e-12)
        for i in range(1, a.njoints))
    if not same:
        raise WorkbenchError(f"the region is of robot '{r.name}', whose joint placements differ from the {what}'s robot "
                             f"'{robot.name}'")


class RobotMap:
    """``beta -> x(beta)`` of a region (module docstring), built once per region."""

    def __init__(self, region):
        cols, base = region.columns, region.base
        if region.standard is None or cols is None or base is None:
            raise WorkbenchError("the region has no standard parameters: use an identification's region (ident.region(level))")
        self.region = region
        self.cols, self.G = cols, np.asarray(base.grouping, float)
        self.nv = cols.robot.nv
        self.x_id = np.asarray(region.standard, float)
        self.s = parameter_scales(cols, cols.nominal())
        self.GSp = np.linalg.pinv(self.G * self.s[None, :])
        self.eps = [MARGIN * max(float(np.linalg.eigvalsh(pseudo_inertia(self.x_id[10 * k:10 * k + 10]))[-1]), 0.0)
                    for k in range(self.nv)]
        self.nonneg = [j for j, nm in enumerate(cols.names) if nm.split("_")[0] in ("Ia", "Fv", "Fc")]
        self._prob = None

    def consistent(self, x, factor=1.0):
        """Whether ``x`` meets the draw's constraints (pseudo-inertia margin times ``factor``, drive terms >= 0)."""
        for k in range(self.nv):
            if np.linalg.eigvalsh(pseudo_inertia(x[10 * k:10 * k + 10]))[0] < factor * self.eps[k]:
                return False
        return bool(np.all(x[self.nonneg] >= 0))

    def _problem(self):
        import cvxpy as cp

        x, b = cp.Variable(self.cols.n), cp.Parameter(self.G.shape[0])
        cons = [self.G @ x == b]
        E = [pseudo_inertia(np.eye(10)[j]) for j in range(10)]
        for k in range(self.nv):
            J = sum(x[10 * k + j] * E[j] for j in range(10))
            cons.append(0.5 * (J + J.T) - self.eps[k] * np.eye(4) >> 0)
        cons += [x[j] >= 0 for j in self.nonneg]
        prob = cp.Problem(cp.Minimize(cp.sum_squares(cp.multiply(1.0 / self.s, x - self.x_id))), cons)
        return prob, x, b

    def __call__(self, beta):
        """``(x, how)``: the robot of ``beta``, ``how`` "null-space" or "projected"; ``(None, reason)`` if there is none."""
        beta = np.asarray(beta, float)
        x = self.x_id + self.s * (self.GSp @ (beta - self.G @ self.x_id))
        if self.consistent(x):
            return x, "null-space"
        import cvxpy as cp

        if self._prob is None:
            self._prob = self._problem()
        prob, xv, b = self._prob
        b.value = beta
        try:
            prob.solve(solver=cp.CLARABEL)
        except cp.error.SolverError as exc:
            return None, f"solver error: {str(exc)[:60]}"
        if prob.status not in ("optimal", "optimal_inaccurate") or xv.value is None:
            return None, f"no consistent robot ({prob.status})"
        x = np.asarray(xv.value, float)
        x[self.nonneg] = np.maximum(x[self.nonneg], 0.0)
        return (x, "projected") if self.consistent(x, 0.5) else (None, "no consistent robot (margin not met)")


def robot_map(region):
    """The :class:`RobotMap` of ``region`` (cached on it)."""
    return region.cached("robot_map", lambda: RobotMap(region))


@dataclass
class Draws:
    """Robots drawn from a region (:func:`draw`).

    Attributes
    ----------
    region : workbench.ident.estimate.Region
    beta : ndarray (N, p)
        Every draw's base parameters, ``G x`` of its robot (inside the region).
    standard : ndarray (N, n)
        Every draw's standard parameters (ten per link, then the drive terms).
    how : list of str
        ``"null-space"`` or ``"projected"`` per draw.
    tried, rejected : int
        Points drawn, and those without a consistent robot (or outside the region after projection).
    seed : int
    distribution : str
    reasons : dict
        ``{reason: count}`` of the rejected points.
    """

    region: object
    beta: np.ndarray
    standard: np.ndarray
    how: list
    tried: int
    rejected: int
    seed: int
    distribution: str
    reasons: dict = field(default_factory=dict)

    def __len__(self):
        return len(self.how)

    def drive(self, i):
        """``{"armature": [...], "damping": [...], "friction": [...], ...}`` of draw ``i`` (the terms identified)."""
        cols = self.region.columns
        nv = cols.robot.nv
        return {_DRIVE_FILE[t]: self.standard[i, 10 * nv + j * nv:10 * nv + (j + 1) * nv].tolist()
                for j, t in enumerate(cols.terms)}

    def mahalanobis2(self):
        """``(beta - centre)^T Sigma^-1 (beta - centre)`` of every draw (all ``<= region.radius2``)."""
        return np.array([self.region.mahalanobis2(b) for b in self.beta])

    def info(self):
        """The draws' bookkeeping: how many points were tried, rejected (and why), projected."""
        n = len(self)
        return {"draws": n, "tried": self.tried, "rejected": self.rejected,
                "rejected_share": self.rejected / self.tried if self.tried else 0.0,
                "projected": int(sum(h == "projected" for h in self.how)),
                "projected_share": float(np.mean([h == "projected" for h in self.how])) if n else 0.0,
                "reasons": dict(self.reasons), "seed": self.seed, "distribution": self.distribution,
                "level": self.region.level, "radius2": self.region.radius2,
                "rule": "a point without a consistent robot is rejected and the next point of the seeded stream taken"}

    def urdf_text(self, i):
        """The URDF of draw ``i`` (rigid part; ``<dynamics damping friction>`` from its drive terms)."""
        return identified_urdf(self.region.robot, self.standard[i], self.region.columns.terms)

    def write(self, folder):
        """``draws/<i>.urdf``, ``draws/<i>.json`` (base parameters, drive terms, standard parameters) and
        ``draws/draws.json`` (:meth:`info`) under ``folder``; returns the ``draws`` folder."""
        out = Path(folder) / "draws"
        out.mkdir(parents=True, exist_ok=True)
        names, std = self.region.names, self.region.columns.names
        for i in range(len(self)):
            (out / f"{i}.urdf").write_text(self.urdf_text(i))
            rec = {"index": i, "robot": self.region.robot.name, "how": self.how[i],
                   "mahalanobis2": self.region.mahalanobis2(self.beta[i]), "radius2": self.region.radius2,
                   "base": dict(zip(names, map(float, self.beta[i]))), "drive": self.drive(i),
                   "standard": dict(zip(std, map(float, self.standard[i])))}
            (out / f"{i}.json").write_text(json.dumps(rec, indent=1) + "\n")
        (out / "draws.json").write_text(json.dumps(self.info(), indent=1) + "\n")
        return out


def _points(region, rng, m, distribution):
    """``m`` points of the ellipsoid (module docstring)."""
    from scipy.stats import chi2

    p = region.centre.size
    d = rng.standard_normal((m, p))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    u = rng.random(m)
    if distribution == "normal":
        rho = np.sqrt(chi2.ppf(u * region.level, p))
    else:
        rho = np.sqrt(region.radius2) * u ** (1.0 / p)
    return region.centre + (d * rho[:, None]) @ region.factor().T


def draw(region, samples, seed=0, distribution="normal", *, max_tries=None):
    """``samples`` robots from ``region`` (module docstring): :class:`Draws`.

    Parameters
    ----------
    region : workbench.ident.estimate.Region
    samples : int
        Number of robots (> 0).
    seed : int
    distribution : {"normal", "uniform"}
    max_tries : int, optional
        Stop with an error after this many points (default ``20 samples + 100``).
    """
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples <= 0:
        raise WorkbenchError(f"samples must be a positive integer, got {samples!r}")
    if distribution not in DISTRIBUTIONS:
        raise WorkbenchError(f"distribution must be one of {', '.join(DISTRIBUTIONS)}, got {distribution!r}")
    rmap = robot_map(region)
    rng = np.random.default_rng(seed)
    max_tries = max_tries or 20 * int(samples) + 100
    B, X, how, reasons = [], [], [], {}
    tried = 0
    while len(how) < samples:
        if tried >= max_tries:
            raise WorkbenchError(f"region draws: {tried} points drawn, {tried - len(how)} without a consistent robot; "
                                 f"only {len(how)} of {samples} robots")
        for b in _points(region, rng, min(samples - len(how), 256), distribution):
            tried += 1
            x, h = rmap(b)
            bx = None
            if x is not None:
                bx = rmap.G @ x
                if not region.contains(bx):
                    x, h = None, "outside the region after projection"
            if x is None:
                reasons[h] = reasons.get(h, 0) + 1
                continue
            B.append(bx)
            X.append(x)
            how.append(h)
            if len(how) == samples:
                break
    return Draws(region, np.array(B), np.array(X), how, tried, tried - len(how), int(seed), distribution, reasons)


def plant_offsets(region, robot, standard):
    """The plant parameter ``plant.dpi`` of standard-parameter rows (``(N, n)`` or ``(n,)``): the rigid part
    minus ``robot``'s parameters, per body (the closed loop adds them to :func:`workbench.loop.plant.true_pi`)."""
    x = np.atleast_2d(np.asarray(standard, float))
    nr = 10 * robot.nv
    pi0 = np.asarray(robot.symbolic().pi, float).ravel()[:nr]  # the rigid part (drive terms follow it)
    out = x[:, :nr] - pi0[None, :]  # the drive terms x[:, nr:]: plant_drive
    return out if np.ndim(standard) > 1 else out[0]


def plant_drive(region, standard):
    """``{"plant.armature" | "plant.viscous" | "plant.coulomb" | "plant.offset": values}`` of standard-parameter
    rows (``(N, n)``: arrays ``(N, nv)``; ``(n,)``: ``(nv,)``): the drive terms the region identifies
    (``region.columns.terms``), armature and friction clipped at 0 as in the draws' files; ``{}`` without."""
    from ..model.drive import DRIVE_TERMS

    x = np.atleast_2d(np.asarray(standard, float))
    cols = region.columns
    nv, nr = cols.robot.nv, cols.nrigid
    out = {}
    for j, t in enumerate(cols.terms):
        v = x[:, nr + j * nv:nr + (j + 1) * nv]
        v = v if t == "Fo" else np.maximum(v, 0.0)
        out[f"plant.{DRIVE_TERMS[t]}"] = v if np.ndim(standard) > 1 else v[0]
    return out
