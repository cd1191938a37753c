"""The symbolic model of a robot: named ``casadi.Function`` objects.

:meth:`workbench.Robot.symbolic` returns a :class:`SymbolicModel` whose
attributes are the public contract used by the controllers, the claims engine,
code generation and outside checks:

=========  ==========================  ==========================================
name       inputs                      meaning
=========  ==========================  ==========================================
``M``      ``q``                       joint-space inertia (3.3), ``+ diag(armature)``
``h``      ``q, v``                    ``C(q, v) v + g(q)`` (3.4), (3.20), no friction
``g``      ``q``                       generalized gravity (output ``tau_g``)
``C``      ``q, v``                    Christoffel form (3.11)
``Mdot``   ``q, v``                    ``dM/dt`` along ``v``
``J``      ``q``                       tip Jacobian, 6 x nv, LOCAL_WORLD_ALIGNED (3.25)
``Y``      ``q, v, a``                 regressor, ``tau + tau_f = Y pi`` (3.5)-(3.7)
``Ysl``    ``q, v, vr, ar``            Slotine-Li: ``M ar + C vr + g + tau_f = Ysl pi``
``tau``    ``q, v, a``                 inverse dynamics ``M a + h`` (no friction)
=========  ==========================  ==========================================

**Drive terms** (:mod:`workbench.model.drive`, ``robot.drive``) follow Pinocchio's conventions:
the armature is in ``M`` (as ``pin.crba``), ``tau`` (as ``pin.rnea``), ``aba``, ``Minv`` and the
derivatives; friction is in none of them but in its own Function ``friction(v) -> tau_f``
(:math:`F_v \\dot q + F_c \\tanh(\\dot q / v_s) + F_o`), which the workbench's plant subtracts
from the applied torque, ``qdd = aba(q, v, tau - friction(v))``. ``h`` stays ``C v + g``: a
controller built on ``h`` does not compensate friction unless it adds ``model.friction(qd)``. The
regressors carry one column per joint for each drive term the robot has (``sym.drive_terms``):
``pi`` is then the rigid parameters followed by those values, so that ``Y pi = tau +
friction(v)``.

Every Function is built on first use (a simulation needs few of them). Forward dynamics and
derivatives (:data:`DYNAMICS_FUNCTION_NAMES`):

====================  =============  ===============================================
name                  inputs         outputs
====================  =============  ===============================================
``aba``               ``q, v, tau``  ``qdd = M^{-1} (tau - h)`` (3.1), articulated-body
``Minv``              ``q``          ``Minv``, by ABA on unit torques
``rnea_derivatives``  ``q, v, a``    ``dtau_dq, dtau_dv, dtau_da``
``aba_derivatives``   ``q, v, tau``  ``dqdd_dq, dqdd_dv, dqdd_dtau``
``friction``          ``v``          ``tau_f``, the joints' friction torque
====================  =============  ===============================================

Derivatives with respect to ``q`` are on the tangent space (``nv`` columns,
Pinocchio's convention): for a continuous joint, along ``integrate(q, e_k)``.

With a parameterization, every Function takes the parameter inputs after its
own (``M(q, m1, m2, l1, l2, g)`` for a two-joint arm of point masses, or ``M(q, pi)``).
``pi`` is always the 10 standard dynamic parameters per body in Pinocchio's
order (``Inertia.toDynamicParameters``), body after body.
"""
from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from . import dynamics as dyn
from ..errors import WorkbenchError

__all__ = [
    "SymbolicModel",
    "Parameterization",
    "inertial_parameterization",
    "copy_kinematics",
    "CheckedFunction",
    "FUNCTION_NAMES",
    "DYNAMICS_FUNCTION_NAMES",
]

FUNCTION_NAMES = ("M", "h", "g", "C", "Mdot", "J", "Y", "Ysl", "tau")

#: Forward dynamics and derivative Functions, built lazily on first access.
DYNAMICS_FUNCTION_NAMES = ("aba", "Minv", "rnea_derivatives", "aba_derivatives", "C_analytic", "friction")

PI_NAMES = ("m", "mcx", "mcy", "mcz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz")


