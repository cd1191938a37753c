"""Exact Hurwitz decisions (characteristic polynomial + Lienard-Chipart) against closed forms
and numpy eigenvalues; certificates replay; exact PSD vs PD on a singular matrix."""
import copy

import numpy as np
import pytest

from workbench.claims import Cond, Condition, Definiteness, Domain, verify_certificate
from workbench.claims.certify import ldl_exact
from workbench.claims.hurwitz import charpoly_exact, hurwitz_exact, verify_hurwitz


def companion(a, b, c):
    """Companion matrix of s^3 + a s^2 + b s + c."""
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-c, -b, -a]])


@pytest.mark.parametrize("abc,stable", [((2.0, 3.0, 1.0), True), ((1.0, 1.0, 2.0), False), ((1.0, 2.0, 2.0), False),
                                        ((3.0, 3.0, 1.0), True), ((1.0, -1.0, 0.5), False), ((2.0, 1.0, 0.0), False)])
def test_cubic_closed_form(abc, stable):
    """s^3 + a s^2 + b s + c is Hurwitz iff a, b, c > 0 and a b > c (a b = c: roots on the axis)."""
    a, b, c = abc
    assert (a > 0 and b > 0 and c > 0 and a * b > c) == stable
    ok, rec = hurwitz_exact(companion(a, b, c))
    assert ok == stable, rec
    assert [float(x) for x in charpoly_exact(companion(a, b, c))] == [c, b, a, 1.0]
    if ok:
        assert verify_hurwitz(companion(a, b, c), rec)
    else:
        assert "violated" in rec and not verify_hurwitz(companion(a, b, c), rec)


def test_random_matrices_against_numpy():
    seed = 20261218
    rng = np.random.default_rng(seed)
    checked = 0
    for k in range(60):
        n = int(rng.integers(1, 9))
        A = rng.normal(size=(n, n)) - rng.uniform(0, 2.5) * np.eye(n)
        m = float(np.max(np.linalg.eigvals(A).real))
        if abs(m) < 1e-6:
            continue
        ok, rec = hurwitz_exact(A)
        assert ok == (m < 0), f"seed {seed}, matrix {k}: max Re eig {m}, exact {ok}, {rec.get('violated')}"
        checked += 1
    assert checked > 50


def test_tampered_record_rejected():
    A = companion(2.0, 3.0, 1.0)
    ok, rec = hurwitz_exact(A)
    assert ok and verify_hurwitz(A, rec)
    t = copy.deepcopy(rec)
    t["charpoly_exact"][0] = "2"
    assert not verify_hurwitz(A, t)
    assert not verify_hurwitz(companion(1.0, 1.0, 2.0), rec), "the record of a stable matrix must not verify an unstable one"


def test_condition_routes_hurwitz_lists():
    mats = [companion(2.0, 3.0, 1.0), companion(3.0, 3.0, 1.0)]
    c = Condition("h/list", "both Hurwitz", [Cond("max Re eig < 0", 0.0, "<", 0.0, hurwitz=mats)], Domain("two matrices"))
    v = c.evaluate()
    assert v.verdict == "holds" and v.proven and v.certificate["data"]["methods"] == ["routh-hurwitz"]
    assert verify_certificate(c, v.certificate)
    bad = Condition("h/bad", "not Hurwitz", [Cond("max Re eig < 0", 0.0, "<", 0.0, hurwitz=mats + [companion(1.0, 2.0, 2.0)])], Domain("three"))
    v = bad.evaluate()
    assert v.verdict == "fails" and v.counterexample["exact"]["violated"].startswith(("a_", "Delta_"))
    assert not verify_certificate(bad, c.evaluate().certificate)


def test_psd_singular_vs_strict():
    P = np.array([[1.0, 1.0], [1.0, 1.0]])  # PSD, singular
    assert ldl_exact(P, "psd")[0] is True
    ok, info = ldl_exact(P, "pd")
    assert ok is False and float(eval(info["uPu"])) <= 0
    v = Definiteness("P/psd", "P psd", P, "psd").evaluate()
    assert v.verdict == "holds" and v.proven
    v = Definiteness("P/pd", "P pd", P, "pd").evaluate()
    assert v.verdict == "fails", "a strict claim never holds at a zero margin"


def test_slow_observer_fails_exactly_on_ur5():
    """The UR5 observer claim's matrices: a slow high-gain observer (eps = 5 s) fails with a
    violated Lienard-Chipart condition, the default one holds; both agree with numpy."""
    import importlib.util
    from pathlib import Path

    import workbench as wb
    from workbench.components import observers

    path = Path(__file__).resolve().parents[1] / "derivations" / "examples" / "claims_observers.py"
    spec = importlib.util.spec_from_file_location("wb_test_claims_observers", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    robot = wb.load_robot("ur5")
    for obs, stable in ((observers.high_gain(eps=5.0), False), (observers.high_gain(), True)):
        mats, _ = mod.linearised_error_matrices(robot, obs, samples=5, seed=3)
        assert (max(float(np.max(np.linalg.eigvals(A).real)) for A in mats) < 0) == stable
        c = Condition("obs", "Hurwitz", [Cond("max Re eig < 0", 0.0, "<", 0.0, hurwitz=mats)], Domain("5 points, seed 3"))
        v = c.evaluate()
        assert v.verdict == ("holds" if stable else "fails"), (stable, v.evidence)
        if stable:
            assert v.proven and verify_certificate(c, v.certificate)
        else:
            assert v.counterexample["exact"]["violated"]
