"""A user's own design through the pipeline (components, Design, simulate, codegen, TOML, bad input).

Independent routes: the controllers and the closed-loop right-hand side against numpy +
Pinocchio (``pin.difference`` for configuration errors on continuous joints); the generated C
controller's ``example`` binary against the CasADi VM; an integral state against the trapezoid
rule of its integrand.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from click.testing import CliRunner

import workbench as wb
from workbench.cli import cli
from workbench.loop.closed_loop import build_closed_loop

SEED = 20261215
DATA = Path(__file__).parent / "data"
CONT = DATA / "continuous_arm.urdf"


def _M(model, q):
    data = model.createData()
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def _pd_law(c):
    return c.model.g(c.q) + c.p["Kp"] * c.e + c.p["Kd"] * c.ed


# ---------------------------------------------------------------- the contract
def test_controller_contract_and_numpy_pd(tmp_path):
    ctrl = wb.Controller("pd", _pd_law, params={"Kp": [30.0, 20.0], "Kd": 5.0})
    robot = wb.load_robot("thesis-arm")
    cl = build_closed_loop(robot, ctrl)
    f = cl.controller_fn
    assert f.name() == "controller" and f.name_in() == ["t", "q", "qd", "qr", "qrd", "qrdd", "p"]
    assert f.name_out()[0] == "tau"
    assert cl.blocks["controller"] == [("Kp", 2), ("Kd", 1)]
    assert np.array_equal(cl.block_vector("controller"), [30.0, 20.0, 5.0])  # declaration order, flattened
    p = cl.pack_params({"controller": {"Kd": 7.0}})
    assert np.array_equal(cl.block_vector("controller", p), [30.0, 20.0, 7.0])
    assert {k: v.tolist() for k, v in cl.block_values("controller", p).items()} == {"Kp": [30.0, 20.0], "Kd": [7.0]}
    with pytest.raises(wb.WorkbenchError, match="unknown parameter block .ctrl."):
        cl.block_vector("ctrl")
    rng = np.random.default_rng(SEED)
    model, data = robot.model, robot.model.createData()
    for k in range(10):
        q, qd, qr, qrd, qrdd = (rng.uniform(-1, 1, 2) for _ in range(5))
        p = np.r_[rng.uniform(1, 50, 2), rng.uniform(1, 10)]
        tau = np.asarray(f(0.3, q, qd, qr, qrd, qrdd, p)).ravel()
        ref = pin.computeGeneralizedGravity(model, data, q) + p[:2] * (qr - q) + p[2] * (qrd - qd)
        assert np.allclose(tau, ref, rtol=1e-12, atol=1e-12), f"seed {SEED} draw {k}"


def test_simulate_design_returns_named_signals():
    d = wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=40.0, Kd=8.0),
                  reference=wb.references.sinusoid(0.3, 1.0), uncertainty=0.1, horizon=2.0)
    r = wb.simulate(d, backend="vm")
    N = len(r.t)
    for k in ("q", "qd", "qr", "qrd", "tau", "e"):
        assert r.x[k].shape == (N, 2), k
    assert r.t[0] == 0 and r.t[-1] == pytest.approx(2.0)
    assert r.parameters["parameters"]["controller"]["Kp"] == [40.0, 40.0]  # scalar broadcast
    assert r.parameters["parameters"]["plant"]["theta"] == [0.1, 0.1]
    assert r.summary["peak_abs_tau"] == pytest.approx(np.abs(r.x["tau"]).max(axis=0).tolist())
    assert np.allclose(r.x["e"], r.x["qr"] - r.x["q"])
    # the reference at t = 0 and rest: the default initial state
    assert np.allclose(r.x["q"][0], r.x["qr"][0]) and np.allclose(r.x["qd"][0], 0)
    # per-run overrides: a non-numeric value is refused, not coerced
    with pytest.raises(wb.WorkbenchError, match="must be numeric"):
        wb.simulate(d, controller={"Kp": "3"})
    with pytest.raises(wb.WorkbenchError, match="unknown parameter 'controller.K'"):
        wb.simulate(d, controller={"K": 3.0})


def test_cache_api_of_closed_loop_and_design():
    """``ClosedLoop.cached`` / ``Design.cached`` build once and hand back the same object until
    ``clear_cache``; ``with_changes(keep_closed_loop=True)`` shares the built closed loop (and its
    cache) only for changes the closed loop is not built from; a horizon override of
    ``wb.simulate`` reuses the design's closed loop."""
    d = wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=40.0, Kd=8.0), horizon=1.0)
    cl = d.closed_loop()
    calls = []

    def build():
        calls.append(1)
        return object()

    a = cl.cached("test-key", build)
    assert cl.cached("test-key", build) is a and len(calls) == 1
    assert cl.cached("other", dict) is cl.cached("other", dict)
    cl.clear_cache("test-key")
    assert cl.cached("test-key", build) is not a and len(calls) == 2
    assert cl.cached("other", dict) is not None
    cl.clear_cache()
    assert cl.cached("other", list) == [] and len(calls) == 2

    v = d.cached("test-key", build)
    assert d.cached("test-key", build) is v and len(calls) == 3
    e = d.with_changes(keep_closed_loop=True, horizon=0.5, params={"controller": {"Kp": 30.0}})
    assert e.closed_loop() is cl and e.horizon == 0.5
    assert e.cached("test-key", build) is not v  # the copy's own cache starts empty
    assert d.with_changes(horizon=0.5).closed_loop() is not cl  # without keep_closed_loop: built anew
    for change in ({"uncertainty": 0.1}, {"controller": wb.controllers.pd_gravity(Kp=1.0)}, {"payload": 0.5}):
        with pytest.raises(wb.WorkbenchError, match="keep_closed_loop=True.*cannot change"):
            d.with_changes(keep_closed_loop=True, **change)
    import dataclasses

    from workbench.loop.designs import CLOSED_LOOP_FIELDS

    assert set(CLOSED_LOOP_FIELDS) <= {f.name for f in dataclasses.fields(d)}
    d.clear_cache("test-key")
    assert d.closed_loop() is cl and d.cached("test-key", build) is not v
    d.clear_cache()
    assert d.closed_loop() is not cl  # rebuilt

    # the simulation reuses the closed loop for a horizon override, and its compiled right-hand side once
    cl2 = d.closed_loop()
    r = wb.simulate(d, horizon=0.2, backend="vm")
    assert r.closed_loop is cl2
    assert len(cl2.cached("mass_checked", set)) == 1  # the mass check of this run, on the shared closed loop


