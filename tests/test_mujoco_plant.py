"""MuJoCo as an independent plant (workbench.sim.mujoco_plant): MuJoCo's M and bias forces against the
model's on every loadable arm, the compiled controller_step on MuJoCo against the workbench's own
sampled-data run (PD + gravity, RK4 with a small step), a +15 % plant error on both plants,
a continuous-joint robot, the options and bad input (one line, exit 2)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import workbench as wb
from workbench.cli import cli
from workbench.errors import WorkbenchError
from workbench.sim.sampled import SampledDataWarning

pytest.importorskip("mujoco")

#: Robots MuJoCo's URDF importer refuses, with the reason (also in the README).
REFUSED = {
    "thesis-arm": "mass and inertia of moving bodies",  # point masses: zero rotational inertia
    "thesis-arm-horizontal": "mass and inertia of moving bodies",
    "finger_edu": "inertia must have positive eigenvalues",
}
SEED = 0


@pytest.mark.parametrize("name", wb.known_robots())
def test_check_on_every_loadable_arm(name):
    """MuJoCo's mj_fullM and qfrc_bias equal the workbench's M and h (seeded states) or the robot is refused in one line."""
    if name in REFUSED:
        with pytest.raises(WorkbenchError, match=REFUSED[name]) as ei:
            wb.mujoco_check(name)
        assert "\n" not in str(ei.value)
        return
    c = wb.mujoco_check(name, seed=SEED)
    assert c["max_rel_diff"] < 1e-12, f"{name}: seed {SEED}: {c['max_rel_diff']}"
    assert c["passes"] and len(c["states"]) == c["n"] == 8
    assert c["max_rel_diff"] == max(max(s["M_rel_diff"], s["h_rel_diff"]) for s in c["states"])
    assert sorted(c["joints"]) == sorted(wb.load_robot(name).joint_names)


def test_check_detects_a_different_model():
    """The check can fail: a robot whose nominal masses are changed ([nominal]) is not the URDF MuJoCo loads."""
    from workbench.loop.designs import apply_nominal
    from workbench.sim.mujoco_plant import MujocoPlant

    r = apply_nominal(wb.load_robot("ur5"), {"masses": [4.0, 9.0, 2.0, 1.5, 1.5, 0.2]})
    c = MujocoPlant(r).check(seed=SEED)
    assert not c["passes"] and c["max_rel_diff"] > 1e-3, f"seed {SEED}: {c['max_rel_diff']}"


Q0 = [0.0, -1.2, 1.0, -0.5, 0.3, 0.0]
Q1 = [0.5, -0.8, 1.4, -0.9, 0.6, 0.4]
ACCURATE = {"sampling": {"rate": 1000.0, "method": "rk4", "plant_solver": "bdf"}, "solver": {"abstol": 1e-12, "reltol": 1e-10}}
RK4 = {"timestep": 1e-4, "integrator": "RK4"}


def _ur5(**kw):
    """UR5 (zero joint damping and friction in its URDF): PD + gravity on a quintic move."""
    return wb.Design("ur5", wb.controllers.pd_gravity(Kp=80.0, Kd=15.0),
                     reference=wb.references.quintic(q0=Q0, q1=Q1, t0=0.0, t1=0.5), horizon=0.6, q0=Q0,
                     name="ur5_pd_mujoco", **kw)


def test_pd_gravity_on_mujoco_equals_the_workbench_run():
    d = _ur5()
    own = wb.simulate(d, **ACCURATE)
    mj = wb.simulate(d, plant="mujoco", mujoco=RK4, **ACCURATE)
    assert mj.summary["status"] == own.summary["status"] == "ok"
    assert mj.t.shape == own.t.shape and set(own.x) <= set(mj.x)
    for k in ("y", "yd", "tau", "tau_c", "z"):
        assert mj.samples[k].shape == own.samples[k].shape, k
    dq = np.max(np.abs(mj.x["q"] - own.x["q"]))
    dy = np.max(np.abs(mj.samples["y"] - own.samples["y"]))
    dtau = np.max(np.abs(mj.samples["tau"] - own.samples["tau"]))
    assert dq < 1e-7 and dy < 1e-7 and dtau < 1e-5, (dq, dy, dtau)
    # the move is not trivial: the robot travels and the torque is large
    assert np.max(np.abs(own.x["q"][-1] - own.x["q"][0])) > 0.3 and max(own.summary["peak_abs_tau"]) > 10
    rec = mj.parameters["plant"]
    assert rec["kind"] == "mujoco" and rec["integrator"] == "RK4" and rec["timestep"] == 1e-4
    assert rec["physics_steps_per_sample"] == 10 and rec["mujoco_version"] and rec["check"]["max_rel_diff"] < 1e-8
    assert rec["disturbance"] is None  # with one: tests/test_mujoco_disturbance.py
    # the default MuJoCo integrator (implicitfast, 0.5 ms) is close, not equal
    dflt = wb.simulate(d, plant="mujoco", **ACCURATE)
    assert dflt.parameters["plant"]["integrator"] == "implicitfast" and dflt.parameters["plant"]["timestep"] == 5e-4
    assert 1e-7 < np.max(np.abs(dflt.x["q"] - own.x["q"])) < 1e-2


@pytest.mark.parametrize("payload", [None, 0.8])
def test_plant_error_same_answer_on_both_plants(payload):
    """plant.theta = +15 % (and a payload) scales MuJoCo's bodies as the workbench's true plant."""
    d = _ur5(uncertainty=0.15, payload=payload)
    own = wb.simulate(d, **ACCURATE)
    mj = wb.simulate(d, plant="mujoco", mujoco=RK4, **ACCURATE)
    dq = np.max(np.abs(mj.x["q"] - own.x["q"]))
    assert dq < 1e-7, dq
    # and the error matters: the nominal MuJoCo plant is far from the +15 % one
    nominal = wb.simulate(_ur5(), plant="mujoco", mujoco=RK4, **ACCURATE)
    assert np.max(np.abs(nominal.x["q"] - own.x["q"])) > 100 * max(dq, 1e-9)


def test_continuous_joints_are_mapped():
    """tests/data/continuous_arm.urdf (joints 1 and 3 continuous, nq = 5, nv = 3): the workbench's (cos, sin)
    is MuJoCo's hinge angle, read back as (cos, sin); a move past pi on a continuous joint."""
    r = wb.load_robot(str(Path(__file__).parent / "data" / "continuous_arm.urdf"))
    assert r.nq == 5 and r.nv == 3
    q0 = [1.0, 0.0, 0.3, np.cos(3.0), np.sin(3.0)]  # joint 3 near pi: its reference 3 + 0.8 sin(3 t) wraps
    ref = wb.references.sinusoid(amplitude=0.8, omega=3.0, offset=[0.0, 0.3, 3.0])
    d = wb.Design(r, wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), reference=ref, horizon=0.5, q0=q0,
                  name="continuous_mujoco")
    kw = {**ACCURATE, "sampling": {**ACCURATE["sampling"], "rate": 5000.0}}  # the loop is stable below 0.8 ms
    own = wb.simulate(d, **kw)
    mj = wb.simulate(d, plant="mujoco", mujoco={"timestep": 2.5e-5, "integrator": "RK4"}, **kw)
    assert own.summary["status"] == "ok"
    assert mj.summary["status"] == "ok"
    assert mj.x["q"].shape[1] == 5
    dq = np.max(np.abs(mj.x["q"] - own.x["q"]))
    assert dq < 1e-7, dq
    crossed = []
    for j in r.symbolic().kinematics.joints:
        if j.kind == "continuous":
            c, s = mj.x["q"][:, j.idx_q], mj.x["q"][:, j.idx_q + 1]
            assert np.allclose(c**2 + s**2, 1.0, atol=1e-12)
            crossed.append(bool(np.max(np.abs(np.unwrap(np.arctan2(s, c)))) > np.pi))
    assert any(crossed), "no continuous joint crossed the +-pi seam: the test does not test the wrap"


