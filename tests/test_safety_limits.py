"""The safety layer inside ``controller_step`` (issue 31, part 5) and the robot profiles.

Independent routes: the law's torque is the step *without* limits (the plain ``controller_step``,
tested on its own in tests/test_discrete.py) and the limited torque is recomputed here in numpy
(clip, ramp factor, rate clip); the model's gravity is Pinocchio's
``computeGeneralizedGravity``; the generated C is loaded with :mod:`ctypes` (not through CasADi)
and called with buffers allocated here. Every random draw is seeded; the seed is in the
assertion messages.
"""
from __future__ import annotations

import ctypes
import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

import workbench as wb
from workbench.codegen.discrete import DEFAULT_METHOD, discretize
from workbench.codegen.limits import STATUS_BITS, TAU_PREV, LimitsWarning, resolve_limits
from workbench.codegen.targets import TARGETS
from workbench.errors import WorkbenchError

ROOT = Path(__file__).resolve().parents[1]
UR5 = ROOT / "derivations" / "examples" / "ur5_computed_torque.py"
SEED = 31_5005
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc, make")
SAT, RATE, GUARD, RAMP = (STATUS_BITS[k] for k in ("saturated", "rate_limited", "non_finite_guarded", "ramping"))

_CACHE = {}


def _panda():
    """Panda, PD + gravity, no observer: the law reads y itself (q_c = y)."""
    if "panda" not in _CACHE:
        _CACHE["panda"] = wb.Design("panda", wb.controllers.pd_gravity(Kp=60.0, Kd=12.0), horizon=0.3, name="panda_lim")
    return _CACHE["panda"]


def _ur5():
    """The UR5 example: computed torque with a Luenberger observer (q_c = qhat from z)."""
    if "ur5" not in _CACHE:
        _CACHE["ur5"] = wb.load_design(UR5)
    return _CACHE["ur5"]


def _inputs(dc, seed, scale=1.0):
    rng = np.random.default_rng(seed)
    nq, nv = dc.nq, dc.nv
    z = dc.z0.copy()
    z[: dc.nz_law] += 0.1 * rng.uniform(-1, 1, dc.nz_law)
    return dict(dt=1e-3, t=float(rng.uniform(0.5, 2.0)), y=rng.uniform(-1, 1, nq), yd=rng.uniform(-1, 1, nv),
                qr=scale * rng.uniform(-1, 1, nq), qrd=rng.uniform(-1, 1, nv), qrdd=rng.uniform(-1, 1, nv), z=z, p=dc.p0)


def _law(design, x, nz_law=None):
    """The law's torque and z_next: the plain step (no limits) on the law's part of z."""
    plain = discretize(design)
    z = x["z"][: plain.nz]
    return plain.step(x["dt"], x["t"], x["y"], x["yd"], x["qr"], x["qrd"], x["qrdd"], z, x["p"])


def _gravity(robot, q):
    data = robot.model.createData()
    return np.asarray(pin.computeGeneralizedGravity(robot.model, data, np.asarray(q, float)))


# ---------------------------------------------------------------------------
def test_no_limits_is_the_plain_step():
    d = _ur5()
    a, b = discretize(d), discretize(d, limits={})
    c = discretize(d, target="generic")
    for dc in (b, c):
        assert dc.function.n_out() == 2 and dc.limits is None and dc.z_layout == a.z_layout
        assert dc.function.serialize() == a.function.serialize()
    assert d.discretize().function.serialize() == a.function.serialize()  # the design has no limits
    assert DEFAULT_METHOD == "euler" and a.method == DEFAULT_METHOD
    lim = discretize(d, limits={"torque": 50.0})
    assert lim.function.name_out() == ["tau", "z_next", "status"] and lim.method == DEFAULT_METHOD
    assert lim.limits["nan_guard"] is True and lim.limits["gravity"] == "model"