def test_stateful_controller_integral_state():
    """A PID with an integral state z = int e dt: z(t) against the trapezoid rule of e."""

    def pid(c):
        tau = c.model.g(c.q) + c.p["Kp"] * c.e + c.p["Kd"] * c.ed + c.p["Ki"] * c.z["zi"]
        return tau, {"zi": c.e}

    ctrl = wb.Controller("pid", pid, params={"Kp": wb.Param(40.0, lo=0, size="n"), "Kd": 8.0, "Ki": 5.0},
                         states={"zi": lambda r: np.zeros(r.nv)})
    d = wb.Design("thesis-arm", ctrl, reference=wb.references.sinusoid(0.3), horizon=1.5, q0=[0.2, 0.3], grid_step=0.001)
    r = wb.simulate(d, backend="vm", solver={"abstol": 1e-11, "reltol": 1e-10})
    from scipy.integrate import cumulative_trapezoid

    zi = cumulative_trapezoid(r.x["e"], r.t, axis=0, initial=0.0)
    assert np.abs(r.x["zi"] - zi).max() < 1e-6
    assert r.summary["final_zi"] == pytest.approx(r.x["zi"][-1].tolist())


def test_casadi_function_as_law():
    q, qd, qr, qrd = (ca.SX.sym(n, 2) for n in ("q", "qd", "qr", "qrd"))
    Kp = ca.SX.sym("Kp")
    f = ca.Function("law", [q, qd, qr, qrd, Kp], [Kp * (qr - q) - 3.0 * qd], ["q", "qd", "qr", "qrd", "Kp"], ["tau"])
    ctrl = wb.Controller("fn", f, params={"Kp": 12.0})
    cl = build_closed_loop(wb.load_robot("thesis-arm"), ctrl)
    tau = np.asarray(cl.controller_fn(0.0, [0.1, 0.2], [0.3, 0.4], [0.5, 0.6], [0, 0], [0, 0], [12.0])).ravel()
    assert np.allclose(tau, 12.0 * np.array([0.4, 0.4]) - 3.0 * np.array([0.3, 0.4]))
    with pytest.raises(wb.WorkbenchError, match="not context fields"):
        wb.Controller("bad", ca.Function("g", [q], [q], ["qq"], ["tau"]))


