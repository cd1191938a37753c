"""A held-out-style battery: claims of known truth, 0 wrong verdicts allowed.

Includes the three classes that broke the sampling engine: a bound violated only on a
thin ring (0.14 % of the box, zero gradient outside it), an exact identity with terms near
1e6 (thesis arm, symbolic parameters, large box corner), and the 8 x 8 Hilbert matrix.
Truth comes from closed forms (stated next to each case), not from the engine.
"""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

import workbench as wb
from workbench.claims import (
    Cond,
    Condition,
    Definiteness,
    Domain,
    Identity,
    Inequality,
    LyapunovLMI,
    LyapunovStep,
    verify_certificate,
)


def _ring():
    # violation w^2 - (|x| - 0.7)^2 > 0 only for | |x| - 0.7 | < w: area 4 pi 0.7 w = 0.14 % of [-1, 1]^2
    d = Domain("x in [-1, 1]^2")
    x = d.var("x", 2, -1, 1)
    w = 6.4e-4
    return Inequality("ring", "max(0, w^2 - (|x| - 0.7)^2) <= 0", ca.fmax(0, w**2 - (ca.sqrt(ca.sumsqr(x)) - 0.7) ** 2), 0, d), False


def _energy_big(prove=True):
    # kinetic energy of the thesis arm, entrywise expansion vs the URDF's M: an exact identity;
    # at the corner m = 1e3, l = 10, qd = 30 its terms are ~1e8 and cancel
    sym = wb.load_robot("thesis-arm").symbolic("point-masses")
    d = Domain("large parameters")
    q, qd = d.var("q", 2, -np.pi, np.pi), d.var("qd", 2, -30, 30)
    m1, m2 = d.var("m1", 1, 1, 1e3), d.var("m2", 1, 1, 1e3)
    l1, l2 = d.var("l1", 1, 0.1, 10), d.var("l2", 1, 0.1, 10)
    M = sym.M(q, m1, m2, l1, l2, 9.8)
    c2 = ca.cos(q[1])
    T = 0.5 * ((m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2)) * qd[0] ** 2 + 2 * m2 * l2 * (l2 + l1 * c2) * qd[0] * qd[1] + m2 * l2**2 * qd[1] ** 2)
    return Identity("energy-big", "1/2 qd^T M qd - T(closed form) == 0", 0.5 * ca.mtimes([qd.T, M, qd]) - T, 0, d, prove=prove), True


def _hilbert(n=8):
    H = np.array([[1.0 / (i + j + 1) for j in range(n)] for i in range(n)])
    return Definiteness(f"hilbert{n}", "Hilbert PD", ca.DM(H), "pd"), True


