"""The robot plant linearised about a point of the workbench reference, for observer design.

:func:`linearise` gives ``A, B, C, Bd`` of ``x1' = x2, x2' = M^{-1}(x1) [tau - h(x1, x2)]`` about
``qr(t_ref)`` (:func:`reference_point`; :func:`reference_component` is the same reference as a
component), with the output ``C`` and model (``linearised`` or ``chain``) of
:mod:`workbench.analysis.observer_design`. (:func:`workbench.analysis.rates.linearize` is another
thing: a whole design's closed loop linearized for python-control.)
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .numbers import float_list, float_rows

__all__ = [
    "OUTPUTS", "MODELS", "Linearisation", "reference_point", "reference_component", "default_controller",
    "linearise",
]

OUTPUTS = ("position", "full", "velocity")
MODELS = ("linearised", "chain")


@dataclass
class Linearisation:
    """The plant linearised about a reference point (:mod:`workbench.analysis.observer_design`).

    Attributes
    ----------
    A, B, C, Bd : numpy.ndarray
        ``(2n x 2n), (2n x n), (ny x 2n), (2n x n)``.
    A_lin : numpy.ndarray
        The robot's linearisation (equal to ``A`` unless ``model == "chain"``).
    q, qd, qdd, tau : numpy.ndarray
        The reference point and its inverse-dynamics torque.
    """

    robot: str
    n: int
    t_ref: float
    model: str
    output: str
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray
    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    Bd: np.ndarray
    A_lin: np.ndarray

    def to_dict(self):
        return {
            "robot": self.robot,
            "t_ref": self.t_ref,
            "model": self.model,
            "output": self.output,
            "reference": "qr(t) = 0.5 [sin t, cos t]" if self.n == 2 else "qr(t) = 0.5 sin t (every joint)",
            "q": float_list(self.q),
            "qd": float_list(self.qd),
            "qdd": float_list(self.qdd),
            "tau": float_list(self.tau),
            "A": float_rows(self.A),
            "B": float_rows(self.B),
            "C": float_rows(self.C),
            "Bd": float_rows(self.Bd),
        }


def reference_point(n, t_ref):
    """``qr, qrd, qrdd`` at ``t_ref`` of the workbench reference ``0.5 sin(t + phase)``.

    ``phase = [0, pi/2]`` for two joints (``qr = 0.5 [sin t, cos t]``), zeros else,
    as the defaults of :mod:`workbench.loop.closed_loop`.
    """
    ph = np.array([0.0, np.pi / 2]) if n == 2 else np.zeros(n)
    arg = float(t_ref) + ph
    return 0.5 * np.sin(arg), 0.5 * np.cos(arg), -0.5 * np.sin(arg)


def reference_component():
    """The reference of :func:`reference_point` as a component (0.5 sin(t + k pi/2) per joint)."""
    from ..components import references

    return references.sinusoid(amplitude=0.5, omega=1.0, phase=lambda r: [0.0, np.pi / 2] if r.nv == 2 else [0.0] * r.nv)


def default_controller():
    """The controller the separation and peaking analyses default to: the library's computed torque."""
    from ..components import controllers

    return controllers.computed_torque()


def _plant_functions(robot):
    sym = robot.symbolic()
    n = robot.nv
    q, qd, tau = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("tau", n)
    f = ca.solve(sym.M(q), tau - sym.h(q, qd))  # (5.26) with Fext = 0
    jac = ca.Function(
        "plant_linearisation",
        [q, qd, tau],
        [f, ca.jacobian(f, q), ca.jacobian(f, qd), ca.jacobian(f, tau)],
        ["q", "qd", "tau"],
        ["f", "df_dq", "df_dqd", "df_dtau"],
    )
    return sym, jac


def linearise(robot, t_ref=0.0, output="position", model="linearised"):
    """Linearise ``x1' = x2, x2' = M^{-1}(tau - h)`` about the reference point at ``t_ref``.

    Parameters
    ----------
    robot : workbench.Robot
    t_ref : float
        Time of the reference point on ``qr(t)`` (:func:`reference_point`).
    output : {"position", "full", "velocity"}
        ``y = x1``, ``y = (x1, x2)`` or ``y = x2``.
    model : {"linearised", "chain"}
        The robot's jacobians, or the chain of integrators of (4.34)-(4.35).

    Returns
    -------
    Linearisation
    """
    if output not in OUTPUTS:
        raise WorkbenchError(f"unknown output {output!r}; known: {', '.join(OUTPUTS)}")
    if model not in MODELS:
        raise WorkbenchError(f"unknown model {model!r}; known: {', '.join(MODELS)}")
    if not math.isfinite(float(t_ref)):
        raise WorkbenchError(f"t_ref must be a finite number, got {t_ref!r}")
    n = robot.nv
    if robot.nq != n:
        raise WorkbenchError(f"the observer design needs nq == nv, robot '{robot.name}' has nq={robot.nq}, nv={n}")
    sym, jac = _plant_functions(robot)
    q, qd, qdd = reference_point(n, t_ref)
    M = np.array(sym.M(q))
    tau = M @ qdd + np.array(sym.h(q, qd)).ravel()  # inverse dynamics (5.1), Fext = 0
    f, fq, fqd, ftau = (np.array(v) for v in jac(q, qd, tau))
    if not np.allclose(f.ravel(), qdd, atol=1e-9 * (1 + np.abs(qdd).max())):
        raise WorkbenchError("internal: the reference point is not on the trajectory (f != qrdd)")
    Z, I = np.zeros((n, n)), np.eye(n)
    A_lin = np.block([[Z, I], [fq, fqd]])
    A = np.block([[Z, I], [Z, Z]]) if model == "chain" else A_lin
    B = np.vstack([Z, ftau])
    Bd = np.vstack([Z, I])
    C = {"position": np.hstack([I, Z]), "full": np.eye(2 * n), "velocity": np.hstack([Z, I])}[output]
    return Linearisation(robot.name, n, float(t_ref), model, output, q, qd, qdd, tau, A, B, C, Bd, A_lin)
