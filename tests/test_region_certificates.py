"""Certificates of claims over an identified region replay from their own data (issue 30), and a
tampered certificate (the region's centre, covariance, level or radius, the bound, the multipliers)
fails its replay: the exact maximum of a claim affine in beta (``region-support``, its reduced
claims by the centred branch-and-bound or the engine's routes), the S-procedure
(``region-s-procedure``) and the bounding box with the ellipsoid a constraint (``region-box``).
Then a Lyapunov decrease of PD + gravity compensation over a box of q and of |qd| with the model
error the region allows: proven, and a bound just above the attained decrease rate fails with a
counterexample inside the region.

The identification: the double pendulum, its truth changed by a seeded factor (SEED) with a 0.2 kg
payload and drive terms, run on MuJoCo (about 6 s), as in tests/test_robust_region.py."""
from __future__ import annotations

import copy
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pytest
from scipy.optimize import minimize

import workbench as wb
from workbench.claims import Definiteness, Domain, Inequality, verify_certificate
from workbench.claims import ellipsoid as ell
from workbench.ident import synthetic
from workbench.ident.estimate import Region

SEED = 0
DRIVE = {"armature": 0.01, "damping": 0.05, "frictionloss": 0.05}


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("region_certs")
    r = wb.load_robot("double_pendulum")
    true = wb.load_robot(synthetic.perturbed_urdf(r, tmp / "true.urdf", seed=SEED, payload=0.2))
    log = synthetic.mujoco_log(r, true, wb.ident.random_excitation(r, seed=SEED), DRIVE, seed=SEED + 1)
    return SimpleNamespace(robot=r, region=wb.identify(r, log).region(0.95))


def _moved(region, centre=None, covariance=None, level=None):
    return Region(region.centre if centre is None else centre, region.covariance if covariance is None else covariance,
                  region.level if level is None else level, region.names, region.robot, region.columns, region.base,
                  region.standard)


def _with_region(cert, region):
    """``cert`` with its region record replaced by ``region``'s (a consistent forgery: only a recomputation catches it)."""
    c = copy.deepcopy(cert)
    c["data"]["region"] = ell.record(region, ell.radius2_upper(region.level, len(region.centre)))
    return c


def _gravity_claim(region, bound, q0=(0.3, -0.7)):
    d = Domain("fixed configuration")
    b = d.region("beta", region)
    g = region.dynamics().g(ca.DM(list(q0)), b)[1]
    return Inequality("g2", "g_2 <= bound", g, bound, d), g, b


def _exact_gravity_max(region, q0=(0.3, -0.7)):
    _, g, b = _gravity_claim(region, 0.0, q0)
    c = np.asarray(ca.Function("c", [b], [ca.jacobian(g, b)])(region.centre)).ravel()
    g0 = float(ca.Function("g", [b], [g])(region.centre))
    return region.support(c) + g0 - c @ region.centre, c


def test_ellipsoid_checks_are_not_vacuous(case):
    reg = case.region
    p, r2 = len(reg.centre), ell.radius2_upper(reg.level, len(reg.centre))
    assert ell.radius_covers(reg.level, p, r2) and not ell.radius_covers(reg.level, p, 0.999 * r2), (SEED, r2)
    L = reg.factor()
    e = ell.whitening(reg.covariance, L)
    assert ell.whitening_covers(reg.covariance, L, e) and not ell.whitening_covers(reg.covariance, 0.99 * L, e), (SEED, e)
    lo, hi = ell.covering_box(reg.centre, reg.covariance, r2)
    assert ell.box_covers(reg.centre, reg.covariance, r2, lo, hi), SEED
    assert not ell.box_covers(reg.centre, reg.covariance, r2, reg.centre + 0.999 * (lo - reg.centre), hi), SEED


