"""Strict claims at a zero margin (issue 18): never ``holds``.

A strict claim (``pd``/``nd``, ``<``/``>``, strict Lyapunov decrease) that is false only on
a set where its margin is exactly 0 must come out ``fails`` (an exact touching point, or a
proof that it fails everywhere) or ``inconclusive`` (the margin found and where), never
``holds``. Non-strict versions of the same claims keep holding, with their proofs.

Truth comes from the tests' own arithmetic: the matrices and inequalities are built here,
and every reported counterexample is re-evaluated with plain ``fractions.Fraction`` or numpy
at the reported point. Every claim's seed (``claim.seed``) and every test's own random draw
(``numpy.random.default_rng(SEED)``) are in the assertion messages.

Boundary convention (documented in :mod:`workbench.claims.strict`): boxes are closed, so a
strict claim whose two sides touch at a box bound fails there. A bound is a double: for
``cos x > 0`` on ``[0, fl(pi/2)]`` the touching point ``pi/2`` lies just outside the box, the
claim is true on it but only by ``cos(fl(pi/2)) ~ 6e-17``, below the tolerance:
``inconclusive``, with that margin at that bound.
"""
from fractions import Fraction

import casadi as ca
import numpy as np
import pytest

from workbench.claims import Cond, Condition, Definiteness, Domain, Inequality, LyapunovStep, verify_certificate

FAST = dict(samples=120, starts=3, budget=0.2)


def _msg(claim, v, extra=""):
    return f"claim {claim.id} seed {claim.seed}{extra}: {v.label} / {v.summary()}"


def _exact_point(ce, name):
    """The exact coordinates of ``name`` in a counterexample (Fractions)."""
    val = ce["exact"]["point"][name]
    return [Fraction(a) for a in val] if isinstance(val, list) else Fraction(val)


# --- matrices ---------------------------------------------------------------------------
L3 = (1.0, 0.75, 0.5)


def _planar_jacobian(q, l=L3):
    """2 x 3 Jacobian of the end point of a planar 3-joint arm (task: x, y)."""
    a = [q[0], q[0] + q[1], q[0] + q[1] + q[2]]
    J = ca.SX(2, 3)
    for j in range(3):
        J[0, j] = -sum(l[k] * ca.sin(a[k]) for k in range(j, 3))
        J[1, j] = sum(l[k] * ca.cos(a[k]) for k in range(j, 3))
    return J


def _planar_jacobian_np(q, l=L3):
    a = np.cumsum(q)
    return np.array([[-sum(l[k] * np.sin(a[k]) for k in range(j, 3)) for j in range(3)], [sum(l[k] * np.cos(a[k]) for k in range(j, 3)) for j in range(3)]])


def test_jtj_of_three_joint_planar_arm_is_not_pd_exact_point():
    """J^T J (3 x 3, rank <= 2) claimed pd on a box holding q = 0: an exact witness there."""
    d = Domain("q in [-1, 1]^3")
    q = d.var("q", 3, -1.0, 1.0)
    J = _planar_jacobian(q)
    c = Definiteness("strict/jtj-pd", "J^T J > 0 (3 joints, 2 task dimensions)", ca.mtimes(J.T, J), "pd", d, **FAST)
    v = c.evaluate()
    assert v.verdict == "fails", _msg(c, v)
    ce = v.counterexample
    assert ce["found_by"] == "exact" and "exact" in ce, _msg(c, v)
    # independent: at q = 0 every sin is 0 and every cos 1, so J is rational; u^T J^T J u = |J u|^2 exactly
    qe = _exact_point(ce, "q")
    assert qe == [0, 0, 0], _msg(c, v, f" (exact point {qe})")
    Je = [[Fraction(0)] * 3, [sum(Fraction(L3[k]) for k in range(j, 3)) for j in range(3)]]
    u = [Fraction(a) for a in ce["exact"]["point"]["u"]]
    Ju = [sum(Je[i][j] * u[j] for j in range(3)) for i in range(2)]
    assert any(a != 0 for a in u) and sum(a * a for a in Ju) == 0 == Fraction(ce["exact"]["uPu"]), _msg(c, v)


