"""A disturbance on the MuJoCo plant (workbench.sim.mujoco_plant): the design's own disturbance Function
(ClosedLoop.disturbance_fn, the one the workbench's plant calls) written to qfrc_applied by MuJoCo's control
callback at every evaluation of the dynamics; against the workbench's sampled plant (dopri5, tight tolerances)
with the convergence order of MuJoCo's integrator, its frame convention against MuJoCo's own mj_applyFT, the
Python loop and continuous joints, the sweep path; and the URDF joint damping, a drive term both plants apply."""
from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

import workbench as wb

mujoco = pytest.importorskip("mujoco")

from workbench.sim.mujoco_plant import MujocoPlantWarning, mujoco_model  # noqa: E402

Q0 = [0.0, -1.2, 1.0, -0.5, 0.3, 0.0]
Q1 = [0.5, -0.8, 1.4, -0.9, 0.6, 0.4]
#: The workbench's plant as the reference: the compiled loop's Dormand-Prince 5(4) at reltol 1e-11.
OWN = {"sampling": {"rate": 1000.0, "method": "rk4", "plant_solver": "dopri5"}, "solver": {"abstol": 1e-12, "reltol": 1e-11}}
SEED = 3


def _spring():
    """A joint-space disturbance of (t, q, qd) and three parameters."""
    return wb.Disturbance("spring", lambda c: -c.p["k"] * ca.sin(c.q) - c.p["b"] * c.qd + c.p["a"] * ca.cos(7.0 * c.t),
                          params={"k": wb.Param(5.0), "b": wb.Param(1.5), "a": wb.Param(2.0)}, target="joint")


DISTURBANCES = {
    "joint_spring": _spring,
    "tip_wrench": lambda: wb.disturbances.step(amplitude=[10.0, -5.0, 8.0, 0.5, -0.4, 0.3], t_on=0.0),
    "tip_sinusoid": lambda: wb.disturbances.sinusoid(amplitude=[20.0, -15.0, 10.0], phase=[0.0, 1.0, 2.0], omega=12.0),
}


def _ur5(disturbance=None, **kw):
    return wb.Design("ur5", wb.controllers.pd_gravity(Kp=80.0, Kd=15.0),
                     reference=wb.references.quintic(q0=Q0, q1=Q1, t0=0.0, t1=0.5), horizon=0.6, q0=Q0,
                     name="ur5_dist_mujoco", disturbance=disturbance, **kw)


def _dq(a, b):
    return float(np.max(np.abs(a.x["q"] - b.x["q"])))


@pytest.mark.parametrize("name", ["joint_spring", "tip_wrench"])
def test_disturbance_on_mujoco_converges_to_the_workbench_plant(name):
    """MuJoCo's RK4 with the disturbance evaluated at each stage is 4th order: halving the timestep divides the
    q difference by about 16 (asserted > 10, the asymptotic ratio is reached from 1 ms on), down to < 1e-9 rad
    at 0.25 ms; implicitfast is 1st order (ratio 2 +- 10 %). The disturbance moves the robot by > 1e-2 rad, so
    a plant without it, or with it held over a period, fails by orders of magnitude."""
    d = _ur5(DISTURBANCES[name]())
    own = wb.simulate(d, **OWN)
    assert own.summary["status"] == "ok"
    effect = _dq(own, wb.simulate(_ur5(), **OWN))
    assert effect > 1e-2, effect
    err = {}
    for integ, steps in (("RK4", (1e-3, 5e-4, 2.5e-4)), ("implicitfast", (5e-4, 2.5e-4))):
        for h in steps:
            mj = wb.simulate(d, plant="mujoco", mujoco={"timestep": h, "integrator": integ}, **OWN)
            assert mj.summary["status"] == "ok"
            err[integ, h] = _dq(mj, own)
    r1, r2 = err["RK4", 1e-3] / err["RK4", 5e-4], err["RK4", 5e-4] / err["RK4", 2.5e-4]
    assert r1 > 10 and r2 > 10 and err["RK4", 2.5e-4] < 1e-9, err
    r = err["implicitfast", 5e-4] / err["implicitfast", 2.5e-4]
    assert 1.8 < r < 2.2 and err["implicitfast", 2.5e-4] < 1e-2 * effect, err
    rec = mj.parameters["plant"]["disturbance"]
    assert rec["name"] == d.disturbance.name and rec["target"] == d.disturbance.target


def test_tip_force_frame_is_mujocos_own():
    """The generalized force of a tip wrench (world axes, at the tip frame's origin) is the one MuJoCo's own
    mj_applyFT computes from the same wrench, on seeded states: J^T F in the workbench's convention is
    MuJoCo's (independent of the workbench's Jacobian)."""
    import pinocchio as pin

    d = _ur5(DISTURBANCES["tip_wrench"]())
    cl = d.closed_loop()
    robot, plant = d.robot, mujoco_model(d.robot)
    m = plant.model
    md = mujoco.MjData(m)
    fr = robot.model.frames[robot.tip_id]
    body = int(m.jnt_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, robot.model.names[fr.parentJoint])])
    pdata = robot.model.createData()
    pd = cl.block_vector("disturbance")
    F = np.asarray(pd[:6], dtype=float)
    Q, V, _ = robot.random_state(SEED, 5)
    for k in range(5):
        q, v = np.asarray(Q[:, k], float), np.asarray(V[:, k], float)
        tau_ext = np.asarray(cl.disturbance_fn(1.0, q, v, pd)[0], dtype=float).ravel()
        plant.to_qpos(q, md.qpos)
        mujoco.mj_forward(m, md)
        pin.framesForwardKinematics(robot.model, pdata, q)
        point = np.asarray(pdata.oMf[robot.tip_id].translation, dtype=float)
        qfrc = np.zeros(m.nv)
        mujoco.mj_applyFT(m, md, F[:3].copy(), F[3:].copy(), point, body, qfrc)
        err = np.max(np.abs(qfrc[plant.vadr] - tau_ext))
        assert err < 1e-12 * max(1.0, np.max(np.abs(tau_ext))), f"seed {SEED}, state {k}: {err}"
        assert np.max(np.abs(tau_ext)) > 1.0