class CheckedFunction(ca.Function):
    """A ``casadi.Function`` whose calls check their arguments' sizes.

    A wrong size raises :class:`~workbench.errors.WorkbenchError` naming the
    Function, the input and the expected shape, instead of CasADi's multi-line
    error. Everything else (``map``, code generation, derivatives) is the
    plain ``casadi.Function``. A call of the numeric model's Function (``origin`` set) on SX
    arguments is recorded (:mod:`workbench.model.calls`), for the claims engine's exact model;
    the result is the same.
    """

    def _repr_html_(self):
        from ..report.display import function_html

        return function_html(self)

    def _repr_latex_(self):
        from ..report.display import function_latex

        return function_latex(self)

    def __call__(self, *args, **kwargs):
        if args and not kwargs:
            if len(args) != self.n_in():
                raise WorkbenchError(
                    f"{self.name()}({', '.join(self.name_in())}) takes {self.n_in()} inputs, got {len(args)}"
                )
            for k, a in enumerate(args):
                _check_arg(self, k, a)
        elif kwargs:
            names = self.name_in()
            for key, a in kwargs.items():
                if key not in names:
                    raise WorkbenchError(f"{self.name()} has no input '{key}'; inputs: {', '.join(names)}")
                _check_arg(self, names.index(key), a)
        out = super().__call__(*args, **kwargs)
        origin = getattr(self, "origin", None)
        if origin is not None and args and not kwargs:
            from .calls import record

            record(origin[0], origin[1], args, out)
        return out


def _check_arg(f, k, a):
    exp = tuple(f.size_in(k))
    if isinstance(a, (ca.SX, ca.MX, ca.DM)):
        shape = tuple(a.shape)
    else:
        try:
            arr = np.asarray(a, dtype=float)
        except (TypeError, ValueError):
            raise WorkbenchError(f"{f.name()}: input '{f.name_in(k)}' must be numeric with shape {exp}") from None
        shape = arr.shape if arr.ndim == 2 else ((arr.size, 1) if arr.ndim <= 1 else arr.shape)
        if arr.ndim == 0:
            shape = (1, 1)
    ok = shape == exp or (1 in exp and 1 in shape and shape[0] * shape[1] == exp[0] * exp[1])
    if not ok:
        raise WorkbenchError(
            f"{f.name()}: input '{f.name_in(k)}' must have shape {exp}, got {shape}"
        )


@dataclass
class Parameterization:
    """Symbolic model parameters and how they enter the kinematics.

    Parameters
    ----------
    name : str
        Short name (``"point-masses"``, ``"inertial"``).
    inputs : list of (str, casadi.SX)
        The Function inputs added after the state arguments, in order.
    apply : callable
        ``apply(kin) -> kin`` returning a copy of the numeric
        :class:`~workbench.model.dynamics.Kinematics` with symbolic entries.
    nominal : dict, optional
        ``{input name: numpy array}``: the values of the inputs at which the Functions equal
        the numeric model (e.g. ``kappa0`` of the ``"constants"`` parameterization,
        :mod:`workbench.model.generic`).
    """

    name: str
    inputs: list
    apply: object
    nominal: dict = None


def inertial_parameterization(nbodies):
    """All ``10 nb`` dynamic parameters as one symbolic input ``pi``."""
    pi = ca.SX.sym("pi", 10 * nbodies)

    def apply(kin):
        k = copy_kinematics(kin)
        k.pis = [pi[10 * b : 10 * b + 10] for b in range(nbodies)]
        return k

    return Parameterization("inertial", [("pi", pi)], apply)


def copy_kinematics(kin):
    """A shallow copy of a :class:`~workbench.model.dynamics.Kinematics` (lists and dict copied)."""
    return dyn.Kinematics(
        joints=list(kin.joints),
        pis=list(kin.pis),
        gravity=kin.gravity,
        tip_joint=kin.tip_joint,
        tip_placement=kin.tip_placement,
        nq=kin.nq,
        nv=kin.nv,
        extra=dict(kin.extra),
        armature=kin.armature,
    )