def test_jtj_without_rational_points_fails_by_the_determinant_proof():
    """The box misses every q with rational sines: det(J^T J) = 0 identically proves failure."""
    d = Domain("q in [0.3, 1.2]^3")
    q = d.var("q", 3, 0.3, 1.2)
    J = _planar_jacobian(q)
    P = ca.mtimes(J.T, J)
    c = Definiteness("strict/jtj-pd-det", "J^T J > 0 away from q = 0", P, "pd", d, **FAST)
    v = c.evaluate()
    assert v.verdict == "fails" and v.method == "polynomial-reduction", _msg(c, v)
    ce = v.counterexample
    assert "det" in ce["proof"]["statement"] and ce["proof"]["method"] == "polynomial-reduction", _msg(c, v)
    qp = np.array(ce["point"]["q"])
    assert np.all((qp >= 0.3) & (qp <= 1.2)), _msg(c, v)
    Jn = _planar_jacobian_np(qp)
    s = np.linalg.svd(Jn.T @ Jn, compute_uv=False)
    u = np.array(ce["point"]["u"])
    assert s[-1] <= 1e-12 * s[0] and abs(u @ Jn.T @ Jn @ u) <= 1e-12, _msg(c, v, f" singular values {s}")
    # without proof search: no exact point, no proof -> inconclusive with the margin and where
    c2 = Definiteness("strict/jtj-pd-det", "J^T J > 0 away from q = 0", P, "pd", d, prove=False, samples=120, starts=3)
    w = c2.evaluate()
    assert w.verdict == "inconclusive", _msg(c2, w)
    m = w.evidence["margin"]
    assert abs(m["relative"]) <= c2.tol and set(m["at"]) == {"q"} and m["tolerance"] == c2.tol, _msg(c2, w)
    Jm = _planar_jacobian_np(np.array(m["at"]["q"]))
    assert np.linalg.eigvalsh(Jm.T @ Jm)[0] <= 1e-12, _msg(c2, w)


def test_jtj_non_strict_holds_with_proof_where_constant():
    """The non-strict (psd) claim of the same singular matrix holds, proven (exact LDL^T), at a fixed pose."""
    qv = np.array([0.4, -0.7, 1.1])
    Jn = _planar_jacobian_np(qv)
    P = Jn.T @ Jn
    P = 0.5 * (P + P.T)
    assert np.linalg.eigvalsh(P)[0] <= 1e-12
    c = Definiteness("strict/jtj-psd-const", "J^T J >= 0 at one pose", ca.DM(P), "psd")
    v = c.evaluate()
    # the double matrix is psd up to rounding: exact LDL^T decides it either way, never "holds (unrefuted)"
    assert v.verdict in ("holds", "fails") and (v.proven or v.counterexample["found_by"] == "ldl-exact"), _msg(c, v)
    cp = Definiteness("strict/jtj-pd-const", "J^T J > 0 at one pose", ca.DM(P), "pd")
    w = cp.evaluate()
    assert w.verdict == "fails" and w.counterexample["found_by"] == "ldl-exact", _msg(cp, w)


def _two_link(qlo, qhi):
    """Mdot - 2 C of a planar two-link arm (hand-built), on q in [qlo, qhi]^2, qd in [-1, 1]^2."""
    d = Domain(f"q in [{qlo}, {qhi}]^2, qd in [-1, 1]^2")
    q, qd = d.var("q", 2, qlo, qhi), d.var("qd", 2, -1.0, 1.0)
    a, b, cc = 3.0, 0.7, 0.9
    M = ca.blockcat([[a + 2 * b * ca.cos(q[1]), cc + b * ca.cos(q[1])], [cc + b * ca.cos(q[1]), cc]])
    h = -b * ca.sin(q[1])
    C = ca.blockcat([[h * qd[1], h * (qd[0] + qd[1])], [-h * qd[0], 0]])
    Mdot = ca.reshape(ca.mtimes(ca.jacobian(ca.vec(M), q), qd), 2, 2)
    return d, Mdot - 2 * C, b


