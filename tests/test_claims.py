"""Tests of the claims engine (workbench.claims), ``workbench check`` and the derivation files.

Truth comes from independent routes: closed forms evaluated with numpy at the reported
counterexample, numpy eigenvalues, finite differences along the flow. Seeds are fixed per
claim id (CRC32) and printed in failure messages.
"""
import json
import math
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
from click.testing import CliRunner

from workbench.claims.run import run_check
from workbench.claims import Cond, Condition, Definiteness, Domain, Identity, Inequality, LyapunovStep, derivative, load_claims, verify_certificate
from workbench.cli import cli

ROOT = Path(__file__).resolve().parents[1]
EX = ROOT / "derivations" / "examples"


def _claim(source, cid):
    (pair,) = run_check(source, [cid])
    return pair


# --- engine kinds on toy claims -------------------------------------------------------
def test_identity_exact_holds_symbolically():
    d = Domain()
    x, y = d.var("x", 1, -2, 2), d.var("y", 1, -2, 2)
    v = Identity("toy/trig", "cos(x + y) = cos x cos y - sin x sin y", ca.cos(x + y), ca.cos(x) * ca.cos(y) - ca.sin(x) * ca.sin(y), d).evaluate()
    assert v.verdict == "holds" and v.method == "symbolic", v


def test_identity_fails_with_reevaluated_counterexample():
    d = Domain()
    x, y = d.var("x", 1, -2, 2), d.var("y", 1, -2, 2)
    c = Identity("toy/square", "(x + y)^2 = x^2 + y^2", (x + y) ** 2, x**2 + y**2, d)
    v = c.evaluate()
    assert v.verdict == "fails", f"seed {c.seed}: {v}"
    p = v.counterexample["point"]
    # independent route: plain Python arithmetic at the reported point
    assert math.isclose(v.counterexample["lhs"], (p["x"] + p["y"]) ** 2, rel_tol=1e-12, abs_tol=1e-12)
    assert math.isclose(v.counterexample["rhs"], p["x"] ** 2 + p["y"] ** 2, rel_tol=1e-12)
    assert abs(2 * p["x"] * p["y"]) > 1e-6


def test_inequality_small_region_found_by_ipopt_not_by_sampling():
    def make(starts, prove=True):
        d = Domain()
        x, y = d.var("x", 1, -2, 2), d.var("y", 1, -2, 2)
        # violated only in a disc of radius 0.01 around (1.3, -0.7): area 2e-5 of the box
        return Inequality("toy/disc", "1e-4 - (x-1.3)^2 - (y+0.7)^2 <= 0", 1e-4 - (x - 1.3) ** 2 - (y + 0.7) ** 2, 0, d, samples=300, starts=starts, prove=prove)

    sampled = make(0, prove=False).evaluate()
    assert sampled.verdict == "holds" and not sampled.proven, f"sampling alone should miss the disc (seed {make(0).seed})"
    v = make(4, prove=False).evaluate()
    assert v.verdict == "fails", v
    # the interval branch-and-bound finds it without sampling or IPOPT
    w = make(0).evaluate()
    assert w.verdict == "fails" and w.method == "interval", w
    p = v.counterexample["point"]
    assert (p["x"] - 1.3) ** 2 + (p["y"] + 0.7) ** 2 < 1e-4
    assert v.counterexample["lhs"] > v.counterexample["rhs"]


def test_inequality_holds_with_evidence():
    d = Domain()
    a, b = d.var("a", 1, -3, 3), d.var("b", 1, -3, 3)
    c = Inequality("toy/amgm", "2 a b <= a^2 + b^2", 2 * a * b, a**2 + b**2, d)
    v = c.evaluate()
    assert v.verdict == "holds" and v.proven and v.certificate["method"] == "sos" and "domain" in v.evidence
    assert verify_certificate(c, v.certificate)
    u = Inequality("toy/amgm", "2 a b <= a^2 + b^2", 2 * a * b, a**2 + b**2, d, prove=False).evaluate()
    assert u.verdict == "holds" and not u.proven and u.certificate is None
    assert u.evidence["samples"] >= 300 and u.evidence["max_violation"] <= 1e-9 and "domain" in u.evidence


def test_inequality_undefined_is_inconclusive():
    d = Domain()
    x = d.var("x", 1, -1, 1)
    v = Inequality("toy/log", "log x <= 10", ca.log(x), 10, d).evaluate()
    assert v.verdict == "inconclusive", v


