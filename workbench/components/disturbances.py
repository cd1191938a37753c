r"""Standard disturbances: external forces at the tip (world axes) or joint torques.

Every factory returns a :class:`workbench.Disturbance`; its arguments become the parameter
defaults, except data that are not numbers to override (file names, ``target``).
"""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .base import Disturbance, Param
from .references import read_samples, samples

__all__ = ["sinusoid", "step", "csv"]


def _active(p):
    return [float(p["t_on"][0])] if any(abs(a) > 0 for a in p["amplitude"]) else []


def sinusoid(amplitude=(0.0, 0.0, 0.0), phase=(0.0, 0.0, 0.0), omega=1.0, t_on=0.0):
    r"""A sinusoidal tip force switched on at ``t_on`` (world axes, 3-D).

    .. math::

        F_i(t) = [t \ge t_\mathrm{on}]\; A_i \sin(\omega (t - t_\mathrm{on}) + \varphi_i)

    ``t_on`` is an integration break when the amplitude is not zero.
    """

    def law(c):
        A, ph, w, ton = c.p["amplitude"], c.p["phase"], c.p["omega"], c.p["t_on"]
        return ca.if_else(c.t >= ton, A * ca.sin(w * (c.t - ton) + ph), ca.DM.zeros(3))

    return Disturbance(
        "sinusoid",
        law,
        params={
            "amplitude": Param(list(np.broadcast_to(amplitude, 3)), doc="A (N), world x, y, z"),
            "phase": Param(list(np.broadcast_to(phase, 3)), doc="phi (rad)"),
            "omega": Param(omega, lo=0.0, doc="omega (rad/s)"),
            "t_on": Param(t_on, lo=0.0, doc="onset (s)"),
        },
        breaks=_active,
        doc="F = [t >= t_on] A sin(omega (t - t_on) + phi)",
    )


def _target(target, what):
    if target not in ("tip", "joint"):
        raise WorkbenchError(f"{what}: target must be 'tip' or 'joint', got {target!r}")
    return target


def step(amplitude=None, t_on=1.0, target="tip"):
    r"""A step of constant amplitude switched on at ``t_on``.

    .. math::  F(t) = [t \ge t_\mathrm{on}]\; A

    ``target="tip"``: ``A`` is a tip force (3, world axes; default zero) or wrench (6, linear
    rows first); ``target="joint"``: joint torques (``n``, a scalar broadcasts). ``t_on`` is
    an integration break when the amplitude is not zero.

    Parameters
    ----------
    amplitude : float or array_like
    t_on : float
        Onset (s), >= 0.
    target : {"tip", "joint"}
        A factory argument (not a parameter).
    """
    target = _target(target, "disturbance step")
    if target == "tip":
        a = np.atleast_1d(np.asarray(0.0 if amplitude is None else amplitude, dtype=float)).ravel()
        if a.size == 1:
            a = np.full(3, a[0])
        if a.size not in (3, 6):
            raise WorkbenchError(f"disturbance step: a tip amplitude has 3 (force) or 6 (wrench) entries, got {a.size}")
        amp = Param(list(a), doc="A (N, or N and N m for a wrench), world axes")
    else:
        amp = Param(0.0 if amplitude is None else amplitude, size="n", doc="A (N m or N), per joint")

    def law(c):
        A = c.p["amplitude"]
        return ca.if_else(c.t >= c.p["t_on"], A, ca.DM.zeros(A.numel()))

    return Disturbance(
        "step",
        law,
        params={"amplitude": amp, "t_on": Param(t_on, lo=0.0, doc="onset (s)")},
        breaks=_active,
        target=target,
        doc="F = [t >= t_on] A",
    )


def piecewise_linear(t, knots, values):
    r"""Linear interpolation of samples (SX), holding the end values outside (``numpy.interp``).

    .. math::

        y(t) = y_0 + \sum_{k=0}^{N-2} \frac{y_{k+1} - y_k}{t_{k+1} - t_k}\,
               \left(\min(\max(t, t_k), t_{k+1}) - t_k\right)
    """
    knots = np.asarray(knots, dtype=float)
    Y = np.asarray(values, dtype=float)
    y = ca.DM(Y[0])
    for k in range(knots.size - 1):
        dy = Y[k + 1] - Y[k]
        if np.any(dy != 0):
            h = knots[k + 1] - knots[k]
            y = y + ca.DM(dy / h) * (ca.fmin(ca.fmax(t, knots[k]), knots[k + 1]) - knots[k])
    return y


def csv(path=None, target="tip", times=None, values=None):
    r"""Disturbance samples from a CSV file (or arrays), interpolated piecewise linearly.

    .. math::  F(t) = \mathrm{interp}(t;\ t_k, F_k)\quad(\text{end values held outside})

    The file has the header ``t, name1, ..., namem`` and one row per sample (read once,
    here): ``target="tip"``: ``m = 3`` (force, world axes, e.g. ``t, fx, fy, fz``) or
    ``m = 6`` (wrench, linear rows first); ``target="joint"``: ``m = n`` joint torques,
    checked against the robot when the closed loop is built. ``times``/``values`` give the
    samples directly instead of a file.

    Parameters
    ----------
    path : str or path-like
    target : {"tip", "joint"}
    times, values : array_like, optional
        Samples ``(N,)`` and ``(N, m)`` instead of ``path``.
    """
    target = _target(target, "disturbance csv")
    if path is not None:
        if times is not None or values is not None:
            raise WorkbenchError("disturbance csv: give a file or times/values, not both")
        what = f"disturbance csv {Path(path).name}"
        _, t, Y = read_samples(path, "disturbance csv")
    elif times is not None and values is not None:
        what = "disturbance csv"
        t, Y = samples(times, values, what)
    else:
        raise WorkbenchError("disturbance csv: needs the file: csv(path) (or times= and values=)")
    m = Y.shape[1]
    if target == "tip" and m not in (3, 6):
        raise WorkbenchError(f"{what}: a tip force has 3 columns (or a wrench 6) after t, got {m}")

    def law(c):
        if target == "joint" and m != c.n:
            raise WorkbenchError(f"{what}: {m} joint torque column(s), the robot has {c.n} joints")
        return piecewise_linear(c.t, t, Y)

    return Disturbance("csv", law, params={}, target=target,
                       doc=f"piecewise-linear samples ({t.size}) of a {'tip force' if target == 'tip' else 'joint torque'}")