def test_joint_damping_kept_and_options_added():
    """The URDF's joint damping is MuJoCo's; mujoco={"damping": ...} adds to it, and it acts."""
    d = _ur5()
    a = wb.simulate(d, plant="mujoco", mujoco=RK4, **ACCURATE)
    b = wb.simulate(d, plant="mujoco", mujoco={**RK4, "damping": 2.0, "armature": 0.01}, **ACCURATE)
    assert b.parameters["plant"]["damping"] == [2.0] * 6 and b.parameters["plant"]["urdf_damping"] == [0.0] * 6
    assert np.max(np.abs(a.x["q"] - b.x["q"])) > 1e-4
    p = wb.simulate(wb.Design("panda", wb.controllers.pd_gravity(Kp=60.0, Kd=12.0), horizon=0.05, name="panda_mj"),
                    plant="mujoco")
    assert p.parameters["plant"]["urdf_damping"] == [0.003] * 7


@pytest.mark.parametrize("kw, msg", [
    ({"sampling": {"rate": 300.0}}, "not a whole number of MuJoCo steps"),
    ({"mujoco": {"timestep": 3e-4}}, "not a whole number of MuJoCo steps"),
    ({"mujoco": {"bogus": 1}}, "unknown [mujoco] key(s) bogus"),
    ({"mujoco": {"integrator": "leapfrog"}}, "mujoco.integrator"),
    ({"mujoco": {"damping": [1.0, 2.0]}}, "one per joint"),
])
def test_bad_options_refused(kw, msg):
    with pytest.raises(WorkbenchError) as ei:
        wb.simulate(_ur5(), plant="mujoco", **kw)
    assert msg in str(ei.value) and "\n" not in str(ei.value)