def test_support_certificate_replays_and_tampering_fails(case):
    reg = case.region
    exact, c = _exact_gravity_max(reg)
    claim, _, _ = _gravity_claim(reg, exact + 1e-6 * abs(exact))
    v = claim.evaluate()
    assert v.verdict == "holds" and v.proven and v.certificate["method"] == "region-support", (SEED, v.label)
    cert = v.certificate
    assert verify_certificate(claim, cert), SEED
    # the record itself changed: not the claim's region
    for key, change in (("centre", lambda x: (np.asarray(x) + 1e-9).tolist()), ("covariance", lambda x: (4 * np.asarray(x)).tolist()),
                        ("level", lambda x: 0.99), ("radius2", lambda x: 0.9 * x)):
        bad = copy.deepcopy(cert)
        bad["data"]["region"][key] = change(bad["data"]["region"][key])
        assert not verify_certificate(claim, bad), (SEED, key)
    # the multipliers (whitening) changed
    bad = copy.deepcopy(cert)
    w = bad["data"]["reduced"][0]["whitening"]
    w["L"] = (0.9 * np.asarray(w["L"])).tolist()
    assert not verify_certificate(claim, bad), SEED
    bad = copy.deepcopy(cert)
    bad["data"]["reduced"][0]["whitening"]["e"] = -1.0
    assert not verify_certificate(claim, bad), SEED
    # the bound changed: the same certificate for a bound below the exact maximum
    below, _, _ = _gravity_claim(reg, exact - 1e-6 * abs(exact))
    assert not verify_certificate(below, cert), SEED
    # consistent forgeries: the claim and the record over a moved region; the recomputed bound fails
    q = float(c @ reg.covariance @ c)
    forged = (_moved(reg, centre=reg.centre + reg.covariance @ c * (1e-4 * abs(exact) / q)),
              _moved(reg, covariance=1.1 * reg.covariance), _moved(reg, level=0.99))
    for r2 in forged:
        other, _, _ = _gravity_claim(r2, exact + 1e-6 * abs(exact))
        assert not verify_certificate(other, _with_region(cert, r2)), (SEED, r2)
    # a level forged without its radius: the radius no longer covers the level
    other, _, _ = _gravity_claim(forged[2], exact + 1e-6 * abs(exact))
    bad = _with_region(cert, forged[2])
    bad["data"]["region"]["radius2"] = cert["data"]["region"]["radius2"]
    assert not verify_certificate(other, bad), SEED


def test_definiteness_certificate_replays(case):
    reg = case.region

    def claim(region):
        d = Domain("q box")
        q = d.var("q", 2, -np.pi, np.pi)
        b = d.region("beta", region)
        return Definiteness("M/pd", "M(q; beta) > 0", region.dynamics().M(q, b), "pd", d)

    cl = claim(reg)
    v = cl.evaluate()
    assert v.verdict == "holds" and v.proven and v.certificate["method"] == "region-support", (SEED, v.label)
    assert verify_certificate(cl, v.certificate), SEED
    bad = copy.deepcopy(v.certificate)
    bad["data"]["reduced"] = bad["data"]["reduced"][:1]  # a face left out
    assert not verify_certificate(cl, bad), SEED
    bad = copy.deepcopy(v.certificate)
    bad["data"]["region"]["centre"][0] += 1e-6
    assert not verify_certificate(cl, bad), SEED


def test_s_procedure_certificate_replays_and_tampering_fails(case):
    reg = case.region
    W = np.diag(1.0 / np.diag(reg.covariance))
    exact = reg.radius2 * np.linalg.eigvalsh(reg.factor() @ W @ reg.factor())[-1]

    def claim(region, f):
        d = Domain("region")
        b = d.region("beta", region)
        dl = b - reg.centre
        return Inequality(f"quad/{f}", "weighted distance <= bound", ca.mtimes(dl.T, ca.mtimes(ca.DM(W), dl)), f * exact, d)

    cl = claim(reg, 1.01)
    v = cl.evaluate()
    assert v.proven and v.certificate["method"] == "region-s-procedure", (SEED, v.label)
    cert = v.certificate
    assert verify_certificate(cl, cert), SEED
    for lam in (0.0, -1.0, 3 * cert["data"]["lambda"]):
        bad = copy.deepcopy(cert)
        bad["data"]["lambda"] = lam
        assert not verify_certificate(cl, bad), (SEED, lam)
    assert not verify_certificate(claim(reg, 0.99), cert), SEED
    big = _moved(reg, covariance=1.05 * reg.covariance)
    assert not verify_certificate(claim(big, 1.01), _with_region(cert, big)), SEED
    bad = copy.deepcopy(cert)
    bad["data"]["region"]["level"] = 0.9
    assert not verify_certificate(cl, bad), SEED