def test_saturation_clips_the_law_per_joint():
    d = _panda()
    L = np.array([20.0, 15.0, 10.0, 8.0, 2.0, 1.0, 0.5])
    dc = discretize(d, limits={"torque": L.tolist()})
    hit = 0
    for trial in range(8):
        seed = SEED + trial
        x = _inputs(dc, seed)
        tau_law, _ = _law(d, x)
        tau, zn, st = dc.step(**x)
        np.testing.assert_array_equal(tau, np.clip(tau_law, -L, L), err_msg=f"seed {seed}")
        assert bool(st & SAT) == bool(np.any(np.abs(tau_law) > L)), f"seed {seed}: status {st}"
        assert st & ~SAT == 0, f"seed {seed}: status {st}"
        hit += bool(st & SAT)
    assert hit >= 4, hit  # the draws do saturate


def test_rate_limit_holds_at_every_sample():
    d = _ur5()
    r = np.array([400.0, 300.0, 200.0, 100.0, 50.0, 20.0])
    dc = discretize(d, limits={"torque_rate": r.tolist()})
    assert dc.z_layout[-1] == (TAU_PREV, 6) and dc.nz == dc.nz_law + 6 and np.all(dc.z0[dc.nz_law:] == 0)
    rng = np.random.default_rng(SEED)
    z, prev, limited = dc.z0.copy(), np.zeros(6), 0
    dts = rng.uniform(5e-4, 2e-3, 300)
    t = 0.0
    for k, dt in enumerate(dts):
        x = _inputs(dc, SEED + 100 + k, scale=3.0)
        x.update(dt=float(dt), t=t, z=z)
        tau, z, st = dc.step(**x)
        step = np.abs(tau - prev)
        tol = 4 * np.spacing(np.maximum(np.abs(prev), np.abs(tau)))  # the clip's prev +- r dt, rounded
        assert np.all(step <= r * dt + tol), f"sample {k} (seed {SEED + 100 + k}): |dtau| {step} > {r * dt}"
        np.testing.assert_array_equal(z[dc.nz_law:], tau, err_msg=f"sample {k}: tau_prev is not the torque")
        limited += bool(st & RATE)
        prev, t = tau, t + float(dt)
    assert limited > 100, limited  # the law jumps far more than the limit allows


def test_nan_guard_holds_the_safe_torque():
    d = _panda()
    nan_y = lambda x: dict(x, y=np.full(7, np.nan))  # noqa: E731
    # no rate limit: the safe torque is zero
    dc = discretize(d, limits={"torque": 50.0})
    x = nan_y(_inputs(dc, SEED))
    tau, _, st = dc.step(**x)
    assert np.all(tau == 0) and st & GUARD, (tau, st)
    off = discretize(d, limits={"torque": 50.0, "nan_guard": False})
    assert np.all(np.isnan(off.step(**x)[0]))  # the guard is what holds it
    # with a rate limit: the previous torque
    dc = discretize(d, limits={"torque_rate": 1000.0})
    x = _inputs(dc, SEED + 1)
    x["z"][dc.nz_law:] = np.linspace(-3, 3, 7)
    tau, zn, st = dc.step(**nan_y(x))
    np.testing.assert_array_equal(tau, x["z"][dc.nz_law:])
    assert st & GUARD and np.all(np.isfinite(zn))
    # a finite reading: no guard
    assert not dc.step(**x)[2] & GUARD
    # an observer: a NaN reading keeps z (the estimates, so the torque stays finite), status 4
    u = _ur5()
    dc = discretize(u, limits={"torque": 200.0})
    x = _inputs(dc, SEED + 2)
    tau, zn, st = dc.step(**dict(x, y=np.full(6, np.nan)))
    assert st & GUARD and np.all(np.isfinite(tau)), (tau, st)
    np.testing.assert_array_equal(zn, x["z"])
    np.testing.assert_array_equal(tau, np.clip(_law(u, x)[0], -200, 200))