def test_refused_robot_and_mujoco_options_without_mujoco_plant():
    d = wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), horizon=0.1, name="arm")
    with pytest.raises(WorkbenchError, match="MuJoCo refuses the URDF of robot 'thesis-arm'"):
        wb.simulate(d, plant="mujoco")
    with pytest.raises(WorkbenchError, match="for plant 'mujoco'"):
        wb.simulate(d, mujoco={"timestep": 1e-4})
    with pytest.raises(WorkbenchError, match="plant kind"):
        wb.simulate(d, plant="bullet")


SCENARIO = """
title = "mujoco"
robot = "ur5"
horizon = 0.05
[controller]
kind = "pd_gravity"
[plant]
kind = "mujoco"
{extra}
"""


@pytest.mark.parametrize("extra, flags, msg", [
    ("", ["--rate", "300"], "not a whole number of MuJoCo steps"),
    ("[mujoco]\nbogus = 1", [], "unknown [mujoco] key(s) bogus"),
    ("[mujoco]\nintegrator = \"leapfrog\"", [], "mujoco.integrator"),
])
def test_cli_bad_input_one_line_exit_2(tmp_path, extra, flags, msg):
    f = tmp_path / "s.toml"
    f.write_text(SCENARIO.format(extra=extra))
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["simulate", "--scenario", str(f), "--out", str(out)] + flags)
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and msg in lines[0], r.output
    assert not out.exists()


def test_cli_plant_flag_and_toml_table(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SCENARIO.replace('kind = "mujoco"\n', "").format(extra='[mujoco]\nintegrator = "RK4"\ntimestep = 0.0005'))
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["simulate", "--scenario", str(f), "--out", str(out), "--plant", "mujoco", "--rate", "1000"])
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    assert s["parameters"]["plant"]["integrator"] == "RK4" and s["parameters"]["plant"]["physics_steps_per_sample"] == 2
    assert s["summary"]["status"] == "ok" and (out / "samples.csv").is_file()
    r = CliRunner().invoke(cli, ["derive", "--robot", "ur5", "--mujoco", "--no-closed-forms"])
    assert r.exit_code == 0 and "MuJoCo" in r.output and "passes" in r.output, r.output


SENSOR = {"noise_std": 1e-4, "velocity_noise_std": 1e-3, "seed": 7}
ACTUATOR = {"u_max": [40.0, 40.0, 30.0, 10.0, 10.0, 10.0], "rate_limit": 2000.0}


def test_sensor_delay_actuator_as_in_sampled_runs():
    """The sensor noise (seeded), the delay and the actuator limits are the sampled-data run's: MuJoCo and the
    workbench's plant see the same readings and apply the same torques."""
    d = _ur5()
    kw = {**ACCURATE, "sampling": {**ACCURATE["sampling"], "delay": 1}, "sensor": SENSOR, "actuator": ACTUATOR}
    own = wb.simulate(d, **kw)
    mj = wb.simulate(d, plant="mujoco", mujoco=RK4, **kw)
    assert own.summary["saturated_fraction"] > 0.01, "the actuator limits are not exercised"
    noise = own.samples["y"] - own.x["q"][np.searchsorted(own.t, own.samples["t"] - 1e-12)]
    assert np.std(noise) > 5e-5, "seed 7: no noise in the readings"
    for k in ("y", "yd", "tau"):
        diff = np.max(np.abs(mj.samples[k] - own.samples[k]))
        assert diff < 1e-5, (k, diff)
    assert mj.parameters["sensor"] == own.parameters["sensor"] and mj.parameters["actuator"] == own.parameters["actuator"]


def test_compiled_loop_equals_the_python_loop():
    """workbench.sim.mujoco_loop (C) and the Python loop (backend="vm") compute the same run, with quantization,
    noise, delay and actuator limits."""
    d = _ur5()
    kw = {"sampling": {"rate": 1000.0, "method": "rk4", "delay": 1}, "sensor": {**SENSOR, "encoder_counts": 2**16},
          "actuator": ACTUATOR}
    c = wb.simulate(d, plant="mujoco", **kw)
    py = wb.simulate(d, plant="mujoco", backend="vm", **kw)
    assert c.parameters["plant"]["loop"].startswith("compiled C") and py.parameters["plant"]["loop"].startswith("python")
    for k in ("y", "yd", "tau", "tau_c"):
        assert np.max(np.abs(c.samples[k] - py.samples[k])) < 1e-9, k
    assert np.max(np.abs(c.x["q"] - py.x["q"])) < 1e-9