@pytest.mark.parametrize("qlo,qhi", [(-np.pi, np.pi), (0.5, 2.0)])
def test_mdot_minus_2c_is_not_negative_definite(qlo, qhi):
    d, S, b = _two_link(qlo, qhi)
    c = Definiteness("strict/mdot-2c-nd", "Mdot - 2C < 0 (skew-symmetric)", S, "nd", d, **FAST)
    v = c.evaluate()
    assert v.verdict == "fails", _msg(c, v)
    p = v.counterexample["point"]
    q2, qd = p["q"][1], np.array(p["qd"])
    k = b * np.sin(q2) * (2 * qd[0] + qd[1])
    Sn = np.array([[0, k], [-k, 0]])  # closed form of Mdot - 2C
    u = np.array(p["u"])
    assert np.linalg.norm(u) > 0.5 and abs(u @ Sn @ u) <= 1e-12, _msg(c, v)


def test_hand_built_skew_fails_by_the_symmetric_part_proof_and_nsd_holds():
    """Symmetric part zero only through angle relations (diagonal sin 2q - 2 sin q cos q included)."""
    d = Domain("q in [0.5, 2], x in [1, 2]")
    q, x = d.var("q", 1, 0.5, 2.0), d.var("x", 1, 1.0, 2.0)
    r = ca.sin(2 * q) - 2 * ca.sin(q) * ca.cos(q)
    S = ca.blockcat([[x * r, x * ca.sin(q) ** 2], [x * (ca.cos(q) ** 2 - 1), r]])
    c = Definiteness("strict/skew-trig-nd", "S < 0", S, "nd", d, **FAST)
    v = c.evaluate()
    assert v.verdict == "fails" and v.method == "polynomial-reduction", _msg(c, v)
    assert "(P + P^T)/2 = 0 identically" in v.counterexample["proof"]["statement"], _msg(c, v)
    p = v.counterexample["point"]
    assert 0.5 <= p["q"] <= 2 and 1 <= p["x"] <= 2, _msg(c, v)
    # a plain skew matrix: nd fails, nsd holds with a proof that verifies
    d2 = Domain("x in [-1, 1], y in [-1, 1]")
    x2, y2 = d2.var("x", 1, -1, 1), d2.var("y", 1, -1, 1)
    K = ca.blockcat([[0, 1 + x2**2, y2], [-(1 + x2**2), 0, x2], [-y2, -x2, 0]])
    nd = Definiteness("strict/skew3-nd", "K < 0", K, "nd", d2, **FAST).evaluate()
    assert nd.verdict == "fails", nd.summary()
    K2 = ca.blockcat([[0, x2], [-x2, 0]])
    nd2 = Definiteness("strict/skew2-nd", "K2 < 0", K2, "nd", d2, **FAST).evaluate()
    assert nd2.verdict == "fails", nd2.summary()
    cn = Definiteness("strict/skew2-nsd", "K2 <= 0", K2, "nsd", d2)
    nsd = cn.evaluate()
    assert nsd.verdict == "holds" and nsd.proven and verify_certificate(cn, nsd.certificate), _msg(cn, nsd)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_random_rank_deficient_polynomial_matrix_is_not_pd(seed):
    """B(x, y) B(x, y)^T with B 3 x 2 (integer polynomial entries): rank <= 2 < 3 everywhere."""
    rng = np.random.default_rng(seed)
    C = rng.integers(-3, 4, size=(3, 2, 3))
    d = Domain("x, y in [-1, 1]")
    x, y = d.var("x", 1, -1, 1), d.var("y", 1, -1, 1)
    B = ca.SX(3, 2)
    for i in range(3):
        for j in range(2):
            B[i, j] = float(C[i, j, 0]) + float(C[i, j, 1]) * x + float(C[i, j, 2]) * x * y
    c = Definiteness(f"strict/bbt-{seed}", "B B^T > 0", ca.mtimes(B, B.T), "pd", d, **FAST)
    v = c.evaluate()
    assert v.verdict == "fails", _msg(c, v, f" (rng seed {seed})")
    ce = v.counterexample
    if ce.get("found_by") == "exact":
        xe, ye = _exact_point(ce, "x"), _exact_point(ce, "y")
        Be = [[int(C[i, j, 0]) + int(C[i, j, 1]) * xe + int(C[i, j, 2]) * xe * ye for j in range(2)] for i in range(3)]
        u = [Fraction(a) for a in ce["exact"]["point"]["u"]]
        Btu = [sum(Be[i][j] * u[i] for i in range(3)) for j in range(2)]
        assert any(a != 0 for a in u) and sum(a * a for a in Btu) == 0, _msg(c, v, f" (rng seed {seed})")
    else:
        p = ce["point"]
        Bn = C[:, :, 0] + C[:, :, 1] * p["x"] + C[:, :, 2] * p["x"] * p["y"]
        u = np.array(p["u"])
        assert abs(u @ Bn @ Bn.T @ u) <= 1e-12, _msg(c, v, f" (rng seed {seed})")
    # the non-strict claim of the same matrix never fails
    w = Definiteness(f"strict/bbt-{seed}-psd", "B B^T >= 0", ca.mtimes(B, B.T), "psd", d, **FAST).evaluate()
    assert w.verdict == "holds", f"rng seed {seed}: {w.label} / {w.summary()}"