def test_definiteness_holds_and_fails():
    d = Domain()
    x = d.var("x", 1, -1, 1)
    ok = Definiteness("toy/pd", "[[2, x], [x, 2]] > 0", ca.blockcat([[2, x], [x, 2]]), "pd", d).evaluate()
    assert ok.verdict == "holds" and ok.proven and ok.certificate["method"] == "interval"
    ok = Definiteness("toy/pd", "[[2, x], [x, 2]] > 0", ca.blockcat([[2, x], [x, 2]]), "pd", d, prove=False).evaluate()
    assert ok.verdict == "holds" and not ok.proven and ok.evidence["min_eigenvalue"] == pytest.approx(1.0, abs=1e-6)
    bad = Definiteness("toy/indef", "[[1, 2x], [2x, 1]] > 0", ca.blockcat([[1, 2 * x], [2 * x, 1]]), "pd", d).evaluate()
    assert bad.verdict == "fails"
    p = bad.counterexample["point"]
    P = np.array([[1, 2 * p["x"]], [2 * p["x"], 1]])
    u = np.array(p["u"])
    assert u @ P @ u == pytest.approx(bad.counterexample["lhs"]) and bad.counterexample["lhs"] <= 0
    assert np.linalg.eigvalsh(P)[0] <= 1e-9


def test_condition_items():
    v = Condition("toy/gains", "L2 > 1, L3 > 1", [Cond("L2 > 1", 1.0, ">", 1.0), Cond("L3 > 1", 50.0, ">", 1.0), Cond("L4 >> 1", 5.0, ">>", 1.0)]).evaluate()
    assert v.verdict == "fails" and v.counterexample["condition"] == "L2 > 1"
    verdicts = [c["verdict"] for c in v.evidence["conditions"]]
    assert verdicts == ["fails", "holds", "fails"]


def test_lyapunov_derivative_matches_finite_differences():
    d = Domain()
    x, y = d.var("x", 1, -1, 1), d.var("y", 1, -1, 1)
    f = [(x, y), (y, -x - y)]
    V = x**2 + x * y + 2 * y**2
    Vd = ca.Function("Vd", [x, y], [derivative(V, f)])
    Vf = ca.Function("V", [x, y], [V])
    rng = np.random.default_rng(7)
    for _ in range(5):
        x0, y0 = rng.uniform(-1, 1, 2)
        h = 1e-6
        x1, y1 = x0 + h * y0, y0 + h * (-x0 - y0)
        fd = (float(Vf(x1, y1)) - float(Vf(x0, y0))) / h
        assert float(Vd(x0, y0)) == pytest.approx(fd, rel=1e-4, abs=1e-5), "seed 7"
    exact = lambda a, b: (2 * a + b) * b + (a + 4 * b) * (-a - b)  # noqa: E731  (chain rule by hand)
    ok = LyapunovStep("toy/V", "Vdot = -x^2 - 3 x y - 3 y^2", V, f, -x**2 - 3 * x * y - 3 * y**2, "==", d).evaluate()
    assert ok.verdict == "holds", ok
    bad = LyapunovStep("toy/V-wrong", "Vdot = -x^2 - 3 y^2", V, f, -x**2 - 3 * y**2, "==", d).evaluate()
    assert bad.verdict == "fails", bad
    p = bad.counterexample["point"]
    assert bad.counterexample["lhs"] == pytest.approx(exact(p["x"], p["y"]))


# --- user derivation files ------------------------------------------------------------
def test_pd_gravity_example_holds():
    pairs = run_check(str(EX / "pd_gravity.py"))
    got = {c.id: v.verdict for c, v in pairs}
    assert got == {"pd/Vdot": "holds", "pd/decrease": "holds", "pd/Kd": "holds"}, got


def test_wrong_bound_example_fails_with_counterexample():
    (c, v), = run_check(str(EX / "wrong_bound.py"))
    assert v.verdict == "fails"
    p = v.counterexample["point"]
    qd, e = np.array(p["qd"]), np.array(p["q_des"]) - np.array(p["q"])
    Kd = 5.0
    # pd/Vdot (exact) gives Vdot = -Kd |qd|^2; the wrong bound subtracts 0.1 |e|^2
    assert v.counterexample["lhs"] == pytest.approx(-Kd * qd @ qd, rel=1e-8, abs=1e-10)
    assert v.counterexample["rhs"] == pytest.approx(-Kd * qd @ qd - 0.1 * e @ e, rel=1e-8)
    assert v.counterexample["lhs"] > v.counterexample["rhs"]


# --- CLI contract -----------------------------------------------------------------------
def test_cli_json_shape_and_exit_codes():
    r = CliRunner()
    res = r.invoke(cli, ["check", "--source", str(EX / "wrong_bound.py"), "--json"])
    assert res.exit_code == 0, res.output
    doc = json.loads(res.output)
    (rec,) = doc["claims"]
    assert set(rec) == {"id", "statement", "kind", "reading", "verdict", "proven", "certificate", "method", "evidence", "counterexample"}
    assert set(rec["counterexample"]) >= {"point", "lhs", "rhs", "high_precision"} and "qd" in rec["counterexample"]["point"]
    assert rec["proven"] is False and rec["certificate"] is None
    assert set(doc["counts"]) >= {"proven", "unrefuted", "fails", "inconclusive"}
    res = r.invoke(cli, ["check", "--source", str(EX / "wrong_bound.py"), "--fail-on-fails"])
    assert res.exit_code == 1
    res = r.invoke(cli, ["check", "--source", str(EX / "pd_gravity.py"), "--fail-on-fails"])
    assert res.exit_code == 0 and "pd/Vdot" in res.output
    res = r.invoke(cli, ["check", "--source", str(EX / "pd_gravity.py"), "--json", "--only", "pd/Vdot"])
    (rec,) = json.loads(res.output)["claims"]
    assert rec["verdict"] == "holds" and rec["counterexample"] is None and rec["kind"] == "lyapunov"
    assert {"domain", "seed"} <= set(rec["evidence"])