class SymbolicModel:
    """Named CasADi Functions of one robot (see the module docstring)."""

    #: The model's Functions and its dynamics Functions (module constants); each is built on first use.
    FUNCTION_NAMES = FUNCTION_NAMES
    DYNAMICS_FUNCTION_NAMES = DYNAMICS_FUNCTION_NAMES

    def __init__(self, robot, kin, parameterization=None):
        self.robot = robot
        self.parameterization = parameterization
        nq, nv = kin.nq, kin.nv
        self.nq, self.nv = nq, nv
        self.nbodies = len(kin.joints)
        #: The robot's :class:`~workbench.model.drive.Drive` and its non-zero terms (regressor columns).
        self.drive = robot.drive
        self.drive_terms = self.drive.terms
        self.nrigid = 10 * self.nbodies
        self.np = self.nrigid + nv * len(self.drive_terms)
        pnames = [n for n, _ in parameterization.inputs] if parameterization else []
        psyms = [s for _, s in parameterization.inputs] if parameterization else []
        self.parameter_names = pnames
        self.parameter_sizes = [s.numel() for s in psyms]
        if parameterization is not None:
            kin = parameterization.apply(kin)
        self.kinematics = kin

        def fn(name, ins, innames, outs, outnames):
            f = CheckedFunction(ca.Function(name, ins + psyms, outs, innames + pnames, outnames))
            if parameterization is None:  # the numeric model: its SX calls are recorded (model/calls.py)
                f.origin = (self, name)
            return f

        self._fn = fn
        self._lazy = {}
        self._pi_value = None
        self._base = None

    # ------------------------------------------------------------------
    # The model's Functions (:data:`FUNCTION_NAMES`), each built on first use: a simulation of a
    # design needs two or three of the nine (the regressors and the Christoffel form cost most).
    def _model_function(self, name):
        if name not in self._lazy:
            kin, fn, nq, nv = self.kinematics, self._fn, self.nq, self.nv
            q = ca.SX.sym("q", nq)
            v = ca.SX.sym("v", nv)
            a = ca.SX.sym("a", nv)
            if name == "M":
                f = fn("M", [q], ["q"], [dyn.crba(kin, q)], ["M"])
            elif name == "g":
                f = fn("g", [q], ["q"], [dyn.rnea(kin, q, ca.DM.zeros(nv), ca.DM.zeros(nv))], ["tau_g"])
            elif name == "h":
                f = fn("h", [q, v], ["q", "v"], [dyn.rnea(kin, q, v, ca.DM.zeros(nv))], ["h"])
            elif name == "tau":
                f = fn("tau", [q, v, a], ["q", "v", "a"], [dyn.rnea(kin, q, v, a)], ["tau"])
            elif name == "J":
                f = fn("J", [q], ["q"], [dyn.frame_jacobian(kin, q)], ["J"])
            elif name in ("C", "Mdot"):  # both from dM/dq
                C, Mdot = _christoffel(kin, dyn.crba(kin, q), q, v)
                self._lazy["C"] = fn("C", [q, v], ["q", "v"], [C], ["C"])
                self._lazy["Mdot"] = fn("Mdot", [q, v], ["q", "v"], [Mdot], ["Mdot"])
                return self._lazy[name]
            else:
                # Regressors: the same algorithms with pi symbolic, differentiated (exact:
                # every quantity is linear in pi); the drive terms' columns appended.
                from .regressor import drive_columns

                pi = ca.SX.sym("pi", self.nrigid)
                kpi = copy_kinematics(kin)
                kpi.pis = [pi[10 * b : 10 * b + 10] for b in range(self.nbodies)]
                kpi.armature = None
                terms, vs = self.drive_terms, self.drive.coulomb_velocity
                if name == "Y":
                    Yr = ca.jacobian(dyn.rnea(kpi, q, v, a), pi)
                    f = fn("Y", [q, v, a], ["q", "v", "a"], [ca.horzcat(Yr, drive_columns(v, a, terms, vs))], ["Y"])
                else:
                    vr = ca.SX.sym("vr", nv)
                    ar = ca.SX.sym("ar", nv)
                    Mpi = dyn.crba(kpi, q)
                    Cpi, _ = _christoffel(kpi, Mpi, q, v)
                    gpi = dyn.rnea(kpi, q, ca.DM.zeros(nv), ca.DM.zeros(nv))
                    sl = ca.mtimes(Mpi, ar) + ca.mtimes(Cpi, vr) + gpi
                    Ysl = ca.horzcat(ca.jacobian(sl, pi), drive_columns(v, ar, terms, vs))
                    f = fn("Ysl", [q, v, vr, ar], ["q", "v", "vr", "ar"], [Ysl], ["Ysl"])
            self._lazy[name] = f
        return self._lazy[name]

    @property
    def M(self):
        """``M(q[, params]) -> M``: the joint-space inertia (3.3), by CRBA."""
        return self._model_function("M")

    @property
    def g(self):
        """``g(q[, params]) -> tau_g``: the generalized gravity."""
        return self._model_function("g")

    @property
    def h(self):
        """``h(q, v[, params]) -> h``: ``C(q, v) v + g(q)`` (3.4), (3.20), by RNEA."""
        return self._model_function("h")

    @property
    def tau(self):
        """``tau(q, v, a[, params]) -> tau``: the inverse dynamics ``M a + h``, by RNEA."""
        return self._model_function("tau")

    @property
    def J(self):
        """``J(q[, params]) -> J``: the tip Jacobian, 6 x nv, LOCAL_WORLD_ALIGNED (3.25)."""
        return self._model_function("J")

    @property
    def C(self):
        """``C(q, v[, params]) -> C``: the Christoffel form (3.11), from ``dM/dq``."""
        return self._model_function("C")

    @property
    def Mdot(self):
        """``Mdot(q, v[, params]) -> Mdot``: ``dM/dt`` along ``v``."""
        return self._model_function("Mdot")

    @property
    def Y(self):
        """``Y(q, v, a[, params]) -> Y``: the regressor, ``tau + friction(v) = Y pi`` (3.5)-(3.7),
        with the columns of the robot's drive terms after the ``10 nb`` rigid ones."""
        return self._model_function("Y")

    @property
    def Ysl(self):
        """``Ysl(q, v, vr, ar[, params]) -> Ysl``: Slotine-Li, ``M ar + C vr + g + friction(v) = Ysl pi``
        (armature column ``ar``, friction columns of the actual ``v``)."""
        return self._model_function("Ysl")

    # ------------------------------------------------------------------
    # Forward dynamics and derivatives (lazy: most users of the model never need them)
    def _dynamics(self, name):
        if name not in self._lazy:
            kin, fn, nq, nv = self.kinematics, self._fn, self.nq, self.nv
            q = ca.SX.sym("q", nq)
            v = ca.SX.sym("v", nv)
            if name == "friction":
                f = fn("friction", [v], ["v"], [self.drive.friction(v)], ["tau_f"])
            elif name == "aba":
                tau = ca.SX.sym("tau", nv)
                f = fn("aba", [q, v, tau], ["q", "v", "tau"], [dyn.aba(kin, q, v, tau)], ["qdd"])
            elif name == "C_analytic":
                k0 = copy_kinematics(kin)
                k0.gravity = ca.DM.zeros(3)
                _, dv, _ = dyn.rnea_derivatives_analytic(k0, q, v, ca.DM.zeros(nv))
                f = fn("C", [q, v], ["q", "v"], [0.5 * dv], ["C"])
            elif name == "Minv":
                f = fn("Minv", [q], ["q"], [dyn.minv(kin, q)], ["Minv"])
            elif name == "rnea_derivatives":
                a = ca.SX.sym("a", nv)
                f = fn(
                    "rnea_derivatives", [q, v, a], ["q", "v", "a"],
                    list(dyn.rnea_derivatives(kin, q, v, a)), ["dtau_dq", "dtau_dv", "dtau_da"],
                )
            else:
                tau = ca.SX.sym("tau", nv)
                _, dq, dv, dtau = dyn.aba_derivatives(kin, q, v, tau)
                f = fn(
                    "aba_derivatives", [q, v, tau], ["q", "v", "tau"],
                    [dq, dv, dtau], ["dqdd_dq", "dqdd_dv", "dqdd_dtau"],
                )
            self._lazy[name] = f
        return self._lazy[name]

    @property
    def aba(self):
        r"""``aba(q, v, tau[, params]) -> qdd``: forward dynamics by the articulated-body
        algorithm (O(n), no factorisation of ``M``).

        .. math:: \ddot q = M(q)^{-1} \left(\tau - h(q, \dot q)\right)
        """
        return self._dynamics("aba")

    @property
    def Minv(self):
        r"""``Minv(q[, params]) -> Minv``: the inverse joint-space inertia, by ABA on unit torques.

        .. math:: M^{-1}(q) = [\mathrm{ABA}(q, 0, e_k)]_{k = 1..n},\ g = 0
        """
        return self._dynamics("Minv")

    @property
    def rnea_derivatives(self):
        r"""``rnea_derivatives(q, v, a[, params]) -> dtau_dq, dtau_dv, dtau_da``.

        .. math::

            \frac{\partial \tau}{\partial q} T(q),\quad
            \frac{\partial \tau}{\partial \dot q},\quad
            \frac{\partial \tau}{\partial \ddot q} = M(q),\qquad
            \tau = M(q) \ddot q + h(q, \dot q)
        """
        return self._dynamics("rnea_derivatives")

    @property
    def aba_derivatives(self):
        r"""``aba_derivatives(q, v, tau[, params]) -> dqdd_dq, dqdd_dv, dqdd_dtau``.

        .. math::

            \frac{\partial \ddot q}{\partial (q, \dot q)} =
            -M^{-1} \frac{\partial \tau}{\partial (q, \dot q)}\Big|_{\ddot q},\quad
            \frac{\partial \ddot q}{\partial \tau} = M^{-1}
        """
        return self._dynamics("aba_derivatives")

    @property
    def C_analytic(self):
        r"""``C(q, v[, params]) -> C``: the Christoffel form (3.11) in O(n^2), as half the
        analytic velocity derivative of RNEA (numerically equal to :attr:`C`, whose
        graph differentiates ``M``; used by code generation).

        .. math::

            \frac{\partial (C(q, \dot q) \dot q)}{\partial \dot q} = 2 C(q, \dot q)
            \quad\text{(Christoffel symbols symmetric in the last two indices)}
        """
        return self._dynamics("C_analytic")

    @property
    def friction(self):
        r"""``friction(v[, params]) -> tau_f``: the joints' friction torque (:mod:`workbench.model.drive`),
        in none of the other Functions (the plant subtracts it from the applied torque).

        .. math:: \tau_f = F_v \dot q + F_c \tanh(\dot q / v_s) + F_o
        """
        return self._dynamics("friction")

    @property
    def dynamics_functions(self):
        """``{name: casadi.Function}`` of :data:`DYNAMICS_FUNCTION_NAMES` (built on access)."""
        return {n: getattr(self, n) for n in DYNAMICS_FUNCTION_NAMES}

    @property
    def functions(self):
        """``{name: casadi.Function}`` for every public Function."""
        return {n: getattr(self, n) for n in FUNCTION_NAMES}

    @property
    def pi(self):
        """The URDF's dynamic parameters (10 per body, Pinocchio's order), then the values of the
        drive terms the robot has (:attr:`drive_terms`, one per joint each)."""
        if self._pi_value is None:
            model = self.robot.model
            self._pi_value = np.concatenate(
                [np.asarray(model.inertias[i].toDynamicParameters()) for i in range(1, model.njoints)]
                + [self.drive.value(t) for t in self.drive_terms]
            )
        return self._pi_value

    @property
    def pi_names(self):
        """Names of the entries of ``pi``: ``"<joint>.<param>"``."""
        model = self.robot.model
        names = [f"{model.names[i]}.{p}" for i in range(1, model.njoints) for p in PI_NAMES]
        return names + [f"{j}.{t}" for t in self.drive_terms for j in self.robot.joint_names]

    @property
    def base(self):
        """The base (identifiable) parameters, see :mod:`workbench.model.regressor`."""
        if self._base is None:
            from .regressor import base_parameters

            self._base = base_parameters(self)
        return self._base

    def _repr_html_(self):
        from ..report.display import model_html

        return model_html(self)

    def _repr_latex_(self):
        from ..report.display import model_latex

        return model_latex(self)

    def operation_counts(self):
        """``{name: number of SX instructions}`` of every Function."""
        return {n: int(f.n_instructions()) for n, f in self.functions.items()}