def test_pd_with_small_positive_eigenvalue_still_holds():
    eps = 1e-6
    # constant: proven by the exact LDL^T
    c0 = Definiteness("strict/small-pd-const", "[[1, 1], [1, 1 + eps]] > 0", ca.DM([[1, 1], [1, 1 + eps]]), "pd")
    v0 = c0.evaluate()
    assert v0.verdict == "holds" and v0.proven and v0.certificate["method"] == "ldl-exact", _msg(c0, v0)
    # symbolic: det = eps, smallest eigenvalue ~ eps / (2 + x^2) > tolerance
    d = Domain("x in [-1, 1]")
    x = d.var("x", 1, -1, 1)
    P = ca.blockcat([[1, x], [x, x**2 + eps]])
    for prove in (True, False):
        c = Definiteness("strict/small-pd", "[[1, x], [x, x^2 + eps]] > 0", P, "pd", d, prove=prove, **{k: v for k, v in FAST.items()})
        v = c.evaluate()
        assert v.verdict == "holds" and "margin" not in v.evidence, _msg(c, v, f" prove={prove}")
        assert v.proven or 0 < v.evidence["min_eigenvalue"] <= 2 * eps, _msg(c, v, f" prove={prove}")
    # below the tolerance and not provable: never "fails" (the claim is true), never "holds"
    P12 = ca.blockcat([[1, x], [x, x**2 + 1e-13]])
    c = Definiteness("strict/tiny-pd", "[[1, x], [x, x^2 + 1e-13]] > 0", P12, "pd", d, **FAST)
    v = c.evaluate()
    assert v.verdict in ("inconclusive", "holds") and (v.verdict == "inconclusive" or v.proven), _msg(c, v)
    if v.verdict == "inconclusive":
        assert 0 < v.evidence["margin"]["relative"] <= c.tol and -1 <= v.evidence["margin"]["at"]["x"] <= 1, _msg(c, v)


# --- inequalities -----------------------------------------------------------------------
def test_touching_square_fails_at_the_exact_point_and_non_strict_holds():
    d = Domain("x in [-2, 3]")
    x = d.var("x", 1, -2.0, 3.0)
    c = Inequality("strict/square", "(x - 1)^2 > 0", 0, (x - 1) ** 2, d, strict=True)
    v = c.evaluate()
    assert v.verdict == "fails" and v.counterexample["found_by"] == "exact", _msg(c, v)
    xe = _exact_point(v.counterexample, "x")
    assert xe == 1 and (xe - 1) ** 2 == 0, _msg(c, v)
    cn = Inequality("strict/square-ns", "(x - 1)^2 >= 0", 0, (x - 1) ** 2, d)
    w = cn.evaluate()
    assert w.verdict == "holds" and w.proven and verify_certificate(cn, w.certificate), _msg(cn, w)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_touching_at_a_random_non_dyadic_point_is_found_exactly(seed):
    """(x - a)^2 + (y - b)^2 > 0 with a, b doubles of random k/7, k/9: touches at (fl(a), fl(b))."""
    rng = np.random.default_rng(seed)
    a, b = int(rng.integers(-6, 7)) / 7, int(rng.integers(-8, 9)) / 9
    d = Domain("x, y in [-1.5, 1.5]")
    x, y = d.var("x", 1, -1.5, 1.5), d.var("y", 1, -1.5, 1.5)
    c = Inequality(f"strict/touch-{seed}", "(x - a)^2 + (y - b)^2 > 0", 0, (x - a) ** 2 + (y - b) ** 2, d, strict=True)
    v = c.evaluate()
    assert v.verdict == "fails", _msg(c, v, f" (rng seed {seed}, a={a!r}, b={b!r})")
    ce = v.counterexample
    if ce.get("found_by") == "exact":
        xe, ye = _exact_point(ce, "x"), _exact_point(ce, "y")
        # the exact point is where the graph's double constants put the minimum
        assert (xe - Fraction(a)) ** 2 + (ye - Fraction(b)) ** 2 == 0, _msg(c, v, f" (rng seed {seed})")
    else:  # found by sampling / interval at a double point: re-evaluate
        assert (ce["point"]["x"] - a) ** 2 + (ce["point"]["y"] - b) ** 2 == 0, _msg(c, v, f" (rng seed {seed})")