def test_closed_loop_rhs_numpy_with_observer_and_force():
    """qdd = M_true^-1 (tau + J^T F - h_true), tau from the estimates, observer (Luenberger) in numpy."""
    robot = wb.load_robot("ur5")
    ctrl, obs = wb.controllers.computed_torque(Kp=50.0, Kd=10.0), wb.observers.luenberger()
    dist = wb.disturbances.sinusoid(amplitude=[1.0, -2.0, 0.5], omega=2.0)
    cl = build_closed_loop(robot, ctrl, observer=obs, disturbance=dist, uncertainty=0.2)
    rng = np.random.default_rng(SEED + 1)
    model = robot.model
    true = model.copy()
    for b in range(1, model.njoints):
        I = model.inertias[b]
        true.inertias[b] = pin.Inertia(I.mass * 1.2, I.lever, I.inertia * 1.2)
    for k in range(3):
        x = rng.uniform(-0.5, 0.5, cl.nx)
        t = float(rng.uniform(0.1, 3))
        s = cl.split_state(x)
        xd = np.asarray(cl.rhs(t, x, cl.p0)).ravel()
        n = robot.nv
        qr = 0.5 * np.sin(t) * np.ones(n)
        qrd, qrdd = 0.5 * np.cos(t) * np.ones(n), -0.5 * np.sin(t) * np.ones(n)
        qh, qdh = s["qhat"], s["qdhat"]
        dh = model.createData()
        tau = _M(model, qh) @ (qrdd + 10 * (qrd - qdh) + 50 * (qr - qh)) + pin.nonLinearEffects(model, dh, qh, qdh)
        F = np.array([1.0, -2.0, 0.5]) * np.sin(2 * t)
        dt = true.createData()
        J = pin.computeFrameJacobian(model, model.createData(), s["q"], robot.tip_id, pin.LOCAL_WORLD_ALIGNED)[:3]
        qdd = np.linalg.solve(_M(true, s["q"]), tau + J.T @ F - pin.nonLinearEffects(true, dt, s["q"], s["qd"]))
        L = np.vstack([200 * np.eye(n), 1e4 * np.eye(n)])
        e = s["q"] - qh
        acc = np.linalg.solve(_M(model, qh), tau - pin.nonLinearEffects(model, dh, qh, qdh))
        ref = np.r_[s["qd"], qdd, qdh + L[:n] @ e, acc + L[n:] @ e]
        assert np.allclose(xd, ref, rtol=1e-9, atol=1e-9), f"seed {SEED + 1} draw {k}: {np.abs(xd - ref).max()}"