def _christoffel(kin, M, q, v):
    """Christoffel-form ``C(q, v)`` (3.11) and ``Mdot(q, v)``.

    .. math::

        C_{ij} = \\tfrac12 \\sum_k \\left(\\frac{\\partial M_{ij}}{\\partial q_k}
            + \\frac{\\partial M_{ik}}{\\partial q_j}
            - \\frac{\\partial M_{jk}}{\\partial q_i}\\right) \\dot q_k,
        \\qquad \\dot M = \\sum_k \\frac{\\partial M}{\\partial q_k} \\dot q_k,

    with ``d/dq_k`` the derivative along the tangent direction ``k``
    (:func:`~workbench.model.dynamics.tangent_map`).
    """
    n = kin.nv
    T = dyn.tangent_map(kin, q)
    dM = [None] * n  # dM[k] = dM/dq_k (n x n)
    Jm = ca.mtimes(ca.jacobian(ca.vec(M), q), T)  # (n*n) x n
    for k in range(n):
        dM[k] = ca.reshape(Jm[:, k], n, n)
    C = ca.SX.zeros(n, n)
    for i in range(n):
        for j in range(n):
            s = 0
            for k in range(n):
                c = dM[k][i, j] + dM[j][i, k] - dM[i][j, k]
                s = s + 0.5 * c * v[k]
            C[i, j] = s
    Mdot = sum((dM[k] * v[k] for k in range(n)), ca.SX.zeros(n, n))
    return C, Mdot