def test_touching_at_algebraic_points():
    d = Domain("x in [0, 2]")
    x = d.var("x", 1, 0.0, 2.0)
    c = Inequality("strict/sqrt2", "(x^2 - 2)^2 > 0", 0, (x**2 - 2) ** 2, d, strict=True)
    v = c.evaluate()
    assert v.verdict == "fails" and v.counterexample["exact"]["point"]["x"] == "sqrt(2)", _msg(c, v)
    assert abs(v.counterexample["point"]["x"] - 2**0.5) <= 1e-15, _msg(c, v)
    c2 = Inequality("strict/pi-half", "cos(x)^2 > 0", 0, ca.cos(x) ** 2, d, strict=True)
    v2 = c2.evaluate()
    assert v2.verdict == "fails" and v2.counterexample["exact"]["point"]["x"] == "pi/2", _msg(c2, v2)


def test_strict_inequality_tight_only_at_the_boundary():
    """Closed boxes: touching at a bound fails there; a double bound just short of the touching
    point leaves a true claim at a margin below the tolerance: inconclusive, never holds."""
    d = Domain("x in [0, 1]")
    x = d.var("x", 1, 0.0, 1.0)
    c = Inequality("strict/bound", "x < 1 on [0, 1]", x, 1, d, strict=True)
    v = c.evaluate()
    assert v.verdict == "fails" and v.counterexample["point"]["x"] == 1.0, _msg(c, v)
    d2 = Domain("x in [-1, 1]")
    x2 = d2.var("x", 1, -1.0, 1.0)
    c2 = Inequality("strict/bound2", "1 - x^2 > 0 on [-1, 1]", 0, 1 - x2**2, d2, strict=True)
    v2 = c2.evaluate()
    assert v2.verdict == "fails" and abs(v2.counterexample["point"]["x"]) == 1.0, _msg(c2, v2)
    # the strict claim on a box that stops short of the touching points holds, proven
    d3 = Domain("x in [-0.5, 0.5]")
    x3 = d3.var("x", 1, -0.5, 0.5)
    c3 = Inequality("strict/inside", "1 - x^2 > 0 on [-0.5, 0.5]", 0, 1 - x3**2, d3, strict=True)
    v3 = c3.evaluate()
    assert v3.verdict == "holds" and v3.proven and verify_certificate(c3, v3.certificate), _msg(c3, v3)
    hi = np.pi / 2
    d4 = Domain("x in [0, fl(pi/2)]")
    x4 = d4.var("x", 1, 0.0, hi)
    c4 = Inequality("strict/cos-bound", "cos x > 0 on [0, fl(pi/2)]", 0, ca.cos(x4), d4, strict=True)
    v4 = c4.evaluate()
    assert v4.verdict == "inconclusive", _msg(c4, v4)
    m = v4.evidence["margin"]
    assert m["at"]["x"] == hi and m["value"] == np.cos(hi) and 0 < m["relative"] <= c4.tol, _msg(c4, v4)


