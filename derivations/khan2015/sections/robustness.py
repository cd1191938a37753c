r"""Section "Robustness over an identified set": the thesis's model-error bounds computed over the
region an identification allows, and whether the robust controller's gains cover them.

Chapter 5 assumes (Properties 5.1-5.3) :math:`M = M_0 + M_\Delta`, :math:`\lVert M_\Delta\rVert
\le a_1`, :math:`\lVert \dot M_\Delta\rVert \le a_2`, :math:`h = h_0 + \Phi\Theta + h_\Delta`,
:math:`\lVert h_\Delta\rVert \le a_3`, and the robust term's gain :math:`\hat a` adapts towards
:math:`\alpha = \max(a_1, a_2, a_3)`. The thesis picks the truth (masses +20 %); here the truth
is *identified*:

1. a truth for the thesis arm (both masses +20 %, as in section 5.6, each a small solid sphere
   of radius :data:`SPHERE` so that MuJoCo accepts it, plus joint friction and armature) is run
   on MuJoCo along a seeded random excitation and identified (``wb.identify``);
2. over its 95 % region, the mismatch of the identified model (:meth:`Region.dynamics`, drive
   terms included) with the thesis's nominal ``M0, h0`` is bounded over the box :data:`BOX`
   (Frobenius norms, as the study's claims use them, ``controller.adaptive_terms``). Every
   mismatch is linear in the base parameters, so its maximum over the ellipsoid is exact for a
   fixed state and direction (:meth:`Region.support`); over the state and the direction it is
   sampled and refined (Nelder-Mead): a value a robot of the region attains, a lower bound of
   the supremum. Reading of :math:`h_\Delta`: :math:`\Theta = 0` (the adaptive term's share is
   counted as mismatch);
3. the spectral bound :math:`\lVert M_\Delta\rVert_2 \le a_1` is then *proven* over the whole
   ellipsoid and the configuration box (``a1 I -+ M_Delta`` positive definite,
   :mod:`workbench.claims.region`);
4. the closed loop of ``ch5-chgo-case1`` (no external force) runs with the identified robot as
   its plant (``uncertainty=region``): the robust gain :math:`\hat a` it reaches is compared with
   :math:`\alpha`.

About 9 s on the idle 2-core machine (25 s when it was loaded): identification 4 s, bounds and
proofs and the closed loop the rest. Not wired into the report yet: :func:`robustness_section` follows the report's section
protocol (``report_sections.SECTION_NAMES``/``ORDER``).
"""
from __future__ import annotations

import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import casadi as ca
import numpy as np

__all__ = ["SEED", "CHANGE", "SPHERE", "DRIVE", "THETA_THESIS", "BOX", "truth_urdf", "identified_region", "mismatch", "sup_norm",
           "spectral_claims", "robustness_numbers", "robustness_section"]

#: Seed of the truth's excitation, log and noise.
SEED = 0
#: Relative mass change of the truth (thesis section 5.6: 20 % of nominal).
CHANGE = 0.2
#: Radius (m) of the solid sphere each point mass becomes in the truth (MuJoCo needs inertia > 0).
SPHERE = 0.02
#: The truth's drive terms (MuJoCo dof_armature, dof_damping, dof_frictionloss).
DRIVE = {"armature": 0.005, "damping": 0.05, "frictionloss": 0.05}
#: The thesis's Theta (section 5.6: 20 % of the nominal masses 2 kg, 1 kg), the second reading of h_Delta.
THETA_THESIS = (0.4, 0.2)
#: The state box of the bounds: q, qd (rad, rad/s).
BOX = {"q": (-np.pi, np.pi), "qd": (-2.0, 2.0)}


