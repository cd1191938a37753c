"""The library's claims files and the two example designs (derivations/examples/).

Claims: every claim of the files gets a computed verdict and holds (the Slotine-Li file at
reduced sampling, to stay fast); a deliberately wrong statement built from the same
component fails with a counterexample. Designs: ``design()`` builds, and a short simulation
on the CasADi VM (no C compile here; the C path is timed in the final report) tracks the
reference.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import workbench as wb
from workbench.claims import Domain, Identity, load_claims
from workbench.loop.closed_loop import forward_dynamics, true_pi
from workbench.components import controllers

EXAMPLES = Path(__file__).resolve().parents[1] / "derivations" / "examples"


def _module(name):
    spec = importlib.util.spec_from_file_location(f"wb_test_example_{name}", EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("name", ["claims_computed_torque", "claims_sliding_mode", "claims_passivity_based",
                                  "claims_observers", "claims_slotine_li", "ur5_computed_torque", "panda_pd_gravity"])
def test_example_claims_hold(name, monkeypatch):
    claims = load_claims(str(EXAMPLES / f"{name}.py"))
    assert len(claims) >= 2
    if name == "claims_slotine_li":
        # fast path for the test: skip the SymPy attempt (about 30-60 s, and it does not reduce
        # this residual) and sample less; `workbench check --source` runs the full evaluation
        from workbench.claims import engine

        monkeypatch.setattr(engine, "SYMPY_MAX_INSTRUCTIONS", 0)
    for c in claims:
        if name == "claims_slotine_li":
            c.samples, c.starts = 60, 1
        v = c.evaluate()
        assert v.verdict == "holds", f"{c.id}: {v.verdict} ({v.method}) {v.evidence} {v.counterexample}"


def test_wrong_error_dynamics_fail():
    """The computed-torque identity with a wrong gain (2 Kp) is refuted with a counterexample."""
    mod = _module("claims_computed_torque")
    robot = wb.load_robot("thesis-arm")
    f, p, k = mod.controller_law(robot, controllers.computed_torque())
    d = Domain("thesis-arm")
    n = robot.nv
    q, qd = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -2, 2)
    qr, qrd, qrdd = d.var("qr", n, -np.pi, np.pi), d.var("qrd", n, -2, 2), d.var("qrdd", n, -4, 4)
    tau = f(0, q, qd, qr, qrd, qrdd, p)
    qdd = forward_dynamics(robot, q, qd, tau, true_pi(robot, np.zeros(2)))
    wrong = (qrdd - qdd) + k["Kd"] * (qrd - qd) + 2 * k["Kp"] * (qr - q)
    v = Identity("wrong", "edd + Kd ed + 2 Kp e = 0", wrong, ca.DM.zeros(n), d, starts=1, samples=40).evaluate()
    assert v.verdict == "fails" and v.counterexample is not None, v


def test_observer_claim_fails_for_a_slow_observer():
    """A high-gain observer made slow (eps = 5 s: gains 0.4 and 0.04) is refuted on the UR5,
    the default one holds (the claim computes, it does not assume)."""
    from workbench.components import observers

    mod = _module("claims_observers")
    worst, ev = mod.linearised_error_spectrum(wb.load_robot("ur5"), observers.high_gain(eps=5.0), samples=20)
    assert worst > 0, ev
    worst, ev = mod.linearised_error_spectrum(wb.load_robot("ur5"), observers.high_gain(), samples=20)
    assert worst < 0, ev


@pytest.mark.parametrize("name, tol", [("ur5_computed_torque", 0.05), ("panda_pd_gravity", 0.2)])
def test_example_designs_simulate(name, tol):
    d = wb.load_design(EXAMPLES / f"{name}.py")
    assert isinstance(d, wb.Design) and d.name == name
    from workbench.sim.simulation import simulate_design

    res = simulate_design(d, backend="vm", overrides={"horizon": 0.5, "grid_step": 0.01})
    for k in ("q", "qd", "qr", "tau"):
        assert k in res.x and np.all(np.isfinite(res.x[k])), k
    assert res.t[-1] == pytest.approx(0.5)
    err = np.max(np.abs(np.asarray(res.x["q"]) - np.asarray(res.x["qr"])))
    assert err < tol, f"{name}: max |q - qr| = {err:.3g} over 0.5 s"