@pytest.mark.parametrize("backend", ["auto", "vm"])
def test_divergence_has_a_status(backend, tmp_path, monkeypatch):
    """An unstable rate diverges on MuJoCo too: the status says where and why (MuJoCo's own words), the rest
    is NaN, and MuJoCo writes no MUJOCO_LOG.TXT into the working directory."""
    monkeypatch.chdir(tmp_path)
    d = wb.Design("panda", wb.controllers.pd_gravity(Kp=60.0, Kd=12.0), horizon=0.5, name="panda_fast")
    with pytest.warns(SampledDataWarning, match="unstable"):
        res = wb.simulate(d, plant="mujoco", sampling={"rate": 250.0, "method": "euler"}, backend=backend)
    st = res.summary["status"]
    assert st.startswith("diverged at t = "), st
    assert np.isnan(res.x["q"][-1]).all() and np.isnan(res.samples["tau"][-1]).all()
    assert "MuJoCo: " in st and list(tmp_path.iterdir()) == []


def test_sweep_on_mujoco_serial_and_local_workers_agree():
    """wb.sweep(..., plant="mujoco"): local worker processes (one MuJoCo model each, forked) give the serial
    table, and a row equals the single wb.simulate on MuJoCo at its point."""
    d = _ur5(sampling={"rate": 1000.0})
    thetas = [0.0, 0.15, -0.1, 0.3]
    a = wb.sweep(d, grid={"plant.theta": thetas}, workers=1, plant="mujoco", worst=1)
    b = wb.sweep(d, grid={"plant.theta": thetas}, workers=2, plant="mujoco", worst=1)
    cols = [c for c in a.table.columns if c.startswith(("peak_abs_tau", "rms_tracking_error"))]
    assert a.table["status"].tolist() == ["ok"] * 4
    assert np.array_equal(a.table[cols].to_numpy(), b.table[cols].to_numpy())
    one = wb.simulate(d, plant={"kind": "mujoco", "theta": 0.15})
    row = a.table.iloc[1]
    assert np.allclose([row[f"peak_abs_tau[{i}]"] for i in range(6)], one.summary["peak_abs_tau"], rtol=1e-12, atol=0)
    own = wb.sweep(d, grid={"plant.theta": thetas}, workers=1, worst=0)
    assert not np.array_equal(own.table[cols].to_numpy(), a.table[cols].to_numpy()), "the sweep did not run on MuJoCo"


def test_design_report_shows_the_mujoco_run():
    """workbench report --design: the deployment run on MuJoCo against the same loop on the workbench's plant and
    the continuous ideal (largest joint difference, peak torque), recomputed here by wb.simulate."""
    import warnings

    from workbench.report import design as dr
    from workbench.report import Table

    d = _ur5()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        s = dr.simulation_section(d, quick=True)
    t = next(b for b in s.blocks if isinstance(b, Table) and b.name == "design-mujoco")
    assert [r[-1] for r in t.rows] == ["ok"] * 3 and t.rows[0][0].startswith("MuJoCo ")
    kw = {"horizon": d.horizon, "sampling": {"rate": dr.DEPLOY_RATE, "method": dr.DEPLOY_METHOD}, "sensor": dict(dr.DEPLOY_SENSOR)}
    mj = wb.simulate(d, plant="mujoco", **kw)
    own = wb.simulate(d, **kw)
    want = np.max(np.abs(own.x["q"] - mj.x["q"]))
    got = s.data["design-mujoco-run"]["runs"]
    assert got["sampled"]["max_abs_q_difference"] == pytest.approx(want, rel=2e-3)
    assert got["mujoco"]["peak_abs_tau"] == pytest.approx(np.max(np.abs(mj.x["tau"]), axis=0), rel=1e-3)
    d2 = wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=50.0, Kd=10.0), horizon=0.2, name="arm_mj")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        t2 = next(b for b in dr.simulation_section(d2, quick=True).blocks if isinstance(b, Table) and b.name == "design-mujoco")
    assert len(t2.rows) == 1 and "not run: MuJoCo refuses the URDF of robot 'thesis-arm'" in t2.rows[0][-1]


def test_mujoco_missing_is_one_line(monkeypatch):
    """Without the mujoco package: one line saying how to install it."""
    import sys

    from workbench.sim.mujoco_plant import MujocoPlant

    monkeypatch.setitem(sys.modules, "mujoco", None)  # import mujoco raises ImportError
    with pytest.raises(WorkbenchError, match="MuJoCo is not installed: pip install mujoco") as ei:
        MujocoPlant(wb.load_robot("ur5"))
    assert "\n" not in str(ei.value)