def test_ramp_scales_the_command_from_zero():
    d = _panda()
    dc = discretize(d, limits={"ramp": 0.5})
    for t, factor in ((0.0, 0.0), (0.1, 0.2), (0.25, 0.5), (0.5, 1.0), (2.0, 1.0)):
        x = dict(_inputs(dc, SEED + 3), t=t)
        tau, _, st = dc.step(**x)
        np.testing.assert_allclose(tau, factor * _law(d, x)[0], rtol=1e-15, atol=1e-15, err_msg=f"t = {t}")
        assert bool(st & RAMP) == (t < 0.5), (t, st)


def test_gravity_robot_subtracts_pinocchio_gravity():
    d = _panda()
    dc = discretize(d, limits={"gravity": "robot"})
    for trial in range(4):
        x = _inputs(dc, SEED + 10 + trial)
        g = _gravity(d.robot, x["y"])
        assert np.max(np.abs(g)) > 1.0  # gravity is not negligible at these configurations
        tau, _, st = dc.step(**x)
        np.testing.assert_allclose(tau, _law(d, x)[0] - g, rtol=0, atol=1e-10, err_msg=f"seed {SEED + 10 + trial}")
        assert st == 0
    # with an observer: g at the estimate qhat (z's first entries), not at the reading y
    u = _ur5()
    dc = discretize(u, limits={"gravity": "robot"})
    x = _inputs(dc, SEED + 20)
    g_hat = _gravity(u.robot, x["z"][:6])
    assert np.max(np.abs(g_hat - _gravity(u.robot, x["y"]))) > 1.0
    tau, zn, _ = dc.step(**x)
    np.testing.assert_allclose(tau, _law(u, x)[0] - g_hat, rtol=0, atol=1e-10)
    # the observer is fed the torque the robot applies: the command plus g(qhat), i.e. the law's here
    np.testing.assert_allclose(zn, _law(u, x)[1], rtol=0, atol=1e-12)


def test_targets_table_and_bad_input():
    f = TARGETS["franka"]
    assert f["rate"] == 1000.0 and f["torque_rate"] == 1000.0 and f["gravity"] == "robot"
    assert f["torque"] == [87.0] * 4 + [12.0] * 3
    assert TARGETS["ur"]["rate"] == 500.0 and TARGETS["ur"]["torque"] == [150.0] * 3 + [28.0] * 3
    assert TARGETS["generic"]["torque"] is None and TARGETS["generic"]["rate"] is None
    lim = resolve_limits(None, 7, target="franka")
    assert lim["torque"] == f["torque"] and lim["torque_rate"] == [1000.0] * 7 and lim["gravity"] == "robot"
    assert resolve_limits({"target": "franka", "gravity": "model"}, 7)["gravity"] == "model"  # keys override
    for bad, needle in [({"torque": [1.0, 2.0]}, "7 entries"), ({"torque": -1.0}, "> 0"), ({"torque_rate": 0}, "> 0"),
                        ({"ramp": -1}, "ramp"), ({"gravity": "none"}, "gravity"), ({"nan_guard": 1}, "nan_guard"),
                        ({"target": "kuka"}, "unknown target"), ({"torq": 1}, "unknown [limits] key")]:
        with pytest.raises(WorkbenchError, match=None) as e:
            discretize(_panda(), limits=bad)
        assert needle in str(e.value) and "\n" not in str(e.value), (bad, str(e.value))
    with pytest.raises(WorkbenchError, match="7 joints"):
        discretize(_ur5(), target="franka")
    with pytest.raises(WorkbenchError, match="unknown target"):
        wb.Design("panda", wb.controllers.pd_gravity(), limits={"target": "abb"})


# ---------------------------------------------------------------------------
def _cli(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "workbench.cli", *args], capture_output=True, text=True, env=env,
                          timeout=600, cwd=cwd)


