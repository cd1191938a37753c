"""Observer gains by pole placement, Kalman/LQE and high gain, with their evidence.

:func:`design_observer` linearises the plant, designs ``L`` (:func:`place_design`,
:func:`lqe_design`, :func:`hgo_design`), maps it to a gains vector of the library's observers when
its blocks are scalar multiples of the identity (checked against the observer Function's jacobian)
and reports poles, Lyapunov solution and H-infinity norm (:class:`ObserverDesign`);
:func:`analyse_gains` does the same for given gains. The method is described in
:mod:`workbench.analysis.observer_design`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import WorkbenchError
from .hinf import clustered_eigenvalues, hinf_norm, hinf_versus_eps
from .numbers import complex_list, float_list, float_rows, format_pole, format_poles, format_reals, sorted_complex
from .observer_linearisation import Linearisation, linearise
from .stability import match_residual, pbh_modes, routh_hurwitz

__all__ = [
    "METHODS", "ObserverDesign", "place_design", "lqe_design", "hgo_design", "design_observer",
    "analyse_gains",
]

METHODS = ("place", "lqe", "hgo")


@dataclass
class ObserverDesign:
    """An observer design and its evidence (:mod:`workbench.analysis.observer_design`).

    Attributes
    ----------
    L : numpy.ndarray
        Full gain matrix, ``2n x ny``.
    observer : str or None
        ``"hgo"`` / ``"chgo"`` when ``L`` fits :data:`workbench.observers.OBSERVER_LAYOUTS`.
    p : list of float or None
        The gains vector for that observer.
    report : dict
        Poles, Hurwitz verdict, Lyapunov solution, H-infinity norm, layout check, ...
    """

    method: str
    lin: Linearisation
    L: np.ndarray
    observer: object = None
    p: object = None
    layout_note: str = ""
    settings: dict = field(default_factory=dict)
    report: dict = field(default_factory=dict)

    @property
    def A_obs(self):
        """``A - L C``, the error dynamics (4.16)."""
        return self.lin.A - self.L @ self.lin.C

    def to_dict(self):
        return {
            "method": self.method,
            "settings": self.settings,
            "linearisation": self.lin.to_dict(),
            "L": float_rows(self.L),
            "observer": self.observer,
            "p": self.p,
            "layout_note": self.layout_note,
            **self.report,
        }


def _block_scalar(L, n, ny):
    """``[[c11 I, c12 I], [c21 I, c22 I]]`` coefficients of ``L`` if it has that form, else None."""
    nb = ny // n
    coef = np.zeros((2, nb))
    scale = max(1.0, np.abs(L).max())
    for i in range(2):
        for j in range(nb):
            blk = L[i * n : (i + 1) * n, j * n : (j + 1) * n]
            c = float(np.trace(blk) / n)
            if np.abs(blk - c * np.eye(n)).max() > 1e-9 * scale:
                return None
            coef[i, j] = c
    return coef


def _map_layout(design):
    """Set ``observer``/``p``/``layout_note`` from ``L`` (:mod:`workbench.analysis.observer_design`, "Gains layout")."""
    lin, L = design.lin, design.L
    n = lin.n
    if design.method == "hgo":
        return
    if lin.output == "velocity":
        design.layout_note = "velocity-only output: the chapter-5 observers all measure the position; no layout"
        return
    coef = _block_scalar(L, n, lin.C.shape[0])
    if coef is None and lin.output == "position":
        design.observer, design.p = "luenberger", [float(v) for v in np.asarray(L).ravel(order="F")]
        design.layout_note = (
            "L is a full matrix (its n x n blocks are not scalars times I): observer_luenberger, "
            "the workbench's matrix-gain position observer, p = vec(L) column-major"
        )
        return
    if coef is None:
        design.layout_note = (
            "L is a full matrix (its n x n blocks are not scalars times I); observer_chgo "
            "(scalar gains L1..L4) cannot hold it and the matrix-gain observer_luenberger measures "
            "the position only: use L"
        )
        return
    if lin.output == "position":
        design.observer, design.p = "chgo", [coef[0, 0], 0.0, coef[1, 0], 0.0]
        design.layout_note = "observer_chgo with L2 = L4 = 0 (position-only correction)"
    else:
        design.observer, design.p = "chgo", [coef[0, 0], coef[0, 1], coef[1, 0], coef[1, 1]]
        design.layout_note = "observer_chgo (5.28)-(5.29), L = [[L1 I, L2 I], [L3 I, L4 I]]"
    design.p = [float(v) for v in design.p]


def _scalar_gain_observer(robot, xh1, xh2, y, y2, tau, p):
    r"""The observer with scalar gains measuring position and velocity (C = I):

    .. math::

        \dot{\hat x}_1 = \hat x_2 + L_1 (y - \hat x_1) + L_2 (y_2 - \hat x_2),\qquad
        \dot{\hat x}_2 = M_0^{-1}(\hat x_1)[\tau - h_0(\hat x_1, \hat x_2)] + L_3 (y - \hat x_1) + L_4 (y_2 - \hat x_2)
    """
    sym = robot.symbolic()
    e1, e2 = y - xh1, y2 - xh2
    acc = ca.solve(sym.M(xh1), tau - sym.h(xh1, xh2))
    return [xh2 + p[0] * e1 + p[1] * e2, acc + p[2] * e1 + p[3] * e2]


def _layout_check(robot, design):
    """Jacobian of the observer Function wrt (x1hat, x2hat) vs ``A_lin - L C_used`` at the point."""
    lin = design.lin
    n = lin.n
    if design.observer is None:
        return None
    x1, x2, tau = lin.q, lin.qd, lin.tau
    xh1, xh2 = ca.SX.sym("xh1", n), ca.SX.sym("xh2", n)
    if design.observer in ("hgo", "luenberger"):
        from ..loop.closed_loop import build_closed_loop
        from ..components import controllers, observers as obs_lib

        comp = obs_lib.high_gain() if design.observer == "hgo" else obs_lib.luenberger()
        ofn = build_closed_loop(robot, controllers.pd_gravity(), observer=comp).observer_fn
        po = design.p[:3] if design.observer == "hgo" else design.p
        out = ofn(0.0, x1, tau, ca.vertcat(xh1, xh2), po)[0]
        out = [out[:n], out[n:]]
        fname = f"observer ({comp.name})"
        Lused, Cused = design.L, np.hstack([np.eye(n), np.zeros((n, n))])
        if design.observer == "luenberger":
            Lused = np.asarray(design.p).reshape(2 * n, n, order="F")
    else:
        out = _scalar_gain_observer(robot, xh1, xh2, x1, x2, tau, design.p)
        fname = "scalar-gain observer measuring q and qd (L = [[L1 I, L2 I], [L3 I, L4 I]])"
        c = design.p
        I = np.eye(n)
        Lused, Cused = np.block([[c[0] * I, c[1] * I], [c[2] * I, c[3] * I]]), np.eye(2 * n)
    J = ca.Function("J", [xh1, xh2], [ca.jacobian(ca.vertcat(*out), ca.vertcat(xh1, xh2))])
    Jn = np.array(J(x1, x2))
    ref = lin.A_lin - Lused @ Cused
    ref_design = lin.A_lin - design.L @ lin.C
    scale = max(1.0, np.abs(ref).max())
    return {
        "function": fname,
        "residual_rel": float(np.abs(Jn - ref).max() / scale),
        "same_error_dynamics_as_design": bool(np.abs(ref - ref_design).max() <= 1e-12 * scale),
        "passed": bool(np.abs(Jn - ref).max() <= 1e-9 * scale and np.abs(ref - ref_design).max() <= 1e-12 * scale),
        "note": "d(observer rhs)/d(x1hat, x2hat) at the reference point equals A_lin - L C",
    }


def _analyse(robot, design):
    """Poles, Hurwitz verdict, Lyapunov solution, H-infinity norm (:mod:`workbench.analysis.observer_design`)."""
    import control

    lin = design.lin
    Aobs = design.A_obs
    poles = np.linalg.eigvals(Aobs)
    rep = {}
    rep["poles"] = complex_list(sorted_complex(clustered_eigenvalues(poles, Aobs)))
    mr = float(np.max(poles.real))
    acc = float((design.report.get("design") or {}).get("pole_accuracy") or 0.0)
    rep["hurwitz"] = {"verdict": bool(mr + acc < 0), "max_real_part": mr,
                      "evidence": "eigenvalues of A - L C (numpy.linalg.eigvals)"
                      + (f"; max Re + pole accuracy {acc:.2g} < 0 required" if acc else "")}
    n2 = Aobs.shape[0]
    if mr < 0:
        P = np.asarray(control.lyap(Aobs.T, np.eye(n2)))
        res = Aobs.T @ P + P @ Aobs + np.eye(n2)
        w = np.linalg.eigvalsh((P + P.T) / 2)
        rep["lyapunov"] = {
            "equation": "(A - LC)^T P + P (A - LC) = -I (control.lyap)",
            "P": float_rows(P),
            "eigenvalues": float_list(w),
            "positive_definite": bool(w.min() > 0),
            "condition_number": float(np.linalg.cond(P)),
            "residual": float(np.abs(res).max()),
        }
        h = hinf_norm(Aobs, lin.Bd, np.eye(n2))
    else:
        rep["lyapunov"] = {"equation": "(A - LC)^T P + P (A - LC) = -I", "P": None,
                           "note": "A - L C is not Hurwitz: no positive definite solution"}
        h = {"value": float("inf"), "method": "not Hurwitz: norm is infinite"}
    rep["hinf"] = {"transfer": "delta -> e = x - xhat, G(s) = (sI - A + LC)^{-1} Bd (4.40)", **h}
    rep["layout_check"] = _layout_check(robot, design)
    return rep


def _sym_check(name, M, size):
    M = np.asarray(M, dtype=float)
    if M.shape != (size, size):
        raise WorkbenchError(f"{name} must be {size} x {size}, got {M.shape}")
    if not np.all(np.isfinite(M)):
        raise WorkbenchError(f"{name} must be finite")
    if np.abs(M - M.T).max() > 1e-12 * max(1.0, np.abs(M).max()):
        raise WorkbenchError(f"{name} must be symmetric")
    return (M + M.T) / 2


def _as_matrix(name, value, size):
    """Scalar -> value I, vector -> diag, matrix -> itself."""
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise WorkbenchError(f"{name} must be a number, a list (diagonal) or a matrix, got {value!r}") from None
    if a.ndim == 0:
        return float(a) * np.eye(size)
    if a.ndim == 1:
        if a.size != size:
            raise WorkbenchError(f"{name} diagonal must have {size} entries, got {a.size}")
        return np.diag(a)
    return _sym_check(name, a, size)


def _parse_poles(poles):
    try:
        vals = np.array([complex(p) for p in poles])
    except (TypeError, ValueError) as exc:
        raise WorkbenchError(f"poles must be numbers (complex as -1+2j): {exc}") from None
    if not np.all(np.isfinite(vals)):
        raise WorkbenchError("poles must be finite")
    return vals


def _psd_sqrt(Q):
    w, V = np.linalg.eigh(Q)
    return V @ np.diag(np.sqrt(np.clip(w, 0, None))) @ V.T


def _conjugate_closed(p):
    rest = list(p)
    tol = 1e-9 * max(1.0, np.abs(p).max())
    while rest:
        z = rest.pop(0)
        if abs(z.imag) <= tol:
            continue
        k = next((i for i, w in enumerate(rest) if abs(w - np.conj(z)) <= tol), None)
        if k is None:
            return False
        rest.pop(k)
    return True


def place_design(lin, poles):
    """Pole placement (4.19)-(4.21): ``L`` with ``eig(A - L C) = poles``.

    ``poles`` has ``2n`` entries, or 2 on the chain model with position output (then placed per
    joint with ``control.acker`` on ``[[0, 1], [0, 0]], [1, 0]`` and repeated, ``L = l (x) I``).
    Otherwise ``control.place`` on the dual pair ``(A^T, C^T)`` (``acker`` for a scalar output).

    Raises :class:`WorkbenchError` if a pole is not in the open left half-plane, complex poles
    are not in conjugate pairs, a mode is unobservable, or the placement fails / misses.
    """
    import control

    n2 = lin.A.shape[0]
    n = lin.n
    p = _parse_poles(poles)
    convergence = {"converged": True}
    per_joint = lin.model == "chain" and lin.output == "position" and p.size == 2 and n2 != 2
    if p.size != n2 and not per_joint:
        raise WorkbenchError(f"give {n2} poles for a {n}-joint robot (2 per joint on the chain model), got {p.size}")
    if np.max(p.real) >= 0:
        raise WorkbenchError(f"observer poles must have negative real parts (Hurwitz), got {format_poles(p)}")
    if not _conjugate_closed(p):
        raise WorkbenchError(f"poles cannot be placed: complex poles must come in conjugate pairs, got {format_poles(p)}")
    unobs = pbh_modes(lin.A, lin.C)
    if unobs:
        lam = ", ".join(format_pole(complex(*m["eigenvalue"])) for m in unobs)
        raise WorkbenchError(
            f"poles cannot be placed: (A, C) is not observable, mode(s) {lam} unobservable "
            f"(PBH rank {unobs[0]['rank']} < {n2}) on the {lin.model} model with {lin.output} output"
        )
    if not per_joint and lin.C.shape[0] > 1:
        rank = int(np.linalg.matrix_rank(lin.C))
        for z in p:
            mult = int(np.sum(np.abs(p - z) <= 1e-9 * max(1.0, abs(z))))
            if mult > rank:
                raise WorkbenchError(
                    f"poles cannot be placed: {format_pole(z)} is repeated {mult} times, more than rank(C) = {rank} "
                    "(control.place / scipy place_poles); give distinct poles, or 2 per joint with --model chain"
                )
    if per_joint:
        l = np.asarray(control.acker(np.array([[0.0, 1.0], [0.0, 0.0]]).T, np.array([[1.0], [0.0]]), p)).reshape(2, 1)
        L = np.kron(l, np.eye(n))
        target = np.repeat(p, n)
        how = "control.acker per joint on the chain (4.34)-(4.35), L = l (x) I"
    else:
        try:
            if lin.C.shape[0] == 1:
                L = np.asarray(control.acker(lin.A.T, lin.C.T, p)).reshape(-1, 1)
                how = "control.acker on (A^T, C^T)"
            else:
                import warnings

                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always")
                    L = np.asarray(control.place(lin.A.T, lin.C.T, p)).T
                how = "control.place on (A^T, C^T) (scipy place_poles, YT)"
                notes = [str(w.message).replace("\n", " ") for w in caught if "onvergence" in str(w.message)]
                if notes:
                    convergence = {"converged": False, "warning": notes[0]}
        except Exception as exc:  # noqa: BLE001 (python-control / scipy raise several kinds)
            msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise WorkbenchError(f"poles {format_poles(p)} cannot be placed: {msg}") from None
        target = p
    got = np.linalg.eigvals(lin.A - L @ lin.C)
    res = match_residual(got, target)
    scale = max(1.0, np.abs(target).max())
    if not np.all(np.isfinite(L)) or res > 1e-6 * scale:
        raise WorkbenchError(f"poles {format_poles(p)} cannot be placed: achieved {format_poles(got)} (residual {res:.3g})")
    w, V = np.linalg.eig(lin.A - L @ lin.C)
    kappa = float(np.linalg.cond(V))
    # Bauer-Fike: round-off of size eps ||A - LC|| moves each pole by at most kappa(V) times that
    accuracy = float(kappa * np.finfo(float).eps * max(np.linalg.norm(lin.A - L @ lin.C, 2), 1.0))
    ok = convergence["converged"] and res <= max(1e-9 * scale, 10 * accuracy)
    verdict = "holds" if ok else "inconclusive"
    why = ("poles placed to the requested values within the round-off bound" if ok else
           (f"python-control did not converge ({convergence.get('warning', '')})" if not convergence["converged"] else
            "placement residual above the round-off bound")
           + f"; eigenvector condition number {kappa:.3g}: computed poles are accurate to +-{accuracy:.2g} only")
    return L, {"how": how, "requested": complex_list(sorted_complex(target)), "placement_residual": res,
               "placement_residual_rel": res / scale, "eigenvector_condition": kappa, "pole_accuracy": accuracy,
               "verdict": verdict, "evidence": why, **convergence}


def lqe_design(lin, Q, R):
    """Kalman/LQE gain (4.17)-(4.18): ``L = P C^T R^{-1}``, ``A P + P A^T - P C^T R^{-1} C P + Q = 0``.

    ``control.lqe(A, I, C, Q, R)``. Checks first: ``R`` symmetric positive definite, ``Q``
    symmetric positive semi-definite, ``(A, C)`` detectable and ``(A, Q^{1/2})`` stabilisable
    (PBH tests on the modes with ``Re >= 0``).
    """
    import control

    n2, ny = lin.A.shape[0], lin.C.shape[0]
    Q = _as_matrix("Q", Q, n2)
    R = _as_matrix("R", R, ny)
    wq, wr = np.linalg.eigvalsh(Q), np.linalg.eigvalsh(R)
    if wr.min() <= 0:
        raise WorkbenchError(f"R must be positive definite, its eigenvalues are {format_reals(wr)}")
    if wq.min() < -1e-12 * max(1.0, np.abs(wq).max()):
        raise WorkbenchError(f"Q must be positive semi-definite, its eigenvalues are {format_reals(wq)}")
    tol = 1e-9 * max(1.0, np.linalg.norm(lin.A, 2))
    undet = [m for m in pbh_modes(lin.A, lin.C) if m["eigenvalue"][0] >= -tol]
    if undet:
        lam = ", ".join(format_pole(complex(*m["eigenvalue"])) for m in undet)
        raise WorkbenchError(
            f"(A, C) is not detectable: mode(s) {lam} with Re >= 0 are unobservable (PBH rank "
            f"{undet[0]['rank']} < {n2}) on the {lin.model} model with {lin.output} output"
        )
    Qh = _psd_sqrt(Q)
    unstab = [m for m in pbh_modes(lin.A, Qh, dual=True) if m["eigenvalue"][0] >= -tol]
    if unstab:
        lam = ", ".join(format_pole(complex(*m["eigenvalue"])) for m in unstab)
        raise WorkbenchError(
            f"(A, Q^1/2) is not stabilisable: mode(s) {lam} with Re >= 0 get no process noise "
            f"(PBH rank {unstab[0]['rank']} < {n2}): no stabilising Riccati solution"
        )
    try:
        L, P, E = control.lqe(lin.A, np.eye(n2), lin.C, Q, R)
    except Exception as exc:  # noqa: BLE001
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise WorkbenchError(f"lqe failed: {msg}") from None
    L, P = np.asarray(L), np.asarray(P)
    ric = lin.A @ P + P @ lin.A.T - P @ lin.C.T @ np.linalg.solve(R, lin.C @ P) + Q
    return L, {
        "how": "control.lqe(A, G = I, C, Q, R); L = P C^T R^-1 (4.17)",
        "Q": float_rows(Q),
        "R": float_rows(R),
        "riccati_P": float_rows(P),
        "riccati_residual": float(np.abs(ric).max()),
        "gain_residual": float(np.abs(L - P @ lin.C.T @ np.linalg.inv(R)).max()),
        "detectable": {"verdict": True, "unobservable_modes": pbh_modes(lin.A, lin.C)},
        "stabilisable_Q": {"verdict": True, "uncontrollable_modes": pbh_modes(lin.A, Qh, dual=True)},
    }


def hgo_design(lin, alpha, eps):
    """High-gain observer (4.41): ``L = [[alpha1/eps I], [alpha2/eps^2 I]]``, position output.

    Raises :class:`WorkbenchError` if ``eps <= 0``, the output is not the position, or
    ``s^2 + alpha1 s + alpha2`` is not Hurwitz (Routh: ``alpha1 > 0, alpha2 > 0``).
    """
    a = np.asarray(alpha, dtype=float).ravel()
    if a.size != 2 or not np.all(np.isfinite(a)):
        raise WorkbenchError(f"alpha must be two finite numbers alpha1,alpha2, got {alpha!r}")
    eps = float(eps)
    if not math.isfinite(eps) or eps <= 0:
        raise WorkbenchError(f"eps must be > 0, got {eps:g}")
    if lin.output != "position":
        raise WorkbenchError(f"the high-gain observer (4.41) measures the position only; got output {lin.output!r}")
    rh = routh_hurwitz(a)
    if not rh["hurwitz"]:
        raise WorkbenchError(
            f"alpha = [{a[0]:g}, {a[1]:g}] fails the Hurwitz condition: s^2 + {a[0]:g} s + {a[1]:g} has roots "
            f"{format_poles(np.array([complex(*r) for r in rh['roots']]))} (Routh first column {format_reals(rh['first_column'])}; "
            "need alpha1 > 0, alpha2 > 0)"
        )
    n = lin.n
    L = np.vstack([a[0] / eps * np.eye(n), a[1] / eps**2 * np.eye(n)])
    return L, {"how": "h1 = alpha1/eps, h2 = alpha2/eps^2 (4.41)", "alpha_hurwitz": rh,
               "h1": a[0] / eps, "h2": a[1] / eps**2,
               "scaled_poles": complex_list(np.array([complex(*r) for r in rh["roots"]]) / eps)}


def design_observer(robot, method, *, poles=None, Q=None, R=None, alpha=(2.0, 1.0), eps=0.01, u_max=0.0,
                    t_ref=0.0, output="position", model="linearised", eps_sweep=None):
    """Design observer gains and compute their evidence (:mod:`workbench.analysis.observer_design`).

    Parameters
    ----------
    robot : workbench.Robot or str
    method : {"place", "lqe", "hgo"}
    poles : sequence of complex
        ``place``: the error-dynamics poles (``2n``; or 2 per joint on the chain model).
    Q, R : float, sequence or matrix
        ``lqe``: process / measurement noise intensities (scalar -> times I, list -> diagonal).
    alpha, eps, u_max :
        ``hgo``: (4.41); ``u_max`` is stored in the ``observer_hgo`` layout for the closed loop.
    t_ref, output, model :
        :func:`linearise`.
    eps_sweep : sequence of float, optional
        ``hgo``: the ``eps`` values of the H-infinity-versus-eps table (default 6 values in
        ``[1e-3, 1e-1]``).

    Returns
    -------
    ObserverDesign
    """
    from ..model.robots import load_robot

    if isinstance(robot, (str, Path)):
        robot = load_robot(robot)
    if method not in METHODS:
        raise WorkbenchError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    lin = linearise(robot, t_ref, output, model)
    settings = {"t_ref": float(t_ref), "output": output, "model": model}
    if method == "place":
        if poles is None:
            raise WorkbenchError("method place needs --poles")
        L, extra = place_design(lin, poles)
        d = ObserverDesign("place", lin, L, settings=settings)
    elif method == "lqe":
        if Q is None or R is None:
            raise WorkbenchError("method lqe needs --Q and --R")
        L, extra = lqe_design(lin, Q, R)
        d = ObserverDesign("lqe", lin, L, settings=settings)
    else:
        um = float(u_max)
        if not math.isfinite(um):
            raise WorkbenchError(f"u_max must be finite, got {u_max!r}")
        L, extra = hgo_design(lin, alpha, eps)
        a = np.asarray(alpha, dtype=float).ravel()
        d = ObserverDesign("hgo", lin, L, observer="hgo", p=[float(a[0]), float(a[1]), float(eps), um],
                           layout_note="observer_hgo, p = [alpha1, alpha2, eps, u_max]", settings=settings)
        settings.update({"alpha": float_list(a), "eps": float(eps), "u_max": um})
    d.report["design"] = extra
    _map_layout(d)
    d.report.update(_analyse(robot, d))
    if method == "hgo":
        d.report["hinf_versus_eps"] = hinf_versus_eps(robot, np.asarray(alpha, dtype=float), eps_sweep, lin=lin)
    return d


def analyse_gains(robot, observer, p, *, t_ref=0.0, t_gain=None, model="linearised"):
    """Evidence (poles, Hurwitz, Lyapunov, H-infinity) for given gains of a chapter-5 observer.

    ``observer="chgo"``: ``p = [L1, L2, L3, L4]`` of (5.28)-(5.29), full output (the printed
    observer uses ``x2``); ``"tvhgo"``: ``p = [lambda, lambda_max, varsigma, L3]`` with the gains of
    (5.40) frozen at ``t_gain`` (default ``t_ref``); ``"hgo"``: ``p = [alpha1, alpha2, eps, u_max]``,
    position output. Returns an :class:`ObserverDesign` with ``method = "given"``.
    """
    from ..model.robots import load_robot

    if isinstance(robot, (str, Path)):
        robot = load_robot(robot)
    p = [float(v) for v in np.asarray(p, dtype=float).ravel()]
    if len(p) != 4 or not all(math.isfinite(v) for v in p):
        raise WorkbenchError(f"gains p must be 4 finite numbers, got {p}")
    n = robot.nv
    I = np.eye(n)
    if observer == "hgo":
        lin = linearise(robot, t_ref, "position", model)
        L, extra = hgo_design(lin, p[:2], p[2])
        obs, pp = "hgo", p
    elif observer in ("chgo", "tvhgo"):
        lin = linearise(robot, t_ref, "full", model)
        if observer == "chgo":
            L1, L2, L3, L4 = p
            extra = {"how": "given L1..L4 of (5.28)-(5.29)"}
        else:
            lam, lmax, vs, L3 = p
            tg = float(t_ref if t_gain is None else t_gain)
            l1 = lmax * (1 - math.exp(-vs * tg))  # (5.40)
            L1, L2, L4 = 1 + lam / 2, 1 + l1, 1 + l1**4
            extra = {"how": f"(5.40) gains frozen at t = {tg:g}: lambda1 = {l1:.6g}", "lambda1": l1}
        L = np.block([[L1 * I, L2 * I], [L3 * I, L4 * I]])
        obs, pp = "chgo", [L1, L2, L3, L4]
    else:
        raise WorkbenchError(f"unknown observer {observer!r}; known: chgo, tvhgo, hgo")
    d = ObserverDesign("given", lin, L, observer=obs, p=[float(v) for v in pp],
                       layout_note=f"given gains of observer_{observer}",
                       settings={"t_ref": float(t_ref), "output": lin.output, "model": model, "observer": observer, "p": p})
    d.report["design"] = extra
    d.report.update(_analyse(robot, d))
    return d