def test_box_route_certificate_replays_and_tampering_fails(case):
    """A claim not affine nor quadratic in beta runs over the bounding box with the ellipsoid as a
    constraint: max ((beta_1 - c_1) / s_1)^4 over the ellipsoid is chi2^2 (s_1^2 = Sigma_11)."""
    reg = case.region
    s0 = np.sqrt(reg.covariance[0, 0])

    def claim(f):
        d = Domain("region")
        b = d.region("beta", reg)
        return Inequality("quartic", "((beta_1 - c_1) / s_1)^4 <= bound", ((b[0] - reg.centre[0]) / s0) ** 4,
                          f * reg.radius2 ** 2, d)

    cl = claim(1.01)
    v = cl.evaluate()
    assert v.verdict == "holds" and v.proven and v.certificate["method"] == "region-box", (SEED, v.label, v.evidence)
    cert = v.certificate
    assert verify_certificate(cl, cert), SEED
    for key, change in (("hi", lambda x: 0.5 * x), ("P", lambda x: (2 * np.asarray(x)).tolist())):
        bad = copy.deepcopy(cert)
        bad["data"]["constraint"][key] = change(bad["data"]["constraint"][key])
        assert not verify_certificate(cl, bad), (SEED, key)
    bad = copy.deepcopy(cert)
    bad["data"]["box"]["lo"][0] += 1e-3 * s0
    assert not verify_certificate(cl, bad), SEED
    bad = copy.deepcopy(cert)
    bad["data"]["region"]["covariance"][0][0] *= 1.01
    assert not verify_certificate(cl, bad), SEED
    assert not verify_certificate(claim(0.99), cert), SEED
    # 1 % below the maximum: a counterexample on the ellipsoid (found in whitened coordinates), inside it
    w = claim(0.99).evaluate()
    assert w.verdict == "fails", (SEED, w.label)
    ce = w.counterexample
    assert reg.contains(ce["point"]["beta"]) and ce["lhs"] > 0.99 * reg.radius2 ** 2, (SEED, ce["lhs"], reg.radius2)


# --- a Lyapunov decrease over a box of q and qd -------------------------------------------------
QR, KD, W, RHO = np.array([0.5, -0.3]), 4.0, 0.2, (0.1, 0.5)


def _lyapunov(case, c):
    """PD + gravity compensation (Kp e, Kd qd, the nominal g0) on the region's robots: with
    V = qd^T M qd / 2 + e^T Kp e / 2, Vdot = -qd^T Kd qd + qd^T (g0(q) - g(q; beta)) (skew symmetry,
    friction dropped: it only adds -qd^T F qd). Claimed: Vdot <= -c |qd|^2 for q in a box around q_r,
    qd = rho (cos phi, sin phi) with |qd| = rho in RHO, every beta of the region."""
    reg, sym = case.region, case.robot.symbolic()
    d = Domain("q in q_r -+ 0.2, |qd| in [0.1, 0.5]")
    q = d.var("q", 2, QR - W, QR + W)
    rho = d.var("rho", 1, *RHO)
    phi = d.var("phi", 1, -np.pi, np.pi)
    b = d.region("beta", reg)
    qd = rho * ca.vertcat(ca.cos(phi), ca.sin(phi))
    Vdot = -KD * ca.sumsqr(qd) + ca.dot(qd, sym.g(q) - reg.dynamics().g(q, b))
    return Inequality(f"lyap/{c:.6g}", "Vdot <= -c |qd|^2", Vdot, -c * ca.sumsqr(qd), d, budget=5.0), (q, phi, b, Vdot, rho)