@pytest.mark.parametrize("flags,needle", [
    (["--limits", "torque = [1, 2]"], "6 entries"),
    (["--limits", "torque = -5"], "> 0"),
    (["--limits", "torque_rate = 'x'"], "torque_rate"),
    (["--limits", "brake = true"], "unknown [limits] key"),
    (["--limits", "torque = "], "--limits"),
    (["--target", "kuka"], "kuka"),
    (["--target", "franka"], "7 joints"),
])
@pytest.mark.parametrize("command", ["codegen", "simulate"])
def test_cli_bad_limits_one_line_exit_2(tmp_path, command, flags, needle):
    out = tmp_path / "out"
    p = _cli(command, "--design", str(UR5), "--out", str(out), *flags)
    assert p.returncode == 2, p.stdout + p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0] and "Traceback" not in p.stderr, p.stderr
    assert not out.exists()


@needs_gcc
def test_generated_c_equals_the_vm(tmp_path):
    """The bundle's controller_step with limits, compiled by make and called through ctypes."""
    d = _ur5()
    lims = {"torque": 30.0, "torque_rate": 800.0, "ramp": 0.2, "gravity": "robot"}
    man = wb.codegen.generate_bundle(d.robot, tmp_path / "b", functions=["controller"], design=d, limits=lims)
    sec = man["controller_step"]
    assert list(sec["outputs"]) == ["tau", "z_next", "status"] and sec["outputs"]["status"] == 1
    assert sec["limits"]["torque"] == [30.0] * 6 and sec["status_bits"] == STATUS_BITS
    assert sec["z_layout"][-1] == [TAU_PREV, 6, sec["inputs"]["z"] - 6]
    assert json.loads((tmp_path / "b" / "functions.json").read_text())["controller_step"] == sec
    p = subprocess.run(["make", "CC=gcc", "libworkbench_gen.so", "deploy"], cwd=tmp_path / "b", capture_output=True,
                       text=True, timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    lib = ctypes.CDLL(str(tmp_path / "b" / "libworkbench_gen.so"))
    ll, D = ctypes.c_longlong, ctypes.POINTER(ctypes.c_double)
    sz = [ll() for _ in range(4)]
    lib.controller_step_work(*[ctypes.byref(v) for v in sz])
    sz = [max(1, v.value) for v in sz]
    assert lib.controller_step_n_out() == 3
    dc = d.discretize(limits=lims)
    for trial in range(6):
        seed = SEED + 40 + trial
        x = _inputs(dc, seed, scale=2.0)
        x["t"] = [0.05, 1.0, 1.0, 1.0, 1.0, 1.0][trial]
        x["z"][dc.nz_law:] = np.random.default_rng(seed).uniform(-40, 40, 6)
        if trial == 2:
            x["y"] = np.full(6, np.nan)
        if trial == 3:
            x["qr"] = np.full(6, np.inf)
        ins = [np.atleast_1d(np.asarray(x[k], dtype=float)).copy() for k in ("dt", "t", "y", "yd", "qr", "qrd", "qrdd",
                                                                              "z", "p")]
        tau, zn, st = np.zeros(6), np.zeros(dc.nz), np.zeros(1)
        arg = (D * sz[0])(*[a.ctypes.data_as(D) for a in ins])
        res = (D * sz[1])(tau.ctypes.data_as(D), zn.ctypes.data_as(D), st.ctypes.data_as(D))
        iw, w = (ll * sz[2])(), (ctypes.c_double * sz[3])()
        assert lib.controller_step(arg, res, iw, w, 0) == 0
        vt, vz, vs = dc.step(**x)
        assert int(st[0]) == vs, f"seed {seed}: C status {st[0]} vs VM {vs}"
        np.testing.assert_allclose(tau, vt, rtol=1e-13, atol=1e-12, err_msg=f"seed {seed}")
        np.testing.assert_allclose(zn, vz, rtol=1e-13, atol=1e-12, err_msg=f"seed {seed}")
        assert np.all(np.isfinite(tau)), f"seed {seed}"
        if trial in (2, 3):
            assert vs & GUARD, f"seed {seed}: {vs}"
    run = subprocess.run(["./deploy", "200"], cwd=tmp_path / "b", capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "safety layer: status != 0 at" in run.stdout, run.stdout + run.stderr


# ---------------------------------------------------------------------------
def _check_limited_samples(res, robot, L, r, dt, gravity_robot):
    """|command| <= L and |d command| <= r dt at every sample of a run (the command: tau_c, minus the
    robot's g(y_k) when it adds its own)."""
    TC, Y = res.samples["tau_c"], res.samples["y"]
    cmd = TC - np.array([_gravity(robot, y) for y in Y]) if gravity_robot else TC
    assert np.all(np.abs(cmd) <= L * (1 + 1e-12)), np.max(np.abs(cmd))
    dstep = np.abs(np.diff(np.vstack([np.zeros(cmd.shape[1]), cmd]), axis=0))
    assert np.all(dstep <= r * dt * (1 + 1e-9) + 1e-9), np.max(dstep - r * dt)
    return cmd


def test_sampled_run_with_franka_profile():
    # a fast move, stable at 1 kHz (a light wrist: small Kd there), asking for more than the Panda allows
    d = wb.Design("panda", wb.controllers.pd_gravity(Kp=[300.0] * 4 + [30.0] * 3, Kd=[30.0] * 4 + [1.0] * 3),
                  reference=wb.references.quintic(q0=[0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8],
                                                  q1=[0.6, 0.0, 0.4, -1.4, 0.3, 2.0, 0.4], t0=0.0, t1=0.2),
                  horizon=0.3, name="panda_franka")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        res = wb.simulate(d, limits={"target": "franka"})
        res2 = wb.simulate(d, limits={"target": "franka"}, sampling={"plant_solver": "adams"})
    msgs = [str(w.message) for w in caught if issubclass(w.category, LimitsWarning)]
    assert not [w for w in caught if issubclass(w.category, wb.sim.sampled.SampledDataWarning)]
    assert res.summary["sampling"]["rate"] == 1000.0 and res.summary["status"] == "ok"  # the profile's rate
    cmd = _check_limited_samples(res, d.robot, np.array(TARGETS["franka"]["torque"]), 1000.0, 1e-3, True)
    st = res.samples["status"].astype(int)
    assert res.summary["limits"]["rate_limited"] == int(np.sum(st & RATE != 0)) > 0
    assert any("target franka" in m and "rate limited" in m for m in msgs), msgs
    # the Python loop with CVODES sees the same commands
    assert np.max(np.abs(res2.samples["tau_c"] - res.samples["tau_c"])) < 1e-3
    np.testing.assert_array_equal(res2.samples["status"], res.samples["status"])
    # a run at another rate than the interface's is told so
    with pytest.warns(LimitsWarning, match="interface at 1000 Hz; this run samples at 500 Hz"):
        wb.simulate(d, limits={"target": "franka"}, sampling={"rate": 500.0})
    assert np.max(np.abs(cmd)) > 1.0


def test_sampled_run_with_limits_on_mujoco_equals_the_workbench_plant():
    q0, q1 = [0.0, -1.2, 1.0, -0.5, 0.3, 0.0], [0.5, -0.8, 1.4, -0.9, 0.6, 0.4]
    d = wb.Design("ur5", wb.controllers.pd_gravity(Kp=300.0, Kd=30.0),
                  reference=wb.references.quintic(q0=q0, q1=q1, t0=0.0, t1=0.3), horizon=0.4, q0=q0, name="ur5_lim",
                  limits={"torque": [60.0, 60.0, 40.0, 10.0, 10.0, 10.0], "torque_rate": 2000.0, "ramp": 0.02})
    acc = {"sampling": {"rate": 1000.0, "plant_solver": "bdf"}, "solver": {"abstol": 1e-12, "reltol": 1e-10}}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", LimitsWarning)
        own = wb.simulate(d, **acc)
        mj = wb.simulate(d, plant="mujoco", mujoco={"timestep": 1e-4, "integrator": "RK4"}, **acc)
    assert own.summary["status"] == mj.summary["status"] == "ok"
    L = np.array(d.limits["torque"])
    for res in (own, mj):
        _check_limited_samples(res, d.robot, L, 2000.0, 1e-3, False)
        assert res.summary["limits"]["saturated"] > 0 and res.summary["limits"]["ramping"] == 20
        assert res.samples["z"].shape[1] == 6  # safety.tau_prev (no observer)
    assert np.max(np.abs(mj.samples["tau_c"] - own.samples["tau_c"])) < 1e-4
    assert np.max(np.abs(mj.x["q"] - own.x["q"])) < 1e-6


def test_scenario_limits_table_and_simulate_cli(tmp_path):
    sc = tmp_path / "lim.toml"
    sc.write_text('robot = "ur5"\nhorizon = 0.1\n[controller]\nkind = "pd_gravity"\n'
                  '[limits]\ntorque = 40.0\ntorque_rate = 1500.0\ngravity = "robot"\n')
    from workbench.loop import scenarios as scn
    from workbench.loop.designs import design_from_scenario

    d = design_from_scenario(scn.validate(scn.load_scenario(str(sc))))
    assert d.limits == {"torque": 40.0, "torque_rate": 1500.0, "gravity": "robot"}
    assert d.discretize().limits["torque"] == [40.0] * 6
    out = tmp_path / "run"
    p = _cli("simulate", "--scenario", str(sc), "--out", str(out), "--no-figures", "--target", "ur")
    assert p.returncode == 0, p.stderr
    summ = json.loads((out / "summary.json").read_text())["summary"]
    assert summ["sampling"]["rate"] == 500.0 and summ["sampling"]["limits"]["target"] == "ur"
    assert (out / "samples.csv").read_text().splitlines()[0].endswith(",status")
    # --limits FILE.toml: its [limits] table, over the design's (a bundle with the merged table)
    lf = tmp_path / "robot_limits.toml"
    lf.write_text("[limits]\ntorque_rate = 900.0\nramp = 0.25\n")
    p = _cli("codegen", "--scenario", str(sc), "--out", str(tmp_path / "bundle"), "--limits", str(lf))
    assert p.returncode == 0, p.stderr
    lim = json.loads((tmp_path / "bundle" / "functions.json").read_text())["controller_step"]["limits"]
    assert lim["torque"] == [40.0] * 6 and lim["torque_rate"] == [900.0] * 6 and lim["ramp"] == 0.25, lim
    assert lim["gravity"] == "robot" and "safety layer" in p.stdout
    bad = tmp_path / "bad.toml"
    bad.write_text(sc.read_text().replace("torque = 40.0", "torque = [1.0, 2.0]"))
    p = _cli("simulate", "--scenario", str(bad), "--out", str(tmp_path / "r2"))
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1 and "6 entries" in p.stderr, p.stderr
    assert not (tmp_path / "r2").exists()


def test_rate_limits_see_the_robots_gravity():
    """About the reference only gravity = "robot" changes the loop: the command tau - g(q_c) plus the
    robot's g(y). Without an observer q_c = y and they cancel exactly; with one they do not."""
    p = _panda()
    a, b = p.rate_limits(samples=3), p.rate_limits(samples=3, limits={"gravity": "robot", "torque": 5.0})
    assert a["closed_loop"] == b["closed_loop"], (a["closed_loop"], b["closed_loop"])
    u = _ur5()
    a, c = u.rate_limits(samples=3), u.rate_limits(samples=3, limits={"torque": 5.0, "torque_rate": 10.0})
    assert a["closed_loop"] == c["closed_loop"]  # inactive about the reference
    r = u.rate_limits(samples=3, limits={"gravity": "robot"})
    assert r["closed_loop"] != a["closed_loop"] and r["observer"] == a["observer"], (r, a)