def truth_urdf(robot, path, change=CHANGE, radius=SPHERE):
    """Write the truth's URDF: every mass times ``1 + change``, a solid sphere of ``radius`` (module docstring)."""
    from workbench.ident.consistent import set_inertial

    root = ET.parse(robot.urdf).getroot()
    for link in root.findall("link"):
        ine = link.find("inertial")
        if ine is None:
            continue
        m = float(ine.find("mass").get("value"))
        if m <= 0:
            continue
        c = np.array([float(v) for v in ine.find("origin").get("xyz").split()])
        M = m * (1 + change)
        set_inertial(link, M, c, 0.4 * M * radius ** 2 * np.eye(3))
    ET.indent(root)
    Path(path).write_text('<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n")
    return Path(path)


def identified_region(seed=SEED, level=0.95):
    """``(robot, truth, ident, region)``: the thesis arm identified from a MuJoCo log of its truth."""
    import workbench as wb
    from workbench.ident import synthetic

    robot = wb.load_robot("thesis-arm")
    folder = Path(tempfile.mkdtemp(prefix="khan2015-robust-"))
    truth = wb.load_robot(truth_urdf(robot, folder / "truth.urdf"), gravity=robot.gravity)
    ex = wb.ident.random_excitation(robot, seed=seed)
    log = synthetic.mujoco_log(robot, truth, ex, DRIVE, seed=seed + 1)
    ident = wb.identify(robot, log)
    return robot, truth, ident, ident.region(level)


def mismatch(region, robot):
    """``(q, qd, beta, {"MD", "MDdot", "hD"})``: the mismatch of the identified model with the nominal (SX)."""
    n = robot.nv
    q, qd, beta = ca.SX.sym("q", n), ca.SX.sym("qd", n), ca.SX.sym("beta", len(region.centre))
    dyn, sym = region.dynamics(), robot.symbolic()
    MD = dyn.M(q, beta) - sym.M(q)
    MDdot = sum(ca.jacobian(MD, q[k]) * qd[k] for k in range(n))
    MDdot = ca.reshape(MDdot, n, n) if MDdot.shape != MD.shape else MDdot
    hD = dyn.h(q, qd, beta) - sym.h(q, qd)
    from .. import controller as control

    Phi = control.phi_function(robot)(q, qd)
    hD_thesis = hD - ca.mtimes(Phi, ca.DM(THETA_THESIS))
    return q, qd, beta, {"MD": MD, "MDdot": MDdot, "hD": hD, "hD_thesis": hD_thesis}


def sup_norm(X, y, beta, region, lo, hi, seed=SEED, samples=400, refine=6):
    """The largest Frobenius norm of ``X(y; beta)`` found over the box ``[lo, hi]`` of ``y`` and the region.

    For a unit direction ``W``, :math:`\\max_\\beta \\langle W, X\\rangle` is exact
    (:meth:`Region.support`); the state and direction are sampled and the best refined.
    Returns ``(value, y, W, beta)`` with the ``beta`` that attains it."""
    from scipy.optimize import minimize

    x = ca.vec(ca.SX(X))
    f = ca.Function("X", [y, beta], [x, ca.jacobian(x, beta)])
    rng = np.random.default_rng(seed)
    ny, nx = y.numel(), x.numel()

    def value(z):
        yv, w = np.clip(z[:ny], lo, hi), z[ny:]
        nw = np.linalg.norm(w)
        if nw == 0:
            return 0.0, None
        w = w / nw
        x0, J = f(yv, region.centre)
        c = np.asarray(J).T @ w
        const = float(np.asarray(x0).ravel() @ w - c @ region.centre)
        return region.support(c) + const, c

    pts = [np.concatenate([lo + rng.random(ny) * (hi - lo), rng.standard_normal(nx)]) for _ in range(samples)]
    vals = [value(z)[0] for z in pts]
    best = sorted(range(samples), key=lambda i: -vals[i])[:refine]
    top, zbest = -np.inf, None
    for i in best:
        r = minimize(lambda z: -value(z)[0], pts[i], method="Nelder-Mead", options={"maxfev": 400, "xatol": 1e-6})
        if -r.fun > top:
            top, zbest = -float(r.fun), r.x
    v, c = value(zbest)
    from workbench.claims.region import region_point

    b = region_point(region, c)
    return float(v), np.clip(zbest[:ny], lo, hi), zbest[ny:] / np.linalg.norm(zbest[ny:]), b


def spectral_claims(region, robot, a1, budget=5.0):
    """Verdicts of ``a1 I - M_Delta`` and ``a1 I + M_Delta`` positive definite over the configuration box and the region."""
    from workbench.claims import Definiteness, Domain

    out = []
    for sign, label in ((1, "a1 I - M_Delta"), (-1, "a1 I + M_Delta")):
        d = Domain("thesis arm, identified region")
        q = d.var("q", robot.nv, *BOX["q"])
        beta = d.region("beta", region)
        MD = region.dynamics().M(q, beta) - robot.symbolic().M(q)
        P = a1 * ca.DM.eye(robot.nv) - sign * MD
        out.append((label, Definiteness(f"robust/{'+-'[sign < 0]}a1", f"{label} > 0", P, "pd", d, budget=budget).evaluate()))
    return out


def _r4(x):
    """``x`` to 4 significant digits (what the section prints)."""
    return float(f"{float(x):.4g}")


def robustness_numbers(seed=SEED, simulate=True):
    """Everything the section shows, as plain data (module docstring)."""
    t0 = time.perf_counter()
    robot, truth, ident, region = identified_region(seed)
    t_id = time.perf_counter() - t0
    q, qd, beta, X = mismatch(region, robot)
    n = robot.nv
    lo_q, hi_q = np.full(n, BOX["q"][0]), np.full(n, BOX["q"][1])
    lo_s, hi_s = np.concatenate([lo_q, np.full(n, BOX["qd"][0])]), np.concatenate([hi_q, np.full(n, BOX["qd"][1])])
    s = ca.vertcat(q, qd)
    bounds = {"a1": sup_norm(X["MD"], q, beta, region, lo_q, hi_q, seed),
              "a2": sup_norm(X["MDdot"], s, beta, region, lo_s, hi_s, seed + 1),
              "a3": sup_norm(X["hD"], s, beta, region, lo_s, hi_s, seed + 2),
              "a3 (Theta = thesis)": sup_norm(X["hD_thesis"], s, beta, region, lo_s, hi_s, seed + 3)}
    # the same at the identified centre (the fit itself) and at the truth's base parameters
    from workbench.ident import synthetic

    xt = synthetic.true_parameters(ident.columns, truth, {k: np.full(n, v) for k, v in DRIVE.items()})
    bt = ident.base.grouping @ xt
    a1 = bounds["a1"][0]
    claims = spectral_claims(region, robot, _r4(1.05 * a1))  # the bound as printed
    alpha = max(bounds[k][0] for k in ("a1", "a2", "a3"))
    alpha_thesis = max(bounds[k][0] for k in ("a1", "a2", "a3 (Theta = thesis)"))
    # Reported to 4 digits (the tables' digits): the identification behind them (filtering, least squares, an SDP
    # solved to its tolerance) moves in the 7th digit under another BLAS kernel. Where a maximum is attained is not
    # reported: the norms are flat in some coordinates (a1 does not depend on q1), so that place is not unique.
    out = {"identification_seconds": t_id, "base_parameters": len(region.centre), "level": region.level,
           "truth_inside": region.contains(bt), "truth_mahalanobis2": _r4(region.mahalanobis2(bt)),
           "radius2": _r4(region.radius2),
           "bounds": {k: {"value": _r4(v[0])} for k, v in bounds.items()},
           "alpha": _r4(alpha), "alpha_thesis_theta": _r4(alpha_thesis),
           "claims": [{"claim": lbl, "verdict": v.label, "method": v.method} for lbl, v in claims],
           "a1_claimed": _r4(1.05 * a1)}
    if simulate:
        import workbench as wb
        from workbench.sim.sweep_plan import as_design

        d = as_design("ch5-chgo-case1").with_changes(uncertainty=region)
        res = wb.simulate(d)
        ahat = np.asarray(res.x["ahat"]).ravel()
        out["ahat"] = {"initial": _r4(ahat[0]), "final": _r4(ahat[-1]), "horizon": d.horizon,
                       "max_abs_error": _r4(np.max(np.abs(np.asarray(res.x["e"]))))}
    out["wall_s"] = time.perf_counter() - t0
    return out


def robustness_section(quick=False):
    """The section (module docstring); ``quick`` skips the closed-loop run."""
    from workbench.report import Section, Table

    r = robustness_numbers(simulate=not quick)
    s = Section("robustness", "Robustness over an identified set",
                "The model-error constants the robust controller assumes (Properties 5.1-5.3), computed over the 95 % "
                "confidence region of an identification of the thesis arm (its truth: masses +20 %, as in section 5.6, "
                "with joint friction and armature, run on MuJoCo), and whether the controller's robust gain covers them.")
    rows = [[k, f"{v['value']:.4g}"] for k, v in r["bounds"].items()]
    s.blocks.append(Table("robust-bounds", ["constant", "largest found over the region"], rows,
                          "Frobenius norms of M_Delta, dM_Delta/dt and h_Delta (readings Theta = 0 and Theta = thesis) over q in [-pi, pi]^2, "
                          "qd in [-2, 2]^2: exact over the ellipsoid for each state and direction, sampled over those.",
                          "derivations/khan2015/sections/robustness.py"))
    s.blocks.append(Table("robust-claims", ["claim", "verdict", "method"],
                          [[c["claim"] + f" > 0 (a1 = {r['a1_claimed']:.4g})", c["verdict"], c["method"]] for c in r["claims"]],
                          "The spectral bound of M_Delta proven over the whole ellipsoid and configuration box.",
                          "workbench.claims.region"))
    cover = (f"alpha = max(a1, a2, a3) = {r['alpha']:.4g} over the region with Theta = 0, {r['alpha_thesis_theta']:.4g} with "
             f"the thesis's Theta; ahat(0) = 0.02 (thesis) covers neither")
    if "ahat" in r:
        a = r["ahat"]
        ok = [("covers" if a["final"] >= r[k] else "does not cover") for k in ("alpha", "alpha_thesis_theta")]
        cover += (f". In ch5-chgo-case1 with the identified robot as the plant, ahat reaches {a['final']:.4g} at "
                  f"t = {a['horizon']:g} s: it {ok[0]} the first and {ok[1]} the second (largest tracking error "
                  f"{a['max_abs_error']:.3g} rad; the proof of Theorem 5.1 lets ahat adapt and needs no ahat >= alpha at a finite time)")
    s.blocks.append(cover + f". The truth's base parameters are {'inside' if r['truth_inside'] else 'outside'} the region "
                    f"(squared Mahalanobis distance {r['truth_mahalanobis2']:.3g}, radius^2 {r['radius2']:.3g}).")
    s.data["robustness"] = r
    return s