def _attained_rate(case):
    """The decrease rate c a robot of the region attains: Kd - max_{q, phi} S(q, phi) / rho_min, S the exact
    maximum over the ellipsoid of u^T (g0 - g) (Region.support), maximised from seeded samples."""
    reg = case.region
    _, (q, phi, b, Vdot, rho) = _lyapunov(case, 0.0)
    lin = ca.substitute(Vdot, rho, 1.0) + KD
    f = ca.Function("f", [q, phi, b], [lin, ca.jacobian(lin, b)])

    def S(z):
        a, c = f(z[:2], z[2], reg.centre)
        c = np.asarray(c).ravel()
        return float(a) - float(c @ reg.centre) + reg.support(c)

    rng = np.random.default_rng(SEED)
    Z = np.column_stack([rng.uniform(QR - W, QR + W, (300, 2)), rng.uniform(-np.pi, np.pi, 300)])
    res = minimize(lambda z: -S(z), max(Z, key=S), method="L-BFGS-B",
                   bounds=[(QR[0] - W, QR[0] + W), (QR[1] - W, QR[1] + W), (-np.pi, np.pi)])
    return KD + res.fun / RHO[0]


def test_lyapunov_decrease_over_a_box_of_q_and_qd(case):
    reg = case.region
    c_att = _attained_rate(case)
    assert 0 < c_att < KD, (SEED, c_att)
    cl, _ = _lyapunov(case, c_att - 0.05)
    v = cl.evaluate()
    assert v.verdict == "holds" and v.proven and v.method == "region+interval-centred", (SEED, c_att, v.label, v.evidence)
    cert = v.certificate
    assert verify_certificate(cl, cert), SEED
    sub = cert["data"]["reduced"][0]["certificate"]
    assert sub["method"] == "interval-centred" and sub["data"]["boxes"] > 1, (SEED, sub["data"]["boxes"])
    # tampered: the tree cut short, a proven leaf claimed for a split, a bound the tree does not cover
    import base64
    import zlib

    tree = zlib.decompress(base64.b64decode(sub["data"]["tree_zlib_b64"])).decode()
    for forged in (tree[:-1], "0" + tree[1:]):
        bad = copy.deepcopy(cert)
        bad["data"]["reduced"][0]["certificate"]["data"]["tree_zlib_b64"] = base64.b64encode(zlib.compress(forged.encode())).decode()
        assert not verify_certificate(cl, bad), SEED
    above, _ = _lyapunov(case, c_att + 1e-3)
    assert not verify_certificate(above, cert), SEED
    # the false variant: a rate 1e-3 above the attained one fails inside the region, confirmed in ball arithmetic
    w = above.evaluate()
    assert w.verdict == "fails", (SEED, c_att, w.label, w.evidence)
    ce = w.counterexample
    b = np.asarray(ce["point"]["beta"])
    assert reg.contains(b) and ce["mahalanobis2"] <= reg.radius2, (SEED, ce["mahalanobis2"])
    assert ce["lhs"] > ce["rhs"] and "high_precision" in ce and "consistent" in ce["robot"], (SEED, ce["lhs"], ce["rhs"])
    pt = ce["point"]
    assert np.all(np.abs(np.asarray(pt["q"]) - QR) <= W) and RHO[0] <= pt["rho"] <= RHO[1], (SEED, pt)


@pytest.fixture(scope="module")
def ur5_region(tmp_path_factory):
    """The UR5 identified from a MuJoCo log of a seeded truth (as bench/bench_robust.py, seed 0; about 20 s)."""
    ur5 = wb.load_robot("ur5")
    true = wb.load_robot(synthetic.perturbed_urdf(ur5, tmp_path_factory.mktemp("ur5") / "true.urdf", seed=SEED))
    D = synthetic.mujoco_log(ur5, true, wb.excitation(ur5, periods=2, seed=SEED), DRIVE, seed=SEED + 10)
    return ur5, wb.identify(ur5, D).region(0.95)


