r"""Standard references: joint trajectories ``qr(t)`` with their derivatives.

Every factory returns a :class:`workbench.Reference`; values given to a factory become the
parameter defaults (and can still be overridden per run: ``reference={"omega": 2.0}``).
Data that are not numbers to override (waypoint tables, file names) are factory arguments.
References are in joint coordinates (an angle for a continuous joint); the closed-loop
builder maps them onto the configuration manifold.
"""
from __future__ import annotations

import csv as _csv
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .base import Param, Reference

__all__ = ["sinusoid", "quintic", "spline", "csv"]


def sinusoid(amplitude=0.5, omega=1.0, phase=0.0, offset=0.0):
    r"""Per-joint sinusoid.

    .. math::

        q_{r,i}(t) = \mathrm{offset}_i + A_i \sin(\omega_i t + \varphi_i)

    with its exact derivatives. Scalars broadcast to every joint.
    """

    def law(c):
        A, w, ph, off = c.p["amplitude"], c.p["omega"], c.p["phase"], c.p["offset"]
        arg = w * c.t + ph
        return off + A * ca.sin(arg), A * w * ca.cos(arg), -A * w**2 * ca.sin(arg)

    return Reference(
        "sinusoid",
        law,
        params={
            "amplitude": Param(amplitude, size="n", doc="A (rad or m)"),
            "omega": Param(omega, size="n", doc="omega (rad/s)"),
            "phase": Param(phase, size="n", doc="phi (rad)"),
            "offset": Param(offset, size="n", doc="offset (rad or m)"),
        },
        doc="qr = offset + A sin(omega t + phi)",
    )


def quintic(q0=0.0, q1=0.5, t0=0.0, t1=2.0):
    r"""Quintic point-to-point move from ``q0`` to ``q1`` over ``[t0, t1]``, constant outside.

    .. math::

        \sigma = \min\!\left(1, \max\!\left(0, \tfrac{t - t_0}{t_1 - t_0}\right)\right),\qquad
        q_r = q_0 + (q_1 - q_0)(10\sigma^3 - 15\sigma^4 + 6\sigma^5),

        \dot q_r = \frac{q_1 - q_0}{T}(30\sigma^2 - 60\sigma^3 + 30\sigma^4),\qquad
        \ddot q_r = \frac{q_1 - q_0}{T^2}(60\sigma - 180\sigma^2 + 120\sigma^3),\qquad T = t_1 - t_0,

    so velocity and acceleration are zero at both ends (``qr`` is C2 in time).

    Parameters
    ----------
    q0, q1 : float or array_like
        Start and end (joint coordinates), scalars broadcast to every joint.
    t0, t1 : float
        Start and end times, ``0 <= t0 < t1`` (checked here; an override ``t1 <= t0`` is
        clamped to a move of 1e-9 s).
    """
    if not (np.isscalar(t0) and np.isscalar(t1)) or not float(t1) > float(t0):
        raise WorkbenchError(f"reference quintic: needs scalar times t0 < t1, got t0={t0!r}, t1={t1!r}")

    def law(c):
        a, b, ta, tb = c.p["q0"], c.p["q1"], c.p["t0"], c.p["t1"]
        T = ca.fmax(tb - ta, 1e-9)
        sg = ca.fmin(1, ca.fmax(0, (c.t - ta) / T))
        d = b - a
        qr = a + d * (10 * sg**3 - 15 * sg**4 + 6 * sg**5)
        qrd = d * (30 * sg**2 - 60 * sg**3 + 30 * sg**4) / T
        qrdd = d * (60 * sg - 180 * sg**2 + 120 * sg**3) / T**2
        return qr, qrd, qrdd

    return Reference(
        "quintic",
        law,
        params={
            "q0": Param(q0, size="n", doc="start (rad or m)"),
            "q1": Param(q1, size="n", doc="end (rad or m)"),
            "t0": Param(t0, lo=0.0, doc="start time (s)"),
            "t1": Param(t1, lo=0.0, strict=True, doc="end time (s), > t0"),
        },
        doc="quintic point-to-point q0 -> q1 over [t0, t1], zero velocity and acceleration at both ends",
    )