def test_cli_unknown_id_and_source_are_errors():
    r = CliRunner()
    res = r.invoke(cli, ["check", "--only", "9.99"])
    assert res.exit_code == 2
    assert "unknown claim id" in res.output and "3.3" in res.output and "T5.2/conditions" in res.output
    res = r.invoke(cli, ["check", "--source", "no/such/file.py"])
    assert res.exit_code == 2 and "Traceback" not in res.output


def test_khan2015_ids():
    ids = [c.id for c in load_claims("khan2015")]
    for cid in ("3.3", "3.25", "5.17", "5.23-corrected", "T5.1", "T5.2", "T5.3", "T5.2/conditions", "5.38", "5.52"):
        assert cid in ids


# --- khan2015 verdicts --------------------------------------------------------------------
def test_33_fails_because_of_lbar_typo_and_corrected_holds():
    c, v = _claim("khan2015", "3.3")
    assert v.verdict == "fails", v
    p = v.counterexample["point"]
    q2, m1, m2, l1, l2 = p["q"][1], p["m1"], p["m2"], p["l1"], p["l2"]
    i, j = v.counterexample["entry"]
    true = np.array([[m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * np.cos(q2)), m2 * l2 * (l2 + l1 * np.cos(q2))], [0, m2 * l2**2]])
    true[1, 0] = true[0, 1]
    printed = true.copy()
    printed[0, 0] = m1 * l1**2 + m2 * (2 * l1**2 + 2 * l1 * l2 * np.cos(q2))
    assert v.counterexample["rhs"] == pytest.approx(true[i, j]) and v.counterexample["lhs"] == pytest.approx(printed[i, j])
    assert abs(l1 - l2) > 1e-6
    _, vc = _claim("khan2015", "3.3-corrected")
    assert vc.verdict == "holds" and vc.method == "symbolic"


def test_34_cos_typo():
    got = {c.id: v.verdict for c, v in run_check("khan2015", ["3.4,3.4-corrected,3.25,3.25-corrected"])}
    assert got == {"3.4": "fails", "3.4-corrected": "holds", "3.25": "fails", "3.25-corrected": "holds"}


def test_517_step_fails_and_corrected_quadratic_form():
    _, v = _claim("khan2015", "5.17/step")
    assert v.verdict == "fails"
    p = v.counterexample["point"]
    e, ed = np.array(p["e"]), np.array(p["edot"])
    K, Lam = 2 * np.eye(2), np.diag([5.0, 8.0])
    S = ed + Lam @ e
    assert v.counterexample["lhs"] == pytest.approx(2 * e @ K @ ed - S @ K @ S)
    assert v.counterexample["rhs"] == pytest.approx(-e @ K @ e - ed @ K @ ed)
    _, q = _claim("khan2015", "5.17-corrected/Q")
    Q = np.block([[-Lam @ K @ Lam, K - Lam @ K], [K - K @ Lam, -K]])
    assert q.verdict == "holds"
    assert q.evidence["eigenvalues"] == pytest.approx(sorted(np.linalg.eigvalsh(Q)))


def test_523_printed_fails_corrected_holds():
    got = {c.id: v for c, v in run_check("khan2015", ["5.23,5.23-corrected,5.22-corrected"])}
    assert got["5.23"].verdict == "fails"
    assert got["5.23-corrected"].verdict == "holds", got["5.23-corrected"].evidence
    assert got["5.22-corrected"].verdict == "holds"


def test_theorem52_conditions_and_observer_claims():
    got = {c.id: v for c, v in run_check("khan2015", ["T5.2/conditions,T5.2/linearised,5.39/defined,5.28-5.29/signals"])}
    items = {i["condition"]: i for i in got["T5.2/conditions"].evidence["conditions"]}
    assert items["L2 > 1"]["verdict"] == "fails" and items["L3 > 1"]["verdict"] == "holds"
    assert items["L4 >> lambda1^4"]["lhs"] == pytest.approx(1 + 100.0**4)
    lin = got["T5.2/linearised"]
    assert lin.verdict == "holds"
    A = np.block([[-51 * np.eye(2), 0 * np.eye(2)], [-50 * np.eye(2), -(1 + 1e8) * np.eye(2)]])
    poles = lin.evidence["computed"]["max Re(pole) < 0 (python-control) (lhs)"]["poles"]
    assert poles == pytest.approx(sorted(np.linalg.eigvals(A).real))
    assert got["5.39/defined"].verdict == "fails" and got["5.39/defined"].counterexample["point"]["t"] == 0.0
    assert got["5.28-5.29/signals"].verdict == "fails"