def test_python_loop_and_continuous_joints_with_a_disturbance():
    """The Python loop (backend="vm") applies the disturbance as the compiled loop does (same numbers), and on a
    robot with continuous joints (nq = 5, nv = 3: the disturbance reads the workbench's (cos, sin)) MuJoCo
    agrees with the workbench's plant."""
    d = _ur5(_spring(), sensor={"noise_std": 1e-4, "seed": 7})
    kw = {**OWN, "mujoco": {"timestep": 5e-4, "integrator": "RK4"}}
    c = wb.simulate(d, plant="mujoco", **kw)
    py = wb.simulate(d, plant="mujoco", backend="vm", **kw)
    assert c.parameters["plant"]["loop"].startswith("compiled C") and py.parameters["plant"]["loop"].startswith("python")
    assert _dq(c, py) < 1e-12 and np.max(np.abs(c.samples["tau"] - py.samples["tau"])) < 1e-9
    r = wb.load_robot(str(Path(__file__).parent / "data" / "continuous_arm.urdf"))
    assert r.nq == 5 and r.nv == 3
    q0 = [1.0, 0.0, 0.3, np.cos(3.0), np.sin(3.0)]
    dist = wb.disturbances.sinusoid(amplitude=[3.0, -2.0, 4.0], omega=9.0)
    dc = wb.Design(r, wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), reference=wb.references.sinusoid(amplitude=0.8, omega=3.0,
                   offset=[0.0, 0.3, 3.0]), horizon=0.3, q0=q0, name="continuous_dist", disturbance=dist)
    kwc = {**OWN, "sampling": {**OWN["sampling"], "rate": 5000.0}}
    own = wb.simulate(dc, **kwc)
    mj = wb.simulate(dc, plant="mujoco", mujoco={"timestep": 5e-5, "integrator": "RK4"}, **kwc)
    assert mj.parameters["plant"]["loop"].startswith("python")
    nod = wb.simulate(wb.Design(r, dc.controller, reference=dc.reference, horizon=0.3, q0=q0, name="continuous_nodist"), **kwc)
    assert own.summary["status"] == mj.summary["status"] == "ok"
    assert _dq(mj, own) < 1e-9 and _dq(own, nod) > 1e-3, (_dq(mj, own), _dq(own, nod))


def test_sweep_on_mujoco_with_a_disturbance():
    """wb.sweep(..., plant="mujoco") over a disturbance parameter: a row equals the single MuJoCo run at its
    point, and the disturbance's amplitude changes the rows."""
    d = _ur5(_spring(), sampling={"rate": 1000.0})
    amps = [0.0, 2.0, 6.0]
    sw = wb.sweep(d, grid={"disturbance.a": amps}, workers=1, plant="mujoco", worst=0)
    assert sw.table["status"].tolist() == ["ok"] * 3
    cols = [f"peak_abs_tau[{i}]" for i in range(6)]
    one = wb.simulate(d, plant="mujoco", disturbance={"a": 6.0})
    assert np.allclose(sw.table.iloc[2][cols].to_numpy(dtype=float), one.summary["peak_abs_tau"], rtol=1e-12, atol=0)
    tab = sw.table[cols].to_numpy(dtype=float)
    assert np.max(np.abs(tab[2] - tab[0])) > 1.0, tab


def test_urdf_damping_is_in_both_plants():
    """double_pendulum's URDF has joint damping 0.05 N m s/rad: a drive term of the robot (workbench.model.drive),
    MuJoCo's dof_damping and the workbench plant's viscous friction alike, so the two plants agree (RK4 accuracy,
    issue 28 part 5) with no warning; the same robot without drive terms differs."""
    c = wb.mujoco_check("double_pendulum")
    assert c["passes"] and c["urdf_passive"] == {"damping": [0.05, 0.05], "frictionloss": [0.0, 0.0]}
    assert c["drive"]["viscous"] == [0.05, 0.05] and c["passive_note"] is None
    assert wb.mujoco_check("ur5")["passive_note"] is None
    ctrl = wb.controllers.pd_gravity(Kp=2.0, Kd=0.3)  # M is about 1e-2 kg m^2: stable at 1 kHz
    ref = wb.references.sinusoid(amplitude=0.6, omega=4.0)
    base = {"reference": ref, "horizon": 1.0, "q0": [0.2, -0.3], "qd0": [2.0, -3.0]}
    d = wb.Design("double_pendulum", ctrl, name="dp_mujoco", **base)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", MujocoPlantWarning)
        mj = wb.simulate(d, plant="mujoco", mujoco={"timestep": 2.5e-4, "integrator": "RK4"}, **OWN)
    assert not any("damping" in w for w in mj.summary["warnings"])
    own = wb.simulate(d, **OWN)
    bare = wb.load_robot("double_pendulum").with_drive(None)
    undamped = wb.simulate(wb.Design(bare, ctrl, name="dp_undamped", **base), **OWN)
    assert _dq(mj, own) < 2e-9 and _dq(mj, undamped) > 1e-2, (_dq(mj, own), _dq(mj, undamped))  # RK4 at 0.25 ms: 5e-10
