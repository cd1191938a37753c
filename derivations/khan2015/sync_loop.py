"""The p-arm closed loop of Khan (2015) chapter 6 as CasADi SX Functions: (6.14), (6.18)-(6.28), (6.49)-(6.50).

:func:`build_sync_loop` stacks the arms (layout :data:`khan2015.sync.ARM_STATE`), resolves the
algebraic loop of (6.20) by Newton's method unrolled in the graph (the module docstring of
:mod:`khan2015.sync` explains the two resolutions, ``loop="exact" | "estimated"``), and returns
a :class:`SyncLoop` with its right-hand side, Jacobian and output Functions;
:func:`loop_blocks` reads the linearised loop's blocks for :func:`khan2015.sync.check_well_posed`.
The controller and the observer of one arm are :mod:`khan2015.sync`'s; the coupling and the
structured solve are :mod:`workbench.loop.coupling`'s.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from workbench.errors import WorkbenchError, check_vector
from workbench.loop.closed_loop import ParameterVector, true_model
from workbench.loop.coupling import coupling_table, solve_structured, weighted_sums

from . import controller as control
from . import observers
from .sync import FORCE_LAYOUT, LOOPS, OBSERVER_FORMS, arm_controller, controller_ch6_layout, observer_affine

__all__ = ["SyncLoop", "build_sync_loop", "loop_blocks"]


@dataclass
class SyncLoop(ParameterVector):
    """The p-arm closed loop (the module docstring of :mod:`khan2015.sync`).

    Attributes
    ----------
    rhs, jac : casadi.Function
        ``"sync_rhs"(t, x, p) -> xdot`` and ``"sync_jac"(t, x, p) -> J``.
    outputs : casadi.Function
        ``"sync_outputs"(t, x, p) -> tau, fext, qr, qrd, qrdd, qdd, xhat_ddot, S,
        loop_residual, loop_blocks`` (``n x p`` matrices, ``loop_residual`` scalar,
        ``loop_blocks`` the values ``[A_1..A_p, T_1..T_p]`` as ``n x 2pn``).
    """

    robot: object
    p: int
    loop: str
    observer_form: str
    K: np.ndarray
    newton: int
    rhs: object
    jac: object
    outputs: object
    arm_layout: list
    param_layout: list
    p0: np.ndarray
    n: int
    ntheta: int
    blocks: dict = field(default_factory=dict)
    jacobian: str = "exact"
    residual: object = None
    loop_solution: object = None

    def theta_true(self, p=None):
        """The true ``Theta`` of (5.3): kg offsets ``m_i0 theta_i`` (thesis arms) or body scalings."""
        th = ParameterVector.theta_true(self, p)
        if control.uses_thesis_masses(self.robot):
            from workbench.model.point_masses import point_mass_values

            v = point_mass_values(self.robot)
            return np.array([v["m1"], v["m2"]]) * th
        return th

    @property
    def nx_arm(self):
        return sum(s for _, s in self.arm_layout)

    @property
    def nx(self):
        return self.p * self.nx_arm

    def split_state(self, x):
        """``{name: array (..., p, size)}`` of a state vector or rows of states."""
        x = np.asarray(x, dtype=float)
        X = x.reshape(x.shape[:-1] + (self.p, self.nx_arm))
        out, k = {}, 0
        for name, s in self.arm_layout:
            out[name] = X[..., k : k + s]
            k += s
        return out

    def initial_state(self, q, qd, *, x1hat=None, x2hat=None, ahat=0.02, etahat=0.0, Thetahat=None):
        """Stacked state from per-arm arrays ``q, qd`` of shape ``(p, n)``."""
        p, n, nth = self.p, self.n, self.ntheta
        q = np.asarray(q, dtype=float).reshape(p, n)
        qd = np.asarray(qd, dtype=float).reshape(p, n)
        x1 = q if x1hat is None else np.asarray(x1hat, dtype=float).reshape(p, n)
        x2 = qd if x2hat is None else np.asarray(x2hat, dtype=float).reshape(p, n)
        th = np.full(nth, 0.01) if Thetahat is None else check_vector("initial Thetahat", Thetahat, nth)
        rows = [np.concatenate([q[i], qd[i], x1[i], x2[i], [float(ahat)], [float(etahat)], th]) for i in range(p)]
        return np.concatenate(rows)


def _defaults(robot):
    n, nth = robot.nv, control.theta_size(robot)
    lam = [5.0, 8.0] if n == 2 else [5.0] * n
    ph = [0.0, np.pi / 2] if n == 2 else [0.0] * n
    return {
        "controller": {"Kd": [2.0] * n, "Lambda": lam, "delta": [0.2], "sigma": [0.1], "gamma_a": [0.03],
                       "gamma_eta": [0.03], "Gamma": [0.5] * nth},
        "observer": {"lambda": [100.0], "lambda_max": [100.0], "varsigma": [1.0], "L3": [500.0]},
        "force": {"amplitude": [0.0] * 3, "phase": [0.0] * 3, "omega": [1.0], "t_on": [0.0]},
        "reference": {"amplitude": [0.5] * n, "omega": [1.0] * n, "phase": ph, "offset": [0.0] * n},
        "plant": {"theta": [0.2] * nth},
    }


def _arm_eval(robot, loop, observer_form, blocks, arm_layout):
    """One arm's closed loop given the coupling aggregates (an SX Function, inlined per arm).

    Inputs ``t, xi, p, d, w1, w2, a, wa``: the arm's state, the parameters, its coupling
    degree ``d_i = sum_j K_ij``, ``w1_i = sum_j K_ij x1hat_j``, ``w2_i = sum_j K_ij x2hat_j``,
    the loop unknown ``a_i`` and ``wa_i = sum_j K_ij a_j`` (so ``(L a)_i = d_i a_i - wa_i``).
    Outputs: ``xdot`` (torque (6.23) evaluated at ``a``), the loop residual ``R = A a - tau -
    c``, the blocks ``A, T`` and the signals ``tau, qr, qrd, qrdd, qdd, x2hat_dot, S, fext``.
    """
    n, nth = robot.nv, control.theta_size(robot)
    param_layout = [(f"{b}.{nm}", s) for b, lay in blocks.items() for nm, s in lay]
    npar = sum(s for _, s in param_layout)
    nxa = sum(s for _, s in arm_layout)
    t, xi, par = ca.SX.sym("t"), ca.SX.sym("xi", nxa), ca.SX.sym("p", npar)
    d, w1, w2, a, wa = (ca.SX.sym(s, n) for s in ("d", "w1", "w2", "a", "wa"))
    ps, k = {}, 0
    for nm, s in param_layout:
        ps[nm] = par[k : k + s]
        k += s
    xs, k = {}, 0
    for nm, s in arm_layout:
        xs[nm] = xi[k : k + s]
        k += s
    A_, w, ph, off = (ps[f"reference.{k}"] for k in ("amplitude", "omega", "phase", "offset"))
    arg = w * t + ph
    d0, d1, d2 = off + A_ * ca.sin(arg), A_ * w * ca.cos(arg), -A_ * w**2 * ca.sin(arg)
    Fa, Fph, Fw, Fon = (ps[f"force.{k}"] for k in ("amplitude", "phase", "omega", "t_on"))
    fext = ca.if_else(t >= Fon, Fa * ca.sin(Fw * (t - Fon) + Fph), ca.DM.zeros(3))
    pc = ca.vertcat(*[ps[f"controller.{nm}"] for nm, _ in blocks["controller"]])
    po = ca.vertcat(*[ps[f"observer.{nm}"] for nm, _ in blocks["observer"]])
    q, qd, x1, x2 = xs["q"], xs["qd"], xs["x1hat"], xs["x2hat"]
    qr = d0 - (d * x1 - w1)  # (6.18) on the estimates
    qrd = d1 - (d * x2 - w2)  # (6.19)
    qrdd = d2 - (d * a - wa)  # (6.20)
    tau, T, ad, ed, Td = arm_controller(robot)(t, x1, x2, qr, qrd, qrdd, xs["ahat"], xs["etahat"], xs["Thetahat"], pc)
    Ao, co, x1d = observer_affine(robot, t, x1, x2, q, qd, po, observer_form)
    Mt, ht = true_model(robot, ps["plant.theta"])
    Mq = Mt(q)
    cp = ca.mtimes(robot.symbolic().J(q)[0:3, :].T, fext) - ht(q, qd)  # (6.14): M qdd = tau + J^T Fext - h
    qdd = ca.solve(Mq, tau + cp)
    x2d = ca.solve(Ao, tau + co)  # (6.50)
    A, c = (Mq, cp) if loop == "exact" else (Ao, co)
    R = ca.mtimes(A, a) - tau - c
    xdot = ca.vertcat(qd, qdd, x1d, x2d, ad, ed, Td)
    S = (qrd - x2) + ps["controller.Lambda"] * (qr - x1)  # (6.21) as the controller sees it
    return ca.Function(
        "sync_arm",
        [t, xi, par, d, w1, w2, a, wa],
        [xdot, R, A, T, tau, qr, qrd, qrdd, qdd, x2d, S, fext],
        ["t", "xi", "p", "d", "w1", "w2", "a", "wa"],
        ["xdot", "R", "A", "T", "tau", "qr", "qrd", "qrdd", "qdd", "x2hat_dot", "S", "fext"],
    )


def build_sync_loop(robot, p, *, coupling=None, loop="exact", observer_form="6.50", newton=5, jacobian="exact",
                    params=None):
    """Build the p-arm closed loop of chapter 6 (:mod:`khan2015.sync`) as CasADi SX Functions.

    Parameters
    ----------
    robot : workbench.Robot
        The arm (every arm is this robot).
    p : int
        Number of arms (>= 1; synchronization needs >= 2).
    coupling : see :func:`coupling_table`
    loop : {"exact", "estimated"}
        Resolution of the algebraic loop of (6.20) (the module docstring of :mod:`khan2015.sync`).
    observer_form : {"6.50", "5.29"}
    newton : int
        Global Newton iterations on the loop, unrolled in the graph, from ``a = 0``.
    jacobian : {"exact", "block"}
        The Jacobian ``rhs`` reports to CVODES (``custom_jacobian``): ``"exact"`` is the
        exact Jacobian with the loop differentiated by the implicit function theorem
        (``O(p^2)`` entries: the all-to-all coupling makes it dense); ``"block"`` keeps only
        the arms' diagonal blocks with the coupling aggregates frozen (``O(p)``; CVODES then
        runs a modified Newton: same solution within tolerances, more iterations). The
        value of ``rhs`` is the same either way.
    params : dict, optional
        ``{block: {name: value}}`` over the defaults (blocks ``controller``, ``observer``,
        ``force``, ``reference``, ``plant``).

    Returns
    -------
    SyncLoop
    """
    if loop not in LOOPS:
        raise WorkbenchError(f"unknown loop resolution {loop!r}; known: {', '.join(LOOPS)}")
    if observer_form not in OBSERVER_FORMS:
        raise WorkbenchError(f"unknown observer form {observer_form!r}; known: {', '.join(OBSERVER_FORMS)}")
    if jacobian not in ("exact", "block"):
        raise WorkbenchError(f"unknown jacobian {jacobian!r}; known: exact, block")
    if not isinstance(p, (int, np.integer)) or isinstance(p, bool) or p < 1:
        raise WorkbenchError(f"number of arms must be a positive integer, got {p!r}")
    if not isinstance(newton, (int, np.integer)) or newton < 1:
        raise WorkbenchError(f"newton iterations must be a positive integer, got {newton!r}")
    p = int(p)
    n, nth = robot.nv, control.theta_size(robot)
    if robot.nq != n:
        raise WorkbenchError(f"the synchronization loop needs nq == nv, robot '{robot.name}' has nq={robot.nq}, nv={n}")
    K = coupling_table(p, n, coupling)
    blocks = {
        "controller": controller_ch6_layout(n, nth),
        "observer": observers.observer_layout("tvhgo"),
        "force": list(FORCE_LAYOUT),
        "reference": [("amplitude", n), ("omega", n), ("phase", n), ("offset", n)],
        "plant": [("theta", nth)],
    }
    param_layout = [(f"{b}.{nm}", s) for b, lay in blocks.items() for nm, s in lay]
    arm_layout = [("q", n), ("qd", n), ("x1hat", n), ("x2hat", n), ("ahat", 1), ("etahat", 1), ("Thetahat", nth)]
    nxa = sum(s for _, s in arm_layout)
    npar = sum(s for _, s in param_layout)
    arm = _arm_eval(robot, loop, observer_form, blocks, arm_layout)
    deg = [ca.DM(K[i].sum(axis=0)) for i in range(p)]  # d_i = sum_j K_ij (diagonal)

    t = ca.SX.sym("t")
    x = ca.SX.sym("x", p * nxa)
    par = ca.SX.sym("p", npar)
    xi = [x[i * nxa : (i + 1) * nxa] for i in range(p)]
    o1, o2 = 2 * n, 3 * n
    w1 = weighted_sums(K, [v[o1 : o1 + n] for v in xi])
    w2 = weighted_sums(K, [v[o2 : o2 + n] for v in xi])

    def evaluate(acc):
        wa = weighted_sums(K, acc)
        return [arm(t, xi[i], par, deg[i], w1[i], w2[i], acc[i], wa[i]) for i in range(p)], wa

    def newton_step(acc):
        ev, _ = evaluate(acc)
        step = solve_structured([e[2] for e in ev], [e[3] for e in ev], [e[1] for e in ev], K)
        return [acc[i] - step[i] for i in range(p)]

    acc = [ca.SX.zeros(n, 1) for _ in range(p)]
    for _ in range(newton):
        acc = newton_step(acc)
    ev, wa = evaluate(acc)
    xdot = ca.vertcat(*[e[0] for e in ev])
    resid = ca.mmax(ca.fabs(ca.vertcat(*[e[1] for e in ev])))
    astar = ca.vertcat(*acc)

    # Jacobian reported to CVODES
    if jacobian == "exact":
        a_in = ca.SX.sym("a_star", p * n)
        acc2 = newton_step([a_in[i * n : (i + 1) * n] for i in range(p)])  # one step from a*: IFT derivative
        ev2, _ = evaluate(acc2)
        core = ca.vertcat(*[e[0] for e in ev2])
        jt, jx, jp = ca.jacobian(core, t), ca.jacobian(core, x), ca.jacobian(core, par)
        subs = [ca.substitute(m, a_in, astar) for m in (jt, jx, jp)]
    else:
        xs_, as_, was_ = ca.SX.sym("xi", nxa), ca.SX.sym("a", n), ca.SX.sym("wa", n)
        ds_, w1s, w2s = ca.SX.sym("d", n), ca.SX.sym("w1", n), ca.SX.sym("w2", n)
        e0 = arm(t, xs_, par, ds_, w1s, w2s, as_, was_)
        a_loc = as_ - ca.solve(e0[2] + ca.mtimes(e0[3], ca.diag(ds_)), e0[1])  # local Newton step, aggregates frozen
        e1 = arm(t, xs_, par, ds_, w1s, w2s, a_loc, was_)
        bj = ca.Function("sync_arm_block_jac", [t, xs_, par, ds_, w1s, w2s, as_, was_],
                         [ca.jacobian(e1[0], xs_), ca.jacobian(e1[0], t), ca.jacobian(e1[0], par)])
        parts = [bj(t, xi[i], par, deg[i], w1[i], w2[i], acc[i], wa[i]) for i in range(p)]
        subs = [ca.vertcat(*[pp[1] for pp in parts]), ca.diagcat(*[pp[0] for pp in parts]),
                ca.vertcat(*[pp[2] for pp in parts])]
    xdot_out = ca.SX.sym("out_xdot", xdot.shape[0])
    jac_full = ca.Function("jac_sync_rhs", [t, x, par, xdot_out], subs,
                           ["t", "x", "p", "out_xdot"], ["jac_xdot_t", "jac_xdot_x", "jac_xdot_p"])
    rhs = ca.Function("sync_rhs", [t, x, par], [xdot], ["t", "x", "p"], ["xdot"],
                      {"custom_jacobian": jac_full, "jac_penalty": 0})
    jac = ca.Function("sync_jac", [t, x, par], [subs[1]], ["t", "x", "p"], ["J"])

    def cat(k):
        return ca.horzcat(*[e[k] for e in ev])

    blocks_val = ca.horzcat(cat(2), cat(3))
    outputs = ca.Function(
        "sync_outputs",
        [t, x, par],
        [cat(4), ev[0][11], cat(5), cat(6), cat(7), cat(8), cat(9), cat(10), resid, blocks_val],
        ["t", "x", "p"],
        ["tau", "fext", "qr", "qrd", "qrdd", "qdd", "xhat_ddot", "S", "loop_residual", "loop_blocks"],
    )
    a_sym = ca.SX.sym("a", p * n)
    ev_a, _ = evaluate([a_sym[i * n : (i + 1) * n] for i in range(p)])
    residual = ca.Function("sync_loop_residual", [t, x, par, a_sym],
                           [ca.vertcat(*[e[1] for e in ev_a]), ca.jacobian(ca.vertcat(*[e[1] for e in ev_a]), a_sym)],
                           ["t", "x", "p", "a"], ["R", "dR_da"])
    sl = SyncLoop(robot=robot, p=p, loop=loop, observer_form=observer_form, K=K, newton=int(newton), rhs=rhs, jac=jac,
                  outputs=outputs, arm_layout=arm_layout, param_layout=param_layout, p0=np.zeros(npar), n=n,
                  ntheta=nth, blocks=blocks)
    sl.jacobian = jacobian
    sl.residual = residual
    sl.loop_solution = ca.Function("sync_loop_solution", [t, x, par], [astar], ["t", "x", "p"], ["a"])
    sl.p0 = sl.pack_params(_defaults(robot), base=np.zeros(npar))
    sl.p0 = sl.pack_params(params or {})
    return sl


def loop_blocks(sl, t, x, p):
    """Numeric ``(A, T)`` lists of the linearised loop at ``(t, x, p)`` (for :func:`check_well_posed`)."""
    B = np.asarray(sl.outputs(t, x, p)[9])
    n, P = sl.n, sl.p
    A = [B[:, i * n : (i + 1) * n] for i in range(P)]
    T = [B[:, (P + i) * n : (P + i + 1) * n] for i in range(P)]
    return A, T


