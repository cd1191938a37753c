"""The separation check (4.26)-(4.28) of an observer design with a controller.

:func:`separation_check`: the eigenvalues of the linearised observer-controller loop against the
union of the controller's and the observer's, and the same on the nonlinear closed loop's
jacobian.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from .numbers import complex_list, float_rows, sorted_complex
from .observer_linearisation import default_controller, reference_component, reference_point
from .stability import match_residual, pbh_modes

__all__ = ["separation_check"]


def _controller_linearisation(robot, lin, controller=None, states=None):
    """``K = -d tau_c / d xhat`` of ``controller`` (a :class:`workbench.Controller`, default the
    library's computed torque) at the reference point ``xhat = x_ref``, its own states at their
    initial values (or ``states``), default gains."""
    from ..loop.closed_loop import build_closed_loop

    controller = controller or default_controller()
    cl = build_closed_loop(robot, controller, reference=reference_component())
    f = cl.controller_fn
    n = lin.n
    rc = cl.components["controller"]
    x0 = cl.initial_state(lin.q, lin.qd, states or {})
    z = np.concatenate([cl.split_state(x0)[k] for k, _ in rc.state_layout] or [np.zeros(0)])
    pc = np.concatenate([cl.p0[s] for k, s in cl.param_slices().items() if k.startswith("controller.")] or [np.zeros(0)])
    qh, qdh = ca.SX.sym("qh", n), ca.SX.sym("qdh", n)
    qr, qrd, qrdd = reference_point(n, lin.t_ref)
    args = [lin.t_ref, qh, qdh, qr, qrd, qrdd] + ([z] if rc.state_layout else []) + [pc]
    tau = f(*args)
    tau = tau[0] if isinstance(tau, (tuple, list)) else tau
    F = ca.Function("ctrl_lin", [qh, qdh], [tau, ca.jacobian(tau, ca.vertcat(qh, qdh))])
    t0, J = (np.array(v) for v in F(lin.q, lin.qd))
    return -J, t0.ravel(), pc


def separation_check(robot, design, *, theta=0.2, e0=0.05, controller=None, controller_states=None):
    """Separation (4.26)-(4.28) for the linearised observer-based closed loop, and where it fails.

    Linear claim: with ``u = -K xhat`` (``K`` the jacobian of the chapter-5 controller at the
    reference point) the block matrix ``Abar = [[A - BK, BK], [0, A - LC]]`` (4.27) has the
    eigenvalues ``eig(A - BK) u eig(A - LC)`` (4.28); residuals: optimal eigenvalue matching and
    the determinant identity at seeded random ``s``.

    Nonlinear evidence (when the design has a gains layout): the jacobian of the closed loop
    of :mod:`workbench.loop.closed_loop` (adaptation frozen: ``gamma_a = gamma_eta = Gamma = 0``,
    no force) at the reference point, in coordinates ``(x, e = x - xhat)``, for (a) the nominal
    plant with ``xhat = x``, (b) the true plant ``theta`` = +20 % and (c) the nominal plant with an
    estimation error ``e0`` (rad) in ``x1hat``. Separation needs the block ``d e'/d x`` to vanish;
    it is ``d delta/d x`` of the mismatch ``delta = f(x) - f0(xhat)`` (4.36).
    """
    lin = design.lin
    robot_obj = robot
    n = lin.n
    # the linear block matrix uses the robot's linearisation A_lin and the design's L, C
    A, C, L = lin.A_lin, lin.C, design.L
    K, tau_c, pc = _controller_linearisation(robot_obj, lin, controller, controller_states)
    B = lin.B
    Acl_c, Acl_o = A - B @ K, A - L @ C
    Z = np.zeros_like(A)
    Abar = np.block([[Acl_c, B @ K], [Z, Acl_o]])  # (4.26)-(4.27)
    ev_bar = np.linalg.eigvals(Abar)
    union = np.concatenate([np.linalg.eigvals(Acl_c), np.linalg.eigvals(Acl_o)])
    scale = max(1.0, np.abs(ev_bar).max())
    res = match_residual(ev_bar, union)
    rng = np.random.default_rng(1)
    det_res = 0.0
    for _ in range(5):
        s = complex(*(rng.normal(size=2) * scale))
        I2 = np.eye(2 * n)
        lhs = np.linalg.slogdet(s * np.eye(4 * n) - Abar)
        r1 = np.linalg.slogdet(s * I2 - Acl_c)
        r2 = np.linalg.slogdet(s * I2 - Acl_o)
        d = abs(lhs[0] * np.exp(lhs[1] - r1[1] - r2[1]) - r1[0] * r2[0])
        det_res = max(det_res, float(d))
    out = {
        "controller": "K = -d tau_c/d xhat of (5.4)-(5.8) at the reference point (ahat = 0.02, etahat = 0, Thetahat = 0, default gains)",
        "K": float_rows(K),
        "tau_c_minus_tau_ref": float(np.abs(tau_c - lin.tau).max()),
        "stabilisable_AB": {"verdict": not pbh_modes(A, B, dual=True), "uncontrollable_modes": pbh_modes(A, B, dual=True)},
        "controller_poles": complex_list(sorted_complex(np.linalg.eigvals(Acl_c))),
        "observer_poles": complex_list(sorted_complex(np.linalg.eigvals(Acl_o))),
        "linear": {
            "claim": "eig([[A - BK, BK], [0, A - LC]]) = eig(A - BK) u eig(A - LC) (4.26)-(4.28)",
            "eigenvalue_residual_rel": res / scale,
            "determinant_identity_residual_rel": det_res,
            "determinant_seed": 1,
            "verdict": bool(res / scale < 1e-6 and det_res < 1e-6),
        },
    }
    if design.observer is None:
        out["nonlinear"] = {"note": f"not evaluated: {design.layout_note}"}
        return out
    out["nonlinear"] = _nonlinear_separation(robot_obj, design, Abar, union, theta, e0, controller, controller_states)
    return out


def _nonlinear_separation(robot, design, Abar, union, theta, e0, controller=None, controller_states=None):
    from ..loop.closed_loop import build_closed_loop
    from ..components import observers as obs_lib

    lin = design.lin
    n = lin.n
    pvals = list(design.p)
    n_ = robot.nv
    if design.observer == "luenberger":
        observer, obs = obs_lib.luenberger(), {"L": pvals}
    elif design.observer == "hgo":  # no saturation in the linearisation
        observer, obs = obs_lib.high_gain(), {"alpha1": pvals[0], "alpha2": pvals[1], "eps": pvals[2]}
    else:  # scalar gains measuring q and qd: the matrix-gain observer with L = [[L1, L2], [L3, L4]] (x) I
        L = np.kron(np.array([[pvals[0], pvals[1]], [pvals[2], pvals[3]]]), np.eye(n_))
        observer, obs = obs_lib.luenberger(measures=("q", "qd")), {"L": L.ravel(order="F").tolist()}
    T = np.block([[np.eye(2 * n), np.zeros((2 * n, 2 * n))], [np.eye(2 * n), -np.eye(2 * n)]])  # (x, xhat) -> (x, e)
    cases = {}
    for tag, th, off in (("nominal_plant_xhat_eq_x", 0.0, 0.0), (f"true_plant_theta_{theta:g}", theta, 0.0),
                         (f"nominal_plant_estimation_error_{e0:g}rad", 0.0, e0)):
        cl = build_closed_loop(robot, controller or default_controller(), observer=observer,
                               reference=reference_component(), uncertainty=th, params={"observer": obs})
        x1h = lin.q + off
        x0 = cl.initial_state(lin.q, lin.qd, {"qhat": x1h, "qdhat": lin.qd, **(controller_states or {})})
        J = np.array(cl.jac(lin.t_ref, x0, cl.p0))[: 4 * n, : 4 * n]
        Jt = T @ J @ T  # T^{-1} = T
        ll = Jt[2 * n :, : 2 * n]
        ev = np.linalg.eigvals(Jt)
        scale = max(1.0, np.abs(ev).max())
        c = {
            "theta": th,
            "x1hat_offset": off,
            "de_dx_block_norm": float(np.linalg.norm(ll, 2)),
            "de_dx_block_rel": float(np.linalg.norm(ll, 2) / max(1.0, np.linalg.norm(Jt, 2))),
            "eigenvalue_residual_vs_union_rel": match_residual(ev, union) / scale,
            "jacobian_minus_Abar_rel": float(np.abs(Jt - Abar).max() / max(1.0, np.abs(Abar).max())),
            "eigenvalues": complex_list(sorted_complex(ev)),
        }
        c["separation_holds"] = bool(c["de_dx_block_rel"] < 1e-9 and c["eigenvalue_residual_vs_union_rel"] < 1e-6)
        cases[tag] = c
    return {
        "method": "jacobian of closed_loop_rhs (workbench.loop.closed_loop) at the reference point, states (q, qd, "
                  "x1hat, x2hat) mapped to (x, e = x - xhat); adaptation frozen (gamma_a = gamma_eta = Gamma = 0), Fext = 0",
        "cases": cases,
        "explanation": "e' = f(x, tau) - f0(xhat, tau) - L C e: the block d e'/d x = df/dx(x) - df0/dx(xhat) + "
                       "(df/dtau(x) - df0/dtau(xhat)) dtau/dxhat vanishes only if the observer's model is exact "
                       "(f0 = f) and it is evaluated on xhat = x; the mismatch delta(x, xtilde) of (4.36) couples the "
                       "estimation error to the plant state, so the closed loop is not block triangular and its "
                       "eigenvalues are not the union of the controller's and the observer's",
    }