def test_strict_lyapunov_decrease_with_zero_derivative_fails():
    """V = x^2 + y^2 along the rotation xdot = y, ydot = -x: Vdot = 0, claimed < 0."""
    for punctured in (False, True):
        d = Domain("x, y in [-1, 1]")
        x, y = d.var("x", 1, -1, 1), d.var("y", 1, -1, 1)
        if punctured:
            d.punctured(ca.vertcat(x, y))
        c = LyapunovStep("strict/rotation", "Vdot < 0", x**2 + y**2, [(x, y), (y, -x)], 0, "<", d, **FAST)
        v = c.evaluate()
        assert v.verdict == "fails", _msg(c, v, f" punctured={punctured}")
        p = v.counterexample["point"]
        assert (p["x"], p["y"]) != (0.0, 0.0) or not punctured, _msg(c, v)


def test_lhs_equal_rhs_identically_fails_everywhere():
    """sum sin(2 q_i) < sum 2 sin q_i cos q_i on a box without rational sines (5 variables: no
    algebraic-point search): lhs - rhs = 0 identically, a proof that it fails everywhere."""
    d = Domain("q in [0.5, 1]^5")
    q = d.var("q", 5, 0.5, 1.0)
    lhs = sum(ca.sin(2 * q[i]) * (i + 1) for i in range(5))
    rhs = sum(2 * ca.sin(q[i]) * ca.cos(q[i]) * (i + 1) for i in range(5))
    c = Inequality("strict/identity", "sum (i+1) sin 2q_i < sum 2 (i+1) sin q_i cos q_i", lhs, rhs, d, strict=True, **FAST)
    v = c.evaluate()
    assert v.verdict == "fails", _msg(c, v)
    ce = v.counterexample
    assert ce["found_by"] == "polynomial-reduction" and "identically" in ce["proof"]["statement"], _msg(c, v)
    qp = np.array(ce["point"]["q"])
    assert np.all((qp >= 0.5) & (qp <= 1)) and abs(ce["lhs"] - ce["rhs"]) <= 1e-14, _msg(c, v)
    # a one-variable identity: the same proof (or an exact touching point)
    d1 = Domain("q in [0.5, 1]")
    q1 = d1.var("q", 1, 0.5, 1.0)
    c1 = Inequality("strict/identity-1", "sin^2 q < 1 - cos^2 q", ca.sin(q1) ** 2, 1 - ca.cos(q1) ** 2, d1, strict=True, **FAST)
    v1 = c1.evaluate()
    assert v1.verdict == "fails" and v1.counterexample["found_by"] in ("exact", "polynomial-reduction"), _msg(c1, v1)


def test_condition_strict_item_carries_the_exact_point():
    d = Domain("k in [0, 1]")
    k = d.var("k", 1, 0.0, 1.0)
    c = Condition("strict/cond", "(k - 1/3)^2 > 0 and k + 1 > 0", [Cond("(k - 1/3)^2 > 0", (k - 1 / 3) ** 2, ">", 0.0), Cond("k + 1 > 0", k + 1, ">", 0.0)], d)
    v = c.evaluate()
    assert v.verdict == "fails", _msg(c, v)
    items = v.evidence["conditions"]
    assert items[0]["verdict"] == "fails" and items[1]["verdict"] == "holds", _msg(c, v)
    ke = Fraction(items[0]["counterexample"]["exact"]["point"]["k"])
    assert (ke - Fraction(1 / 3)) ** 2 == 0, _msg(c, v)


def test_constant_strict_comparison_decided_exactly():
    """No variables: 0.1 + 0.2 > 0.3 holds in doubles (fl(0.1) + fl(0.2) > fl(0.3)); x*x < 2 at x = 3/2 too."""
    c = Inequality("strict/const", "0.3 < 0.1 + 0.2", 0.3, ca.SX(0.1) + ca.SX(0.2), Domain(), strict=True)
    v = c.evaluate()
    assert v.verdict == "holds" and v.proven, _msg(c, v)
    assert Fraction(0.1) + Fraction(0.2) > Fraction(0.3)
    c2 = Inequality("strict/const-eq", "0.5 + 0.25 < 0.75", ca.SX(0.5) + ca.SX(0.25), 0.75, Domain(), strict=True)
    v2 = c2.evaluate()
    assert v2.verdict == "fails", _msg(c2, v2)