def _cases():
    out = [_ring(), _energy_big(), _energy_big(prove=False), _hilbert(8), _hilbert(12)]
    # identities
    d = Domain("q")
    q = d.var("q", 2, -np.pi, np.pi)
    out.append((Identity("trig-true", "", ca.sin(q[0] + q[1]), ca.sin(q[0]) * ca.cos(q[1]) + ca.cos(q[0]) * ca.sin(q[1]), d), True))
    out.append((Identity("trig-false", "", ca.cos(q[0] + q[1]), ca.cos(q[0]) * ca.cos(q[1]) + ca.sin(q[0]) * ca.sin(q[1]), d), False))
    out.append((Identity("tiny-false", "1e-6 off", ca.sin(q[0]) ** 2 + ca.cos(q[0]) ** 2, 1 + 1e-6, d), False))
    # inequalities
    d = Domain("x, y in [-2, 2]")
    x, y = d.var("x", 1, -2, 2), d.var("y", 1, -2, 2)
    out.append((Inequality("am-gm", "2xy <= x^2 + y^2", 2 * x * y, x**2 + y**2, d), True))
    out.append((Inequality("am-gm-false", "3xy <= x^2 + y^2", 3 * x * y, x**2 + y**2, d), False))
    out.append((Inequality("corner", "x + y <= 3.999", x + y, 3.999, d), False))  # violated only at the corner
    # violated only where |x| < 1e-6 and |y - 0.3| < 1e-3: at the kinks of |x| and of max(0, .)
    out.append((Inequality("kink", "1e-3 max(0, 1e-3 - |y - 0.3|) <= |x|", 1e-3 * ca.fmax(0, 1e-3 - ca.fabs(y - 0.3)), ca.fabs(x), d), False))
    out.append((Inequality("kink-true", "1e-3 max(0, 1e-3 - |y - 0.3|) <= |x| + 1e-6", 1e-3 * ca.fmax(0, 1e-3 - ca.fabs(y - 0.3)), ca.fabs(x) + 1.01e-6, d), True))
    out.append((Inequality("strict-false", "x^2 + y^2 > 0 on the box (fails at 0)", 0, x**2 + y**2, d, strict=True), False))
    # definiteness over a domain
    d = Domain("q, k")
    q, k = d.var("q", 1, -np.pi, np.pi), d.var("k", 1, 0.5, 2)
    M = ca.blockcat([[3 + 2 * ca.cos(q), 1 + ca.cos(q)], [1 + ca.cos(q), 1]])
    out.append((Definiteness("M-pd", "", k * M, "pd", d), True))
    # M(q) - c (1 - cos q) I: at q = pi, M = I, so PD iff 2 c < 1 there; c = 0.3 holds on the whole box
    out.append((Definiteness("M-shift-true", "", M - 0.3 * ca.DM.eye(2) * (1 - ca.cos(q)), "pd", d), True))
    out.append((Definiteness("M-shift-false", "", M - 0.9 * ca.DM.eye(2) * (1 - ca.cos(q)), "pd", d), False))
    # conditions and Lyapunov steps
    out.append((Condition("cond-true", "", [Cond("1 > 0", 1.0, ">", 0.0), Cond("10 >> 1", 10.0, ">>", 1.0)]), True))
    out.append((Condition("cond-false", "", [Cond("9.999 >> 1", 9.999, ">>", 1.0)]), False))
    d = Domain("x")
    xs = d.var("x", 2, -1, 1)
    A = np.array([[-1.0, 2.0], [0.0, -1.0]])
    V = ca.sumsqr(xs)
    out.append((LyapunovStep("lyap-eq", "", V, [(xs, ca.mtimes(A, xs))], 2 * ca.mtimes([xs.T, A, xs]), "==", d), True))
    out.append((LyapunovStep("lyap-false", "Vdot <= -|x|^2", V, [(xs, ca.mtimes(A, xs))], -ca.sumsqr(xs), "<=", d), False))
    out.append((LyapunovLMI("lmi-true", "", A), True))
    out.append((LyapunovLMI("lmi-false", "", np.array([[-1.0, 0.0], [0.0, 1e-3]])), False))
    return out


CASES = _cases()


@pytest.mark.parametrize("claim,truth", CASES, ids=[c.id for c, _ in CASES])
def test_battery(claim, truth):
    v = claim.evaluate()
    want = "holds" if truth else "fails"
    assert v.verdict == want, f"{claim.id}: {v.verdict} ({v.method}) {v.evidence} {v.counterexample} (seed {claim.seed})"
    if v.proven:
        assert verify_certificate(claim, v.certificate), claim.id
    if v.verdict == "fails":
        assert v.counterexample is not None


def test_big_identity_proven_and_rounding_is_not_a_failure():
    c, _ = _energy_big()
    v = c.evaluate()
    assert v.proven, v.evidence
    # without proof search: the double-precision residuals are rounding, confirmed by 200 bits
    u, _ = _energy_big(prove=False)
    for seed in range(3):
        u.seed = seed
        w = u.evaluate()
        assert w.verdict == "holds" and not w.proven, f"seed {seed}: {w.verdict} {w.counterexample}"