# ---------------------------------------------------------------------------
def samples(times, values, what):
    """Checked ``(t, Y)``: ``t`` strictly increasing (N >= 2), ``Y`` N x m, finite."""
    t = np.asarray(times, dtype=float).ravel()
    Y = np.asarray(values, dtype=float)
    if Y.ndim == 1:
        Y = Y[:, None]
    if Y.ndim != 2 or Y.shape[0] != t.size:
        raise WorkbenchError(f"{what}: values must be an array of shape ({t.size}, m) (one row per time), got {Y.shape}")
    if t.size < 2:
        raise WorkbenchError(f"{what}: needs at least 2 samples, got {t.size}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(Y))):
        raise WorkbenchError(f"{what}: times and values must be finite")
    bad = np.nonzero(np.diff(t) <= 0)[0]
    if bad.size:
        k = int(bad[0])
        raise WorkbenchError(f"{what}: t must be strictly increasing, t[{k + 1}] = {t[k + 1]:g} after t[{k}] = {t[k]:g}")
    return t, Y


def read_samples(path, what, *, first="t"):
    """Read a CSV file of samples: header ``t, name1, ..., namem``, then numeric rows.

    Returns ``(names, t, Y)`` with ``Y`` of shape ``(N, m)``. Every problem (missing file,
    bad header, non-numeric cell, wrong number of columns, non-increasing ``t``) is a
    one-line :class:`WorkbenchError` naming the file (and the line).
    """
    p = Path(path)
    if not p.is_file():
        raise WorkbenchError(f"{what}: no such file {p.name!r}")
    try:
        text = p.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise WorkbenchError(f"{what}: cannot read {p.name}: {exc.__class__.__name__}") from None
    rows = [r for r in _csv.reader(text.splitlines()) if r and any(x.strip() for x in r)]
    if not rows:
        raise WorkbenchError(f"{what}: {p.name} is empty")
    header = [h.strip() for h in rows[0]]
    if len(header) < 2 or header[0] != first or any(not h for h in header[1:]):
        raise WorkbenchError(f"{what}: {p.name}: header must be '{first}, name1, ...' (at least 2 columns), got {', '.join(header)!r}")
    data = []
    for k, r in enumerate(rows[1:], start=2):
        if len(r) != len(header):
            raise WorkbenchError(f"{what}: {p.name} line {k}: {len(r)} columns, the header has {len(header)}")
        try:
            data.append([float(x) for x in r])
        except ValueError:
            raise WorkbenchError(f"{what}: {p.name} line {k}: non-numeric value in {', '.join(x.strip() for x in r)!r}") from None
    if not data:
        raise WorkbenchError(f"{what}: {p.name} has a header but no samples")
    D = np.asarray(data)
    t, Y = samples(D[:, 0], D[:, 1:], f"{what}: {p.name}")
    return header[1:], t, Y


def piecewise_cubic(t, knots, coeffs):
    r"""A piecewise cubic of ``t`` (SX) and its first two derivatives, constant outside.

    ``coeffs`` has shape ``(4, N - 1, m)`` as :attr:`scipy.interpolate.CubicSpline.c`
    (highest power first); with ``t_c = min(max(t, t_0), t_{N-1})`` on ``[t_k, t_{k+1})``

    .. math::

        y(t) = \sum_{j=0}^{3} c_{j,k} (t_c - t_k)^{3 - j},\qquad
        \dot y = [t_0 \le t \le t_{N-1}]\, y'(t_c),\qquad \ddot y = [t_0 \le t \le t_{N-1}]\, y''(t_c),

    so ``y`` holds its end values outside ``[t_0, t_{N-1}]`` with zero derivatives. The
    active piece's coefficients are selected by a telescoping sum of step indicators
    ``[t >= t_k]``: ``O(N m)`` operations and one polynomial per component.
    """
    knots = np.asarray(knots, dtype=float)
    c = np.asarray(coeffs, dtype=float)
    N = knots.size
    tc = ca.fmin(ca.fmax(t, float(knots[0])), float(knots[-1]))
    coef = [ca.DM(c[j, 0]) for j in range(4)]
    origin = ca.SX(float(knots[0]))
    for k in range(1, N - 1):
        on = ca.if_else(tc >= float(knots[k]), 1, 0)
        dc = c[:, k, :] - c[:, k - 1, :]
        for j in range(4):
            if np.any(dc[j] != 0):
                coef[j] = coef[j] + on * ca.DM(dc[j])
        origin = origin + on * float(knots[k] - knots[k - 1])
    x = tc - origin
    c0, c1, c2, c3 = coef
    inside = ca.if_else((t >= float(knots[0])) * (t <= float(knots[-1])), 1, 0)
    y = ((c0 * x + c1) * x + c2) * x + c3
    yd = inside * ((3 * c0 * x + 2 * c1) * x + c2)
    ydd = inside * (6 * c0 * x + 2 * c1)
    return y, yd, ydd


BC_TYPES = ("clamped", "natural")


def _cubic(times, values, bc_type, what):
    from scipy.interpolate import CubicSpline

    if bc_type not in BC_TYPES:
        raise WorkbenchError(f"{what}: bc_type must be one of {', '.join(BC_TYPES)}, got {bc_type!r}")
    t, Y = samples(times, values, what)
    return t, Y, CubicSpline(t, Y, axis=0, bc_type=bc_type)


def _interpolated_reference(name, t, Y, cs, what, doc):
    m = Y.shape[1]

    def law(c):
        if c.n != m:
            raise WorkbenchError(f"{what}: {m} joint column(s), the robot has {c.n} joints")
        return piecewise_cubic(c.t, t, cs.c)

    return Reference(name, law, params={}, doc=doc)


def spline(times, waypoints, bc_type="clamped"):
    r"""Cubic spline through waypoints (SciPy ``CubicSpline``), constant outside the times.

    .. math::

        q_r(t) = \sum_{j=0}^{3} c_{j,k} (t - t_k)^{3 - j},\qquad t_k \le t < t_{k+1},

    with the coefficients of ``scipy.interpolate.CubicSpline(times, waypoints, bc_type)``
    baked into the expression (:func:`piecewise_cubic`); ``qr`` is C2 inside. Ends:

    - ``"clamped"`` (default): zero velocity at the first and last waypoint, so holding
      the end values outside ``[t_0, t_{N-1}]`` keeps ``qr`` C1 (``qrdd`` may jump there);
    - ``"natural"``: zero acceleration at both ends (the velocity jumps to 0 outside).

    Parameters
    ----------
    times : array_like, shape (N,)
        Strictly increasing times (s), ``N >= 2``.
    waypoints : array_like, shape (N, n)
        One row per time, one column per joint (joint coordinates); checked against the
        robot when the closed loop is built.
    bc_type : {"clamped", "natural"}
    """
    what = "reference spline"
    t, Y, cs = _cubic(times, waypoints, bc_type, what)
    return _interpolated_reference("spline", t, Y, cs, what, f"cubic spline ({bc_type}) through {t.size} waypoints")


def csv(path=None, bc_type="clamped"):
    r"""Reference samples from a CSV file, interpolated by a cubic spline (as :func:`spline`).

    .. math::  q_r(t) = S(t),\qquad S = \mathrm{CubicSpline}(t_k, q_k),\ \text{constant outside}

    The file has the header ``t, q1, ..., qn`` (any names after ``t``) and one row per
    sample; it is read once, here. Missing file, bad header, non-numeric values, a wrong
    number of columns on a line and non-increasing ``t`` are one-line errors; the number of
    joint columns is checked against the robot when the closed loop is built.

    Parameters
    ----------
    path : str or path-like
        The CSV file (relative paths are taken from the current directory; a design file
        can use ``Path(__file__).parent / "file.csv"``).
    bc_type : {"clamped", "natural"}
    """
    if path is None:
        raise WorkbenchError("reference csv: needs the file: csv(path)")
    what = f"reference csv"
    _, t, Y = read_samples(path, what)
    t, Y, cs = _cubic(t, Y, bc_type, f"{what}: {Path(path).name}")
    return _interpolated_reference("csv", t, Y, cs, f"{what} {Path(path).name}",
                                   f"cubic spline ({bc_type}) through {t.size} samples of {Path(path).name}")
