"""Notebook displays (issue 21, part 2): ``_repr_html_`` / ``_repr_latex_`` of the main objects.

Independent routes: the closed form in the model's HTML is read back from its MathML and
compared with the closed form written by hand (point masses) and with Pinocchio's ``crba`` at
seeded random configurations; the verdicts shown are the engine's; the sweep statistics are
recomputed here with numpy from the table; the simulation figure is decoded as a PNG; the
discrete controller's layout offsets are recomputed from the sizes.
"""
from __future__ import annotations

import base64
import html
import re

import casadi as ca
import numpy as np
import pandas as pd
import pinocchio as pin
import sympy as sp

import workbench as wb
from workbench.claims import Definiteness, Domain, Inequality
from workbench.model.closed_form import mathml_to_sympy
from workbench.sim.simulation import SimulationResult
from workbench.sim.sweep import SweepResult
from workbench.sim.worst_case import WorstCase

SEED = 21_2026


def _maths(text):
    return re.findall(r"<math.*?</math>", text, flags=re.S)


def test_model_html_closed_form_equals_hand_formula():
    sym = wb.load_robot("thesis-arm").symbolic("point-masses")
    page = sym._repr_html_()
    maths = _maths(page)
    assert len(maths) == 1, "one closed form (M) in the model's display"
    M = mathml_to_sympy(maths[0])
    m1, m2, l1, l2, q2 = sp.symbols("m1 m2 l1 l2 q2", real=True)
    by_name = {s.name: s for s in M.free_symbols}
    subs = {by_name[s.name]: s for s in (m1, m2, l1, l2, q2) if s.name in by_name}
    M = M.subs(subs)
    hand = sp.Matrix([[m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * sp.cos(q2)), m2 * (l2**2 + l1 * l2 * sp.cos(q2))],
                      [m2 * (l2**2 + l1 * l2 * sp.cos(q2)), m2 * l2**2]])
    assert sp.simplify(M - hand) == sp.zeros(2, 2), M
    latex = sym._repr_latex_()
    assert latex.startswith("$$M = ") and r"\cos{\left(q_{2} \right)}" in latex
    for name in ("M", "h", "g", "C", "Y", "Ysl"):
        assert f"<td>{name}</td>" in page


def test_model_html_numeric_closed_form_matches_pinocchio():
    robot = wb.load_robot("thesis-arm")
    sym = robot.symbolic()
    M = mathml_to_sympy(_maths(sym._repr_html_())[0])
    qs = sorted((s for s in M.free_symbols if s.name.startswith("q")), key=lambda s: s.name)
    f = sp.lambdify(qs, M, "numpy")
    rng = np.random.default_rng(SEED)
    data = robot.model.createData()
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, robot.nq)
        ref = pin.crba(robot.model, data, q)
        ref = np.triu(ref) + np.triu(ref, 1).T
        got = np.array(f(*[q[int(s.name[1:]) - 1] for s in qs]), dtype=float)
        assert np.allclose(got, ref, rtol=1e-8, atol=1e-10), f"seed {SEED}: q={q}"


def test_large_model_shows_sizes_not_closed_form():
    sym = wb.load_robot("ur5").symbolic()
    page = sym._repr_html_()
    assert not _maths(page) and sym._repr_latex_() is None
    for name in ("M", "C", "Y"):
        f = getattr(sym, name)
        assert f"<td>{name}</td><td>{name}(" in page
        assert f"<td>{int(f.n_instructions())}</td>" in page
    assert "6x6" in page  # M's output size


def test_function_display_small_and_large():
    sym = wb.load_robot("thesis-arm").symbolic("point-masses")
    g = sym.g
    maths = _maths(g._repr_html_())
    assert len(maths) == 1
    G = mathml_to_sympy(maths[0])
    names = {s.name: s for s in G.free_symbols}
    # independent: g at a point by CasADi's VM
    vals = {"q1": 0.3, "q2": -0.7, "m1": 1.5, "m2": 2.0, "l1": 0.8, "l2": 0.6, "g": 9.8}
    num = np.array(G.subs({names[k]: v for k, v in vals.items() if k in names}), dtype=float).ravel()
    ref = np.asarray(g([vals["q1"], vals["q2"]], vals["m1"], vals["m2"], vals["l1"], vals["l2"], vals["g"])).ravel()
    assert np.allclose(num, ref, rtol=1e-12), (num, ref)
    big = wb.load_robot("ur5").symbolic().M
    assert big.n_instructions() > 400 and big._repr_latex_() is None and not _maths(big._repr_html_())