# ---------------------------------------------------------------- continuous joints
def test_continuous_joints_controller_observer_and_simulation():
    robot = wb.load_robot(CONT)
    assert (robot.nq, robot.nv) == (5, 3)
    ctrl, obs = wb.controllers.computed_torque(Kp=60.0, Kd=12.0), wb.observers.luenberger()
    cl = build_closed_loop(robot, ctrl, observer=obs, reference=wb.references.sinusoid(0.3))
    model = robot.model
    rng = np.random.default_rng(SEED + 2)
    f = cl.controller_fn
    for k in range(5):
        q = pin.randomConfiguration(model, -np.pi * np.ones(5), np.pi * np.ones(5))
        qr = pin.randomConfiguration(model, -np.pi * np.ones(5), np.pi * np.ones(5))
        qd, qrd, qrdd = (rng.uniform(-1, 1, 3) for _ in range(3))
        e = pin.difference(model, q, qr)
        data = model.createData()
        ref = _M(model, q) @ (qrdd + 12 * (qrd - qd) + 60 * e) + pin.nonLinearEffects(model, data, q, qd)
        got = np.asarray(f(0.0, q, qd, qr, qrd, qrdd, np.r_[[60.0] * 3, [12.0] * 3])).ravel()
        assert np.allclose(got, ref, rtol=1e-10, atol=1e-10), f"seed {SEED + 2} draw {k}"
    # observer innovation on the manifold
    of = cl.observer_fn
    y = pin.randomConfiguration(model, -np.pi * np.ones(5), np.pi * np.ones(5))
    qh = pin.integrate(model, y, np.array([0.1, -0.2, 0.3]))
    vh, tau = rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    zd = np.asarray(of(0.0, y, tau, np.r_[qh, vh], cl.p0[cl.param_slices()["observer.L"]])[0]).ravel()
    e = pin.difference(model, qh, y)
    v1 = vh + 200 * e
    # d/dt of (cos, sin) of a continuous joint = omega (-sin, cos) (the constraint term vanishes on the circle)
    dq = np.array([-qh[1] * v1[0], qh[0] * v1[0], v1[1], -qh[4] * v1[2], qh[3] * v1[2]])
    assert np.allclose(zd[:5], dq, atol=1e-10)
    acc = np.linalg.solve(_M(model, qh), tau - pin.nonLinearEffects(model, model.createData(), qh, vh))
    assert np.allclose(zd[5:], acc + 1e4 * e, rtol=1e-10, atol=1e-8)
    # the simulation tracks and stays on the manifold
    # exact model, observer started on the plant: computed torque tracks exactly (up to the solver)
    d = wb.Design(robot, ctrl, observer=obs, reference=wb.references.sinusoid(0.3), uncertainty=0.0, horizon=3.0,
                  qd0=[0.3, 0.3, 0.3])  # qrd(0) = 0.3: the plant starts on the reference
    r = wb.simulate(d, backend="vm")
    assert r.x["q"].shape[1] == 5 and r.x["e"].shape[1] == 3
    qf = r.x["q"][-1]
    assert abs(qf[0] ** 2 + qf[1] ** 2 - 1) < 1e-6
    eref = pin.difference(model, qf, r.x["qr"][-1])
    assert np.allclose(r.x["e"][-1], eref, atol=1e-7)  # up to the drift off the unit circle (< 1e-6)
    assert np.abs(r.x["e"]).max() < 1e-5
    r = wb.simulate(d, backend="vm", plant={"theta": 0.1}, q0=pin.integrate(model, pin.neutral(model), np.array([0.3, 0.0, 0.0])))
    e = np.linalg.norm(r.x["e"], axis=1)
    assert e[-1] < 0.5 * e[0]  # a 10 % heavier plant: the error shrinks from the initial offset


# ---------------------------------------------------------------- scenario files
def test_scenario_by_kind_with_broadcast_nominal_and_payload(tmp_path):
    f = tmp_path / "ur5_ct.toml"
    f.write_text(
        'robot = "ur5"\nhorizon = 1.0\n[controller]\nkind = "computed_torque"\nKp = 80.0\nKd = 15.0\n'
        '[reference]\nkind = "sinusoid"\namplitude = 0.2\n[plant]\ntheta = 0.1\npayload = 0.5\n'
        '[nominal]\nmasses = [3.7, 8.4, 2.3, 1.2, 1.2, 0.2]\n'
    )
    from workbench.loop import scenarios as scn
    from workbench.loop.designs import design_from_scenario

    d = design_from_scenario(scn.validate(scn.load_scenario(f)))
    cl, p = d.closed_loop(), d.parameter_values()
    v = cl.unpack_params(p)
    assert v["controller"]["Kp"] == [80.0] * 6 and v["reference"]["amplitude"] == [0.2] * 6
    assert v["plant"]["theta"] == [0.1] * 6 and v["plant"]["payload"] == [0.5]
    assert [round(d.robot.model.inertias[i].mass, 9) for i in range(1, 7)] == [3.7, 8.4, 2.3, 1.2, 1.2, 0.2]