def test_hilbert_counterexample_never_positive():
    # a semidefinite claim on -H (false) must carry u with u^T (-H) u < 0 ... i.e. the witness is real
    H = np.array([[1.0 / (i + j + 1) for j in range(8)] for i in range(8)])
    v = Definiteness("minusH", "", ca.DM(-H), "psd").evaluate()
    assert v.verdict == "fails"
    u = np.asarray(v.counterexample["point"]["u"])
    assert u @ (-H) @ u < 0


def _domain_cases():
    out = []
    d = Domain("ball")
    x = d.var("x", 2, -2, 2)
    d.ball(x, 1.0)
    out.append((Inequality("ball-false", "x1 + x2 <= 1.4 on the unit ball (max sqrt 2)", x[0] + x[1], 1.4, d), False))
    d = Domain("annulus")
    x = d.var("x", 2, -1, 1)
    d.annulus(x, 0.5, 1.0)
    out.append((Inequality("annulus-false", "|x|^2 >= 0.3 on 0.5 <= |x| <= 1", 0.3, ca.sumsqr(x), d), False))
    d = Domain("sublevel")
    x = d.var("x", 2, -2, 2)
    d.sublevel(x[0] ** 2 + 4 * x[1] ** 2, 1.0)
    out.append((Inequality("sublevel-false", "x2^2 <= 0.2 on {V <= 1}", x[1] ** 2, 0.2, d), False))
    d = Domain("excluded")
    x = d.var("x", 2, -1, 1)
    d.exclude_ball(x, 0.1)
    out.append((Inequality("excluded-false", "|x|^2 >= 0.011 outside |x| < 0.1", 0.011, ca.sumsqr(x), d), False))
    d = Domain("punctured")
    x = d.var("x", 2, -1, 1)
    d.punctured(x)
    A = np.array([[-1.0, 3.0], [0.0, -1.0]])  # x^T A x = -x1^2 + 3 x1 x2 - x2^2 is indefinite
    out.append((LyapunovStep("punctured-false", "Vdot < 0 for x != 0", ca.sumsqr(x), [(x, ca.mtimes(A, x))], 0, "<", d), False))
    d = Domain("box")
    x = d.var("x", 2, -1, 1)
    out.append((LyapunovStep("box-strict-false", "Vdot < 0 on the box (fails at 0)", ca.sumsqr(x), [(x, -x)], 0, "<", d), False))
    return out


DCASES = _domain_cases()


@pytest.mark.parametrize("claim,truth", DCASES, ids=[c.id for c, _ in DCASES])
def test_domain_battery(claim, truth):
    v = claim.evaluate()
    assert v.verdict == ("holds" if truth else "fails"), f"{claim.id}: {v.verdict} {v.evidence} (seed {claim.seed})"
    if v.verdict == "fails":
        pt = v.counterexample["point"]
        xv = claim.domain.flat(pt)
        assert claim.domain.inside(xv[:, None])[0], f"{claim.id}: counterexample outside the domain"


@pytest.mark.parametrize(
    "name,expected",
    [
        ("claims_domains", {"dom/ball": True, "dom/annulus": True, "dom/sublevel": True, "dom/excluded": True, "dom/punctured": True, "dom/tolerance": True, "dom/tolerance-default": False}),
        ("claims_lmi", {"lmi/hgo": True, "lmi/hgo-decay": True}),
        ("claims_parametric", {"param/Q-nd": True, "param/det": True}),
    ],
)
def test_examples(name, expected):
    import json
    from pathlib import Path

    from click.testing import CliRunner

    from workbench.claims.run import check_command

    path = Path(__file__).resolve().parents[1] / "derivations" / "examples" / f"{name}.py"
    res = CliRunner().invoke(check_command, ["--source", str(path), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    got = {c["id"]: c for c in doc["claims"]}
    assert set(got) == set(expected)
    for cid, truth in expected.items():
        c = got[cid]
        assert c["verdict"] == ("holds" if truth else "fails"), (cid, c["verdict"], c["evidence"])
        if truth:
            assert c["proven"] and c["certificate"] is not None, cid