def test_ur5_lyapunov_decrease_over_a_box(ur5_region):
    """PD + gravity (Kd = 30) on the UR5's 52-parameter region: Vdot <= -c |qd|^2 over a box of (q2, q3) and
    |qd| in [0.5, 1.5] with joints 2 and 3 moving (the other joints held at q0): c = 5 proven (about 10,000
    boxes), c = 25 fails with a counterexample inside the region."""
    ur5, reg = ur5_region
    q0 = np.array([0.0, -1.2, 1.0, -1.4, -1.57, 0.0])

    def claim(c):
        d = Domain("UR5: (q2, q3) in q0 -+ 0.2, |qd| in [0.5, 1.5] along joints 2 and 3")
        q23 = d.var("q23", 2, q0[1:3] - 0.2, q0[1:3] + 0.2)
        rho, phi = d.var("rho", 1, 0.5, 1.5), d.var("phi", 1, -np.pi, np.pi)
        b = d.region("beta", reg)
        q = ca.vertcat(q0[0], q23, *q0[3:])
        qd = ca.vertcat(0, rho * ca.cos(phi), rho * ca.sin(phi), 0, 0, 0)
        Vdot = -30.0 * ca.sumsqr(qd) + ca.dot(qd, ur5.symbolic().g(q) - reg.dynamics().g(q, b))
        return Inequality(f"ur5/{c:g}", "Vdot <= -c |qd|^2", Vdot, -c * ca.sumsqr(qd), d, budget=30.0)

    cl = claim(5.0)
    v = cl.evaluate()
    assert v.verdict == "holds" and v.proven and v.method == "region+interval-centred", (SEED, v.label, v.evidence)
    assert verify_certificate(cl, v.certificate), SEED
    w = claim(25.0).evaluate()
    assert w.verdict == "fails" and reg.contains(w.counterexample["point"]["beta"]), (SEED, w.label)
    assert w.counterexample["lhs"] > w.counterexample["rhs"], (SEED, w.counterexample)


def test_tight_bound_over_a_box_of_q(case):
    """g_2(q; beta) over a box of q whose maximum (over the box and the region) is interior: the maximum
    attained (exact support per q, maximised from seeded samples) plus 1e-6 relative is proven by the
    centred branch-and-bound with a larger budget and replays; 1e-6 below fails inside the region."""
    reg = case.region
    lo, hi = np.array([-1.0, -1.5]), np.array([1.0, 1.5])

    def claim(bound, budget=40.0):
        d = Domain("q box")
        q = d.var("q", 2, lo, hi)
        b = d.region("beta", reg)
        return Inequality("g2/box", "g_2 <= bound", reg.dynamics().g(q, b)[1], bound, d, budget=budget), q, b

    _, q, b = claim(0.0)
    g = reg.dynamics().g(q, b)[1]
    f = ca.Function("f", [q, b], [g, ca.jacobian(g, b)])

    def S(z):
        a, c = f(z, reg.centre)
        c = np.asarray(c).ravel()
        return float(a) - float(c @ reg.centre) + reg.support(c)

    Z = np.random.default_rng(SEED + 1).uniform(lo, hi, (200, 2))
    res = minimize(lambda z: -S(z), max(Z, key=S), method="L-BFGS-B", bounds=list(zip(lo, hi)))
    top = -res.fun
    assert np.all(np.abs(res.x) < np.minimum(-lo, hi) - 0.05), (SEED, res.x)  # interior
    cl = claim(top + 1e-6 * abs(top))[0]
    v = cl.evaluate()
    assert v.verdict == "holds" and v.proven and v.method == "region+interval-centred", (SEED, top, v.label)
    assert verify_certificate(cl, v.certificate), SEED
    w = claim(top - 1e-6 * abs(top), budget=1.5)[0].evaluate()
    assert w.verdict == "fails" and reg.contains(w.counterexample["point"]["beta"]), (SEED, top, w.label)
