"""The closed loop of Khan (2015), chapter 5: true plant + observer + robust adaptive controller.

State ``x`` (layout :attr:`ClosedLoop.state_layout`)::

    q (n), qd (n)            true plant (5.25)-(5.26)
    x1hat (n), x2hat (n)     observer estimates of q, qd (5.28)-(5.29)
    ahat, etahat             adaptive bounds (5.9), (5.10)
    Thetahat (ntheta)        parameter estimates (5.11)

Right-hand side::

    qr, qrd, qrdd = reference(t)                                   (reference block)
    tau_c, ahat_dot, ... = controller(t, x1hat, x2hat, qr, qrd, qrdd, ahat, etahat, Thetahat)
    tau = sat(tau_c)            (only the ``hgo`` observer with u_max > 0; else tau = tau_c)
    Fext = force(t)                                               (force block, world axes, 3-D)
    qdd = M(q; true)^{-1} [tau + J(q)^T Fext - h(q, qd; true)]    (5.1), (5.26)
    x1hat_dot, x2hat_dot = observer(x1hat, x2hat, y=q, x2=qd, tau)

The controller is fed by the observer's estimates (output feedback), never the true state.

Parameters ``p`` (layout :attr:`ClosedLoop.param_layout`), one flat vector of blocks:

* ``controller``: :func:`workbench.control.controller_layout`;
* ``observer``: :data:`workbench.observers.OBSERVER_LAYOUTS` ``[kind]``;
* ``force``: ``amplitude`` (3), ``phase`` (3), ``omega``, ``t_on``:
  ``Fext_i(t) = [t >= t_on] amplitude_i sin(omega (t - t_on) + phase_i)`` (world axes; the
  thesis arm moves in the x-z plane, so the thesis's ``[F1, F2]`` are components 0 and 2);
* ``reference``: ``amplitude, omega, phase, offset`` (n each):
  ``qr(t) = offset + amplitude sin(omega t + phase)``; the thesis's ``0.5 [sin t, cos t]``
  is amplitude 0.5, omega 1, phase ``[0, pi/2]``, offset 0;
* ``plant``: ``theta`` (ntheta), the relative parameter error of the true plant: thesis arms
  ``m_i = m_i0 (1 + theta_i)`` (thesis: 20 %), other robots every body's inertial parameters
  ``pi_b (1 + theta_b)``. The true ``Theta`` of (5.3) is then ``m_i0 theta_i`` (kg), resp.
  ``theta_b`` (:meth:`ClosedLoop.theta_true`).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from . import control, observers
from .errors import WorkbenchError, check_vector

__all__ = ["ClosedLoop", "ParameterVector", "true_model", "build_closed_loop", "OBSERVERS", "FORCE_LAYOUT", "reference_layout"]

OBSERVERS = ("chgo", "tvhgo", "hgo", "luenberger")
FORCE_LAYOUT = [("amplitude", 3), ("phase", 3), ("omega", 1), ("t_on", 1)]


def reference_layout(n):
    """Layout of the reference block: ``amplitude, omega, phase, offset`` (n each)."""
    return [("amplitude", n), ("omega", n), ("phase", n), ("offset", n)]


def _defaults(robot, observer):
    """Default parameter values (section 5.6 of the thesis where it gives them)."""
    n, nth = robot.nv, control.theta_size(robot)
    lam = [5.0, 8.0] if n == 2 else [5.0] * n
    ctrl = {
        "K": [2.0] * n,
        "Lambda": lam,
        "delta": [0.2],
        "sigma": [0.1],
        "gamma_a": [0.03],
        "gamma_eta": [0.03],  # not given in the thesis (workbench choice)
        "Gamma": [0.5] * nth,
    }
    obs = {
        "chgo": {"L1": [51.0], "L2": [1.0], "L3": [50.0], "L4": [1.0 + 100.0**4]},
        "tvhgo": {"lambda": [100.0], "lambda_max": [100.0], "varsigma": [1.0], "L3": [500.0]},
        "hgo": {"alpha1": [2.0], "alpha2": [1.0], "eps": [0.01], "u_max": [0.0]},
        # the hgo gains above as a matrix: L = [alpha1/eps I; alpha2/eps^2 I]
        "luenberger": {"L": np.vstack([200.0 * np.eye(n), 1e4 * np.eye(n)]).ravel(order="F").tolist()},
    }[observer]
    force = {"amplitude": [0.0] * 3, "phase": [0.0] * 3, "omega": [1.0], "t_on": [0.0]}
    ph = [0.0, np.pi / 2] if n == 2 else [0.0] * n
    ref = {"amplitude": [0.5] * n, "omega": [1.0] * n, "phase": ph, "offset": [0.0] * n}
    plant = {"theta": [0.2] * nth}
    return {"controller": ctrl, "observer": obs, "force": force, "reference": ref, "plant": plant}


class ParameterVector:
    """The named parameter vector of a closed loop: ``param_layout`` of ``"block.name"``
    entries, ``blocks``, defaults ``p0``; shared by :class:`ClosedLoop` and
    :class:`workbench.sync.SyncLoop`."""

    @property
    def np(self):
        return sum(s for _, s in self.param_layout)

    @staticmethod
    def _slices(layout):
        out, k = {}, 0
        for name, size in layout:
            out[name] = slice(k, k + size)
            k += size
        return out

    def param_slices(self):
        """``{"block.name": slice}`` of the parameter vector."""
        return self._slices(self.param_layout)

    def pack_params(self, values=None, base=None):
        """Parameter vector from a nested dict ``{block: {name: value}}`` over ``base`` (default p0).

        Raises :class:`WorkbenchError` on unknown names or wrong sizes.
        """
        p = np.array(self.p0 if base is None else base, dtype=float)
        sl = self.param_slices()
        for block, entries in (values or {}).items():
            if block not in self.blocks:
                raise WorkbenchError(f"unknown parameter block {block!r}; known: {', '.join(self.blocks)}")
            if not isinstance(entries, dict):
                raise WorkbenchError(f"parameter block {block!r} must be a table of named values")
            for name, value in entries.items():
                key = f"{block}.{name}"
                if key not in sl:
                    known = ", ".join(k.split(".", 1)[1] for k in sl if k.startswith(block + "."))
                    raise WorkbenchError(f"unknown parameter {key!r}; known in {block}: {known}")
                s = sl[key]
                size = s.stop - s.start
                v = np.atleast_1d(np.asarray(value, dtype=float)) if _is_numeric(value) else None
                if v is None:
                    raise WorkbenchError(f"parameter {key} must be numeric, got {value!r}")
                if v.size == 1 and size > 1:
                    v = np.full(size, float(v[0]))
                p[s] = check_vector(key, v, size)
        return p

    def unpack_params(self, p):
        """Nested dict ``{block: {name: list}}`` of a parameter vector."""
        out = {}
        for key, s in self.param_slices().items():
            block, name = key.split(".", 1)
            val = [float(v) for v in np.asarray(p, dtype=float)[s]]
            out.setdefault(block, {})[name] = val
        return out

    def theta_true(self, p=None):
        """The true ``Theta`` of (5.3) for parameters ``p``: kg offsets (thesis arms) or body scalings."""
        p = self.p0 if p is None else np.asarray(p, dtype=float)
        theta = p[self.param_slices()["plant.theta"]]
        if control.uses_thesis_masses(self.robot):
            from .thesis_arm import thesis_values

            v = thesis_values(self.robot)
            return np.array([v["m1"], v["m2"]]) * theta
        return theta.copy()


@dataclass
class ClosedLoop(ParameterVector):
    """A built closed loop (see the module docstring).

    Attributes
    ----------
    robot : workbench.Robot
    observer : str
    rhs : casadi.Function
        ``"closed_loop_rhs"(t, x, p) -> xdot``.
    jac : casadi.Function
        ``"closed_loop_jac"(t, x, p) -> J`` with ``J = d xdot / d x``.
    outputs : casadi.Function
        ``"closed_loop_outputs"(t, x, p) -> tau, tau_c, fext, qr, qrd, qrdd, S``:
        applied and commanded torque, force, reference and the sliding variable (5.4)
        (computed from the estimates, as the controller sees it).
    state_layout, param_layout : list of (str, int)
        ``param_layout`` names are ``"block.name"``.
    p0 : numpy.ndarray
        The parameter values given to :func:`build_closed_loop` (defaults filled in).
    """

    robot: object
    observer: str
    rhs: object
    jac: object
    outputs: object
    state_layout: list
    param_layout: list
    p0: np.ndarray
    n: int
    ntheta: int
    blocks: dict = field(default_factory=dict)

    @property
    def nx(self):
        return sum(s for _, s in self.state_layout)

    def state_slices(self):
        """``{name: slice}`` of the state vector."""
        return self._slices(self.state_layout)

    def split_state(self, x):
        """``{name: x[..., slice]}`` for a state vector or an array of states (rows)."""
        x = np.asarray(x)
        return {k: x[..., s] for k, s in self.state_slices().items()}

    def initial_state(self, q, qd, *, x1hat=None, x2hat=None, ahat=0.02, etahat=0.0, Thetahat=None):
        """The state vector from its parts; the observer defaults to the plant state."""
        n, nth = self.n, self.ntheta
        q = check_vector("initial q", q, n)
        qd = check_vector("initial qd", qd, n)
        x1 = q if x1hat is None else check_vector("initial x1hat", x1hat, n)
        x2 = qd if x2hat is None else check_vector("initial x2hat", x2hat, n)
        th = np.full(nth, 0.01) if Thetahat is None else check_vector("initial Thetahat", Thetahat, nth)
        return np.concatenate([q, qd, x1, x2, [float(ahat)], [float(etahat)], th])


def _is_numeric(value):
    try:
        np.asarray(value, dtype=float)
        return True
    except (TypeError, ValueError):
        return False


def true_model(robot, theta):
    """``M(q), h(q, qd)`` builders of the true plant with relative parameter error ``theta``."""
    if control.uses_thesis_masses(robot):
        from .thesis_arm import thesis_values

        v = thesis_values(robot)
        symt = robot.symbolic("thesis")
        m1, m2 = v["m1"] * (1 + theta[0]), v["m2"] * (1 + theta[1])
        args = (m1, m2, v["l1"], v["l2"], v["g"])
        return (lambda q: symt.M(q, *args)), (lambda q, qd: symt.h(q, qd, *args))
    symi = robot.symbolic("inertial")
    pi0 = robot.symbolic().pi
    nb = robot.model.njoints - 1
    pi = ca.vertcat(*[ca.DM(pi0[10 * b : 10 * b + 10]) * (1 + theta[b]) for b in range(nb)])
    return (lambda q: symi.M(q, pi)), (lambda q, qd: symi.h(q, qd, pi))


def build_closed_loop(robot, *, observer="chgo", theta_true=0.2, reference=None, force=None, params=None):
    """Build the closed loop of chapter 5 (module docstring) as CasADi Functions.

    Parameters
    ----------
    robot : workbench.Robot
    observer : {"chgo", "tvhgo", "hgo"}
    theta_true : float or array_like
        Relative error of the true plant (default +20 %, section 5.6), block ``plant.theta``.
    reference, force : dict, optional
        Values of the ``reference`` / ``force`` blocks (see the module docstring).
    params : dict, optional
        Further ``{block: {name: value}}`` values (controller, observer, ...).

    Returns
    -------
    ClosedLoop
    """
    if observer not in OBSERVERS:
        raise WorkbenchError(f"unknown observer {observer!r}; known: {', '.join(OBSERVERS)}")
    n, nth = robot.nv, control.theta_size(robot)
    clay = control.controller_layout(n, nth)
    olay = observers.observer_layout(observer, robot.nv)
    flay = list(FORCE_LAYOUT)
    rlay = reference_layout(n)
    play = [("theta", nth)]
    blocks = {"controller": clay, "observer": olay, "force": flay, "reference": rlay, "plant": play}
    param_layout = [(f"{b}.{name}", s) for b, lay in blocks.items() for name, s in lay]
    state_layout = [("q", n), ("qd", n), ("x1hat", n), ("x2hat", n), ("ahat", 1), ("etahat", 1), ("Thetahat", nth)]
    nx = sum(s for _, s in state_layout)
    npar = sum(s for _, s in param_layout)

    t = ca.SX.sym("t")
    x = ca.SX.sym("x", nx)
    p = ca.SX.sym("p", npar)
    xs, k = {}, 0
    for name, s in state_layout:
        xs[name] = x[k : k + s]
        k += s
    ps, k = {}, 0
    for name, s in param_layout:
        ps[name] = p[k : k + s]
        k += s

    # reference qr(t) = offset + A sin(w t + phi)
    A, w, ph, off = (ps[f"reference.{k}"] for k in ("amplitude", "omega", "phase", "offset"))
    arg = w * t + ph
    qr = off + A * ca.sin(arg)
    qrd = A * w * ca.cos(arg)
    qrdd = -A * w**2 * ca.sin(arg)
    # force (world axes, 3-D), switched on at t_on
    Fa, Fph, Fw, Fon = (ps[f"force.{k}"] for k in ("amplitude", "phase", "omega", "t_on"))
    fext = ca.if_else(t >= Fon, Fa * ca.sin(Fw * (t - Fon) + Fph), ca.DM.zeros(3))

    ctrl = control.robust_adaptive_controller(robot)
    pc = ca.vertcat(*[ps[f"controller.{name}"] for name, _ in clay])
    tau_c, ahat_dot, etahat_dot, Thetahat_dot = ctrl(
        t, xs["x1hat"], xs["x2hat"], qr, qrd, qrdd, xs["ahat"], xs["etahat"], xs["Thetahat"], pc
    )
    po = ca.vertcat(*[ps[f"observer.{name}"] for name, _ in olay])
    if observer == "hgo":
        umax = ps["observer.u_max"]
        tau = ca.if_else(umax > 0, ca.fmin(ca.fmax(tau_c, -umax), umax), tau_c)
    else:
        tau = tau_c

    Mt, ht = true_model(robot, ps["plant.theta"])
    q, qd = xs["q"], xs["qd"]
    J = robot.symbolic().J(q)[0:3, :]
    qdd = ca.solve(Mt(q), tau + ca.mtimes(J.T, fext) - ht(q, qd))  # (5.1)

    if observer == "chgo":
        x1d, x2d = observers.chgo(robot)(xs["x1hat"], xs["x2hat"], q, qd, tau, po)
    elif observer == "tvhgo":
        x1d, x2d = observers.tvhgo(robot)(t, xs["x1hat"], xs["x2hat"], q, qd, tau, po)
    elif observer == "hgo":
        x1d, x2d = observers.hgo(robot)(xs["x1hat"], xs["x2hat"], q, tau, po)
    else:
        x1d, x2d = observers.luenberger(robot)(xs["x1hat"], xs["x2hat"], q, tau, po)

    xdot = ca.vertcat(qd, qdd, x1d, x2d, ahat_dot, etahat_dot, Thetahat_dot)
    rhs = ca.Function("closed_loop_rhs", [t, x, p], [xdot], ["t", "x", "p"], ["xdot"])
    jac = ca.Function("closed_loop_jac", [t, x, p], [ca.jacobian(xdot, x)], ["t", "x", "p"], ["J"])
    Lam = ca.diag(ps["controller.Lambda"])
    S = (qrd - xs["x2hat"]) + ca.mtimes(Lam, qr - xs["x1hat"])  # (5.4), as the controller sees it
    outputs = ca.Function(
        "closed_loop_outputs",
        [t, x, p],
        [tau, tau_c, fext, qr, qrd, qrdd, S],
        ["t", "x", "p"],
        ["tau", "tau_c", "fext", "qr", "qrd", "qrdd", "S"],
    )
    cl = ClosedLoop(
        robot=robot,
        observer=observer,
        rhs=rhs,
        jac=jac,
        outputs=outputs,
        state_layout=state_layout,
        param_layout=param_layout,
        p0=np.zeros(npar),
        n=n,
        ntheta=nth,
        blocks=blocks,
    )
    values = _defaults(robot, observer)
    th = np.atleast_1d(np.asarray(theta_true, dtype=float))
    values["plant"]["theta"] = th if th.size > 1 else [float(th[0])] * nth
    cl.p0 = cl.pack_params(values, base=np.zeros(npar))
    extra = {}
    if reference:
        extra["reference"] = reference
    if force:
        extra["force"] = force
    extra.update(params or {})
    cl.p0 = cl.pack_params(extra)
    return cl