def test_scenario_reports_every_error_at_once(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(
        'robot = "thesis-arm"\nhorizon = 1.0\ncolour = "red"\n[controller]\nkind = "pd_gravity"\nKp = [1.0, 2.0, 3.0]\nKx = 1\n'
        '[initial]\nq = [0.1]\nspeed = 2\n'
    )
    res = CliRunner().invoke(cli, ["simulate", "--scenario", str(f), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2
    line = res.stderr.strip()
    assert "\n" not in line
    assert "colour" in line
    res = CliRunner().invoke(cli, ["simulate", "--scenario", str(f.with_name("b2.toml")), "--out", str(tmp_path / "o")])
    f2 = tmp_path / "b2.toml"
    f2.write_text(f.read_text().replace('colour = "red"\n', ""))
    res = CliRunner().invoke(cli, ["simulate", "--scenario", str(f2), "--out", str(tmp_path / "o")])
    line = res.stderr.strip()
    assert res.exit_code == 2 and "\n" not in line
    for part in ("controller.Kp must have 2 entries", "unknown parameter 'controller.Kx'", "initial q must have shape (2,)",
                 "unknown initial key(s) speed"):
        assert part in line, (part, line)
    assert not (tmp_path / "o").exists()


def test_switching_observer_by_override_drops_old_gains():
    r = wb.run_scenario("ch5-chgo-case4", horizon=0.2, backend="vm", observer="high_gain")
    assert r.parameters["components"]["observer"] == "high_gain"
    assert set(r.parameters["parameters"]["observer"]) == {"alpha1", "alpha2", "eps"}
    with pytest.raises(wb.WorkbenchError, match="must be numeric"):
        wb.run_scenario("ch5-chgo-case4", horizon=0.2, backend="vm", controller={"K": "3"})


# ---------------------------------------------------------------- CLI: design files
DESIGN = '''
import workbench as wb

def design():
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=[40.0, 30.0], Kd=8.0),
                     reference=wb.references.sinusoid(0.4, 1.0), uncertainty=0.2, horizon=1.0, q0=[0.3, 0.2])
'''


def _cli(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "workbench.cli", *args], capture_output=True, text=True, env=env,
                          timeout=600, cwd=cwd)


@pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc and make")
def test_design_file_simulate_and_codegen_cli(tmp_path):
    f = tmp_path / "my_design.py"
    f.write_text(DESIGN)
    p = _cli("simulate", "--design", str(f), "--out", str(tmp_path / "sim"))
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert s["summary"]["backend"] == "c" and s["parameters"]["components"]["controller"] == "pd_gravity"
    assert (tmp_path / "sim" / "positions.png").is_file()
    out = tmp_path / "gen"
    p = _cli("codegen", "--design", str(f), "--out", str(out))
    assert p.returncode == 0, p.stderr
    man = json.loads((out / "functions.json").read_text())
    names = [fn["name"] for fn in man["functions"]]
    assert "controller" in names and "closed_loop_rhs" in names and "observer" not in names
    ctrl = next(fn for fn in man["functions"] if fn["name"] == "controller")
    assert [i["name"] for i in ctrl["inputs"]] == ["t", "q", "qd", "qr", "qrd", "qrdd", "p"]
    assert ctrl["outputs"][0]["name"] == "tau"
    assert man["example"]["defaulted"] == []
    mk = subprocess.run(["make", "example"], cwd=out, capture_output=True, text=True)
    assert mk.returncode == 0, mk.stderr
    run = subprocess.run(["./example"], cwd=out, capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stderr
    printed = {ln.partition(" = ")[0]: np.array([float(v) for v in ln.partition(" = ")[2].split()]) for ln in run.stdout.splitlines()}
    # the design's default point: q0 = [0.3, 0.2], qd0 = 0, t = 0.5, qr = 0.4 sin t, gains [40, 30, 8, 8]
    t = 0.5
    assert np.allclose(printed["q"], [0.3, 0.2]) and np.allclose(printed["p"], [40.0, 30.0, 8.0, 8.0])
    assert np.allclose(printed["qr"], 0.4 * np.sin(t))
    model = wb.load_robot("thesis-arm").model
    ref = pin.computeGeneralizedGravity(model, model.createData(), np.array([0.3, 0.2]))
    ref = ref + np.array([40.0, 30.0]) * (0.4 * np.sin(t) - np.array([0.3, 0.2])) + 8.0 * 0.4 * np.cos(t)
    assert np.allclose(printed["tau"], ref, rtol=1e-12)
    header = (out / "workbench_gen.h").read_text()
    declared = sorted(ln.split("(")[0].split()[-1] for ln in header.splitlines()
                      if ln.startswith("int ") and "(const casadi_real** arg" in ln)
    assert declared == sorted(f["name"] for f in man["functions"])  # exactly the manifest's functions
    for fn in ("controller_chgo", "observer_chgo", "robust_adaptive", "chgo", "tvhgo"):
        assert fn not in (out / "workbench_gen.c").read_text() and fn not in header


BAD_DESIGNS = {
    "no_design": ("import workbench as wb\nX = 1\n", "has no function design()"),
    "wrong_size": ("import workbench as wb, casadi as ca\n"
                   "def design():\n    return wb.Design('thesis-arm', wb.Controller('c', lambda c: ca.vertcat(c.q, 1.0)), horizon=1.0)\n",
                   "tau must have shape (2, 1), got (3, 1)"),
    "unknown_param": ("import workbench as wb\n"
                      "def design():\n    return wb.Design('thesis-arm', wb.Controller('c', lambda c: c.p['K'] * c.e, params={'Kp': 1.0}), horizon=1.0)\n",
                      "uses unknown parameter 'K'; declared: Kp"),
    "bad_gain": ("import workbench as wb\n"
                 "def design():\n    return wb.Design('thesis-arm', wb.controllers.pd_gravity(Kp=-1.0), horizon=1.0)\n",
                 "controller.Kp must be > 0"),
}


@pytest.mark.parametrize("case", sorted(BAD_DESIGNS))
def test_bad_design_files(tmp_path, case):
    text, msg = BAD_DESIGNS[case]
    f = tmp_path / f"{case}.py"
    f.write_text(text)
    for cmd in (["simulate", "--design", str(f), "--out", str(tmp_path / "o")],
                ["codegen", "--design", str(f), "--out", str(tmp_path / "o")]):
        res = CliRunner().invoke(cli, cmd)
        assert res.exit_code == 2, (res.exit_code, res.output)
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("workbench: error:"), res.stderr
        assert msg in lines[0], lines[0]
        assert not (tmp_path / "o").exists()


SINGULAR = """<?xml version="1.0"?>
<robot name="singular">
  <link name="base"/>
  <link name="a"><inertial><origin xyz="0 0 0"/><mass value="1.0"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <link name="b"><inertial><origin xyz="0.5 0 0"/><mass value="1.0"/>
    <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="1 0 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>
"""
MASSLESS_MIDDLE = """<?xml version="1.0"?>
<robot name="gap">
  <link name="base"/><link name="a"/>
  <link name="b"><inertial><origin xyz="0.5 0 0"/><mass value="1.0"/>
    <inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial></link>
  <joint name="j1" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 1 0"/>
    <limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
</robot>
"""


def test_singular_mass_matrix_and_massless_middle_link_refused(tmp_path):
    sing = tmp_path / "singular.urdf"
    sing.write_text(SINGULAR)
    # j2 turns a point mass on its own axis line? no: b is 0.5 m off along x, the j2 axis is x -> zero moment
    f = tmp_path / "d.py"
    f.write_text(f"import workbench as wb\ndef design():\n    return wb.Design({str(sing)!r}, wb.controllers.pd_gravity(), horizon=1.0)\n")
    for cmd in (["simulate", "--design", str(f), "--out", str(tmp_path / "o")],
                ["codegen", "--design", str(f), "--out", str(tmp_path / "o")],
                ["derive", "--robot", str(sing)]):
        res = CliRunner().invoke(cli, cmd)
        assert res.exit_code == 2, (cmd, res.output)
        line = res.stderr.strip()
        assert "\n" not in line and ("singular" in line or "not positive definite" in line), line
        assert not (tmp_path / "o").exists()
    gap = tmp_path / "gap.urdf"
    gap.write_text(MASSLESS_MIDDLE)
    with pytest.raises(wb.WorkbenchError, match="link 'a' has no <inertial> but lies between the moving joints 'j1' and 'j2'"):
        wb.load_robot(gap)


def test_scenario_factory_arguments_and_relative_paths(tmp_path):
    """kind = "csv" / "spline": factory arguments from the table, paths relative to the file."""
    ts = np.linspace(0, 2, 21)
    np.savetxt(tmp_path / "ref.csv", np.column_stack([ts, 0.2 * np.sin(ts), 0.1 * ts]), delimiter=",",
               header="t,q1,q2", comments="")
    (tmp_path / "sub").mkdir()
    f = tmp_path / "sub" / "csv_ref.toml"
    f.write_text('robot = "thesis-arm"\nhorizon = 1.0\n[controller]\nkind = "pd_gravity"\n'
                 '[reference]\nkind = "csv"\npath = "../ref.csv"\n')
    r = wb.run_scenario(f, backend="vm")
    from scipy.interpolate import CubicSpline

    cs = CubicSpline(ts, np.column_stack([0.2 * np.sin(ts), 0.1 * ts]), bc_type="clamped")
    assert np.allclose(r.x["qr"], cs(r.t), atol=1e-12)
    g = tmp_path / "spline.toml"
    g.write_text('robot = "thesis-arm"\nhorizon = 1.0\n[controller]\nkind = "pd_gravity"\nKp = 50.0\n'
                 '[reference]\nkind = "spline"\ntimes = [0.0, 0.5, 1.0]\nwaypoints = [[0.0, 0.0], [0.3, 0.1], [0.2, 0.4]]\n')
    r = wb.run_scenario(g, backend="vm")
    assert np.allclose(r.x["qr"][-1], [0.2, 0.4]) and r.parameters["parameters"]["controller"]["Kp"] == [50.0, 50.0]
    bad = tmp_path / "bad.toml"
    bad.write_text('robot = "thesis-arm"\nhorizon = 1.0\n[controller]\nkind = "pd_gravity"\n[reference]\nkind = "csv"\npath = "nope.csv"\n')
    res = CliRunner().invoke(cli, ["simulate", "--scenario", str(bad), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "nope.csv" in res.stderr and "\n" not in res.stderr.strip()


REPORT_DESIGN = DESIGN + '''

def claims():
    import numpy as np
    from workbench.claims import Domain, Identity

    d = Domain("q in [-pi, pi]^2")
    q = d.var("q", 2, -np.pi, np.pi)
    M = wb.load_robot("thesis-arm").symbolic().M(q)
    return [Identity("M-symmetric", "M(q) = M(q)^T", M, M.T, d)]
'''


@pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc and make")
def test_design_report_cli(tmp_path):
    f = tmp_path / "arm_pd.py"
    f.write_text(REPORT_DESIGN)
    out = tmp_path / "rep"
    p = _cli("report", "--design", str(f), "--out", str(out), "--quick")
    assert p.returncode == 0, p.stderr
    html = (out / "index.html").read_text()
    for sec in ("Model", "Claims", "Simulation", "Generated code"):
        assert f">{sec}<" in html, sec
    claims = json.loads((out / "data" / "design-claims.json").read_text())
    assert claims["rows"][0][:3] == ["M-symmetric", "M(q) = M(q)^T", claims["rows"][0][2]]
    assert claims["rows"][0][2].startswith("holds")
    ex = json.loads((out / "data" / "design-example.json").read_text())
    assert ex["rows"][0][1] == "holds"
    assert html.count("<img") >= 4 and str(tmp_path) not in html
    assert html.count('class="wb-animation"') == 1  # the run in 3D (issue 33), no machine path in it


def test_initial_scalars_broadcast():
    d = wb.Design("ur5", wb.controllers.pd_gravity(), horizon=1.0)
    cl = d.closed_loop()
    x0 = cl.initial_state(0.1, 0.0)
    assert np.allclose(cl.split_state(x0)["q"], 0.1) and np.allclose(cl.split_state(x0)["qd"], 0.0)


def test_thesis_scenario_moved_to_ur5_by_scalars():
    """derivations/examples/ur5_thesis_controller.toml: extends a study scenario by a relative path."""
    from workbench.loop import scenarios as scn
    from workbench.loop.designs import design_from_scenario
    from workbench.io.files import project_root

    sc = scn.validate(scn.load_scenario(project_root() / "derivations" / "examples" / "ur5_thesis_controller.toml"))
    d = design_from_scenario(sc)
    v = d.closed_loop().unpack_params(d.parameter_values())
    assert d.robot.name == "ur5" and v["controller"]["K"] == [2.0] * 6 and v["observer"]["L4"] == [1e4]
    assert d.closed_loop().components["controller"].component.name == "robust_adaptive"