def test_design_html_lists_components_parameters_states():
    d = wb.Design("thesis-arm", wb.controllers.computed_torque(Kp=50.0, Kd=7.0), observer=wb.observers.luenberger(),
                  params={"controller": {"Kd": [7.0, 8.5]}}, uncertainty=0.1, horizon=0.5, name="disp")
    page = d._repr_html_()
    assert "Design disp" in page and "computed_torque" in page and "luenberger" in page
    assert "<td>Kp</td><td>[50, 50]</td>" in page
    assert "<td>Kd</td><td>[7, 8.5]</td>" in page, "design.params overrides the default"
    # the observer's gain as the closed loop packs it (independent: the closed loop's own values)
    L = d.closed_loop().block_values("observer", d.parameter_values())["L"]
    assert "[" + ", ".join(f"{x:.6g}" for x in np.ravel(L, order="F")) + "]" in page
    assert "qhat = q" in page and "0.1" in page


def test_verdict_html_proven_and_counterexample():
    d = Domain()
    x = d.var("x", 1, -1, 1)
    good = Definiteness("disp/pd", "[[2, x], [x, 2]] > 0", ca.blockcat([[2, x], [x, 2]]), "pd", d).evaluate()
    h = good._repr_html_()
    assert good.verdict == "holds" and f"wb-holds\">{good.label}<" in h
    assert good.proven and good.certificate["method"] in h
    d2 = Domain()
    y = d2.var("y", 1, -2, 2)
    bad = Inequality("disp/bad", "y^2 <= 1", y**2, 1, d2).evaluate()
    h2 = bad._repr_html_()
    assert bad.verdict == "fails" and 'wb-fails">fails<' in h2
    yv = bad.counterexample["point"]["y"]
    assert abs(float(np.ravel(yv)[0])) > 1, "the counterexample violates y^2 <= 1"
    assert f"{float(bad.counterexample['lhs']):.6g}" in h2 and "counterexample" in h2
    assert "certificate:" not in h2


def _fake_simulation():
    t = np.linspace(0.0, 1.0, 11)
    q = np.stack([np.sin(t), np.cos(t)], axis=1)
    x = {"q": q, "qr": q + 0.01, "tau": 3 * q}
    return SimulationResult("fake", t, x, {}, {"peak_abs_tau": [3.0, 3.0], "rms_tracking_error": [0.01, 0.01],
                                               "backend": "test", "nested": {"skip": 1}})


def test_simulation_html_summary_and_png():
    res = _fake_simulation()
    h = res._repr_html_()
    assert "<td>peak_abs_tau</td><td>[3, 3]</td>" in h and "<td>backend</td><td>test</td>" in h
    assert "nested" not in h and "11 output points" in h
    m = re.search(r'src="data:image/png;base64,([^"]+)"', h)
    assert m, "one inline PNG"
    assert base64.b64decode(m.group(1))[:8] == b"\x89PNG\r\n\x1a\n"


def test_sweep_html_statistics_recomputed():
    rng = np.random.default_rng(SEED)
    vals = rng.uniform(1, 5, 7)
    status = ["ok"] * 6 + ["CVODES failed after t=0.3: too much work"]
    table = pd.DataFrame({"plant.theta[0]": rng.uniform(-0.2, 0.2, 7), "peak_abs_tau[0]": vals, "status": status})
    res = SweepResult(table=table, varied=["plant.theta[0]"], metrics=["peak_abs_tau[0]"])
    h = res._repr_html_()
    ok = vals[:6]
    for v in (ok.mean(), ok.std(ddof=1), ok.min(), ok.max()):
        assert f"{v:.6g}" in h, f"seed {SEED}: {v:.6g} not shown"
    assert "7 runs; ok: 6, CVODES failed after t=0.3: 1" in h
    assert f"{vals[0]:.6g}" in h  # the head of the table


def test_worst_case_html():
    wc = WorstCase("peak_abs_tau", {"plant.theta[0]": (-0.2, 0.2)}, {"plant.theta[0]": 0.2}, 31.5, 30.0, "fails")
    h = wc._repr_html_()
    assert html.escape(wc.statement()) in h and 'wb-fails">fails<' in h and "<td>0.2</td>" in h


def test_discrete_controller_display():
    d = wb.Design("thesis-arm", wb.controllers.pd_gravity(), observer=wb.observers.luenberger(), horizon=0.5)
    dc = d.discretize("rk4", substeps=3)
    h = dc._repr_html_()
    off = 0
    for name, size in dc.z_layout:
        assert f"<td>{name}</td><td>{off}</td><td>{size}</td>" in h
        off += size
    assert off == dc.nz and f"nz = {dc.nz}" in h and "method <code>rk4</code>, substeps 3" in h
    for k in range(dc.function.n_in()):
        assert dc.function.name_in(k) in h
    assert "RK4" in dc._repr_latex_() and "N = 3" in dc._repr_latex_()
    assert "\\Delta t\\, f" in d.discretize("euler")._repr_latex_()
