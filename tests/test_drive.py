"""Drive terms (workbench.model.drive) in the model, the regressor, the generated C and both plants, and a
true plant that is another robot (plant_robot): against Pinocchio's armature (crba, rnea, aba), MuJoCo's M
with armature (mj_fullM) and its damping/frictionloss, closed forms and finite differences."""
from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest

import workbench as wb
from workbench.errors import WorkbenchError
from workbench.model.drive import Drive, drive_from

SEED = 29
DRIVE = {"armature": [0.3, 0.3, 0.2, 0.05, 0.05, 0.05], "viscous": [2.0, 2.0, 1.5, 0.3, 0.3, 0.3],
         "coulomb": [1.0, 1.2, 0.8, 0.2, 0.2, 0.1], "offset": [0.1, -0.2, 0.05, 0.0, 0.01, 0.0]}


@pytest.fixture(scope="module")
def ur5d():
    return wb.load_robot("ur5", drive=DRIVE)


def _sym_matrix(M):
    return np.triu(M) + np.triu(M, 1).T


def test_model_against_pinocchio_armature(ur5d):
    """M, tau, aba, Minv and dtau/da with the armature equal Pinocchio's on model.armature; friction is in none."""
    import pinocchio as pin

    m = ur5d.model
    assert np.array_equal(m.armature, DRIVE["armature"]) and np.array_equal(m.damping, DRIVE["viscous"])
    d = m.createData()
    sym = ur5d.symbolic()
    Q, V, A = ur5d.random_state(SEED, 10)
    rng = np.random.default_rng(SEED)
    for k in range(10):
        q, v, a = Q[:, k], V[:, k], A[:, k]
        tau = rng.uniform(-5, 5, 6)
        M = _sym_matrix(pin.crba(m, d, q))
        assert np.allclose(np.asarray(sym.M(q)), M, rtol=0, atol=1e-12), (SEED, k)
        assert np.allclose(np.asarray(sym.tau(q, v, a)).ravel(), pin.rnea(m, d, q, v, a), atol=1e-11), (SEED, k)
        assert np.allclose(np.asarray(sym.aba(q, v, tau)).ravel(), pin.aba(m, d, q, v, tau), atol=1e-10), (SEED, k)
        assert np.allclose(np.asarray(sym.Minv(q)), np.linalg.inv(M), atol=1e-10), (SEED, k)
        assert np.allclose(np.asarray(sym.rnea_derivatives(q, v, a)[2]), M, atol=1e-12), (SEED, k)
    bare = wb.load_robot("ur5")
    q = Q[:, 0]
    assert np.allclose(np.asarray(sym.M(q)) - np.asarray(bare.symbolic().M(q)), np.diag(DRIVE["armature"]), atol=1e-12)
    assert np.allclose(np.asarray(sym.h(q, V[:, 0])), np.asarray(bare.symbolic().h(q, V[:, 0])), atol=1e-12)


def test_friction_function_closed_form(ur5d):
    sym = ur5d.symbolic()
    v = np.random.default_rng(SEED).uniform(-1, 1, 6)
    vs = ur5d.drive.coulomb_velocity
    want = np.multiply(DRIVE["viscous"], v) + np.multiply(DRIVE["coulomb"], np.tanh(v / vs)) + DRIVE["offset"]
    assert np.allclose(np.asarray(sym.friction(v)).ravel(), want, rtol=1e-14, atol=1e-14), SEED
    assert np.allclose(ur5d.drive.friction(v), want, rtol=1e-14, atol=1e-14), SEED


def test_regressor_drive_columns(ur5d):
    """Y pi = tau + friction(v), Ysl pi = M ar + C vr + g + friction(v); each drive column is the finite
    difference of tau + friction in its drive value (exact: linear), and the names say which."""
    sym = ur5d.symbolic()
    assert sym.drive_terms == ("Ia", "Fv", "Fc", "Fo") and sym.np == 60 + 24
    assert sym.pi_names[60] == "shoulder_pan_joint.Ia" and sym.pi_names[-1] == "wrist_3_joint.Fo"
    Q, V, A = ur5d.random_state(SEED, 3)
    for k in range(3):
        q, v, a = Q[:, k], V[:, k], A[:, k]
        full = np.asarray(sym.tau(q, v, a)).ravel() + np.asarray(sym.friction(v)).ravel()
        Y = np.asarray(sym.Y(q, v, a))
        assert np.allclose(Y @ sym.pi, full, atol=1e-11), (SEED, k)
        vr, ar = np.cos(q), np.sin(q)
        M, C, g = np.asarray(sym.M(q)), np.asarray(sym.C(q, v)), np.asarray(sym.g(q)).ravel()
        sl = M @ ar + C @ vr + g + np.asarray(sym.friction(v)).ravel()
        assert np.allclose(np.asarray(sym.Ysl(q, v, vr, ar)) @ sym.pi, sl, atol=1e-11), (SEED, k)
    q, v, a = Q[:, 0], V[:, 0], A[:, 0]
    Y = np.asarray(sym.Y(q, v, a))
    h = 1e-3
    for t, key in (("Ia", "armature"), ("Fv", "viscous"), ("Fc", "coulomb"), ("Fo", "offset")):
        for j in (0, 4):
            vals = np.array(DRIVE[key], float)
            vals[j] += h
            r2 = ur5d.with_drive({key: vals})
            s2 = r2.symbolic()
            f2 = np.asarray(s2.tau(q, v, a)).ravel() + np.asarray(s2.friction(v)).ravel()
            f1 = np.asarray(sym.tau(q, v, a)).ravel() + np.asarray(sym.friction(v)).ravel()
            col = sym.pi_names.index(f"{ur5d.joint_names[j]}.{t}")
            assert np.allclose((f2 - f1) / h, Y[:, col], atol=1e-8), (SEED, t, j)


def test_base_parameters_group_the_armature():
    """UR5: the armature columns of joints 1 and 2 equal a rigid column of their own link (joint 1's axis is fixed
    and vertical: Izz_1's column is qdd_1; likewise Iyy_2's), so they join those base parameters; the other four
    armatures and the six viscous terms stand alone: 36 + 4 + 6 base parameters."""
    r = wb.load_robot("ur5", drive={"armature": 0.1, "viscous": 1.0})
    b = r.symbolic().base
    izz1 = [n for n in b.names if n.startswith("shoulder_pan_joint.Izz")][0]
    iyy2 = [n for n in b.names if n.startswith("shoulder_lift_joint.Iyy")][0]
    assert izz1.endswith("+1*shoulder_pan_joint.Ia") and iyy2.endswith("+1*shoulder_lift_joint.Ia")
    assert wb.load_robot("ur5").symbolic().base.rank == 36 and b.rank == 36 + 4 + 6
    assert sum(n.startswith("wrist_3_joint.Fv") for n in b.names) == 1


def test_without_drive_terms_nothing_changes():
    """A robot with its drive terms removed builds the same Functions (same instruction counts and values)."""
    r = wb.load_robot("ur5")
    z = r.with_drive(None)
    assert r.drive.terms == () and z.drive.same(r.drive)
    s1, s2 = r.symbolic(), z.symbolic()
    Q, V, A = r.random_state(SEED, 1)
    for name in ("M", "h", "tau", "Y", "aba", "Minv"):
        f1, f2 = getattr(s1, name), getattr(s2, name)
        assert f1.n_instructions() == f2.n_instructions(), name
    assert np.array_equal(np.asarray(s1.Y(Q, V, A)), np.asarray(s2.Y(Q, V, A)))
    assert s1.np == 60 and len(s1.pi) == 60


def test_drive_table_errors():
    with pytest.raises(WorkbenchError, match="unknown key"):
        wb.load_robot("ur5", drive={"stiction": 1.0})
    with pytest.raises(WorkbenchError, match="one per joint"):
        wb.load_robot("ur5", drive={"viscous": [1.0, 2.0]})
    with pytest.raises(WorkbenchError, match=">= 0"):
        wb.load_robot("ur5", drive={"coulomb": -1.0})
    with pytest.raises(WorkbenchError, match="coulomb_velocity"):
        wb.load_robot("ur5", drive={"coulomb_velocity": 0.0})
    with pytest.raises(WorkbenchError, match="name the same term"):
        drive_from({"damping": 1.0, "viscous": 1.0}, 6)
    d = drive_from({"damping": 0.5}, 2, Drive.zero(2))
    assert d.terms == ("Fv",) and np.array_equal(d.viscous, [0.5, 0.5])
    # the URDF's <dynamics damping> is the default, a table key replaces it
    r = wb.load_robot("double_pendulum", drive={"armature": 0.01})
    assert np.allclose(r.drive.viscous, 0.05) and np.allclose(r.drive.armature, 0.01)


def test_generated_c(ur5d):
    """The bundle's C of a robot with drive terms: mass_matrix with the armature, forward_dynamics, friction."""
    from workbench.codegen import compiled
    from workbench.codegen.functions import model_functions

    funs = model_functions(ur5d)
    assert "friction" in funs and "friction" not in model_functions("ur5")
    sym = ur5d.symbolic()
    Q, V, _ = ur5d.random_state(SEED, 1)
    q, v = Q[:, 0], V[:, 0]
    tau = np.ones(6)
    for name, ref, args in (("mass_matrix", sym.M, (q,)), ("forward_dynamics", sym.aba, (q, v, tau)),
                            ("friction", sym.friction, (v,))):
        c = compiled(funs[name], progress=False, jacobian=False)
        assert np.allclose(np.asarray(c(*args)), np.asarray(ref(*args)), rtol=1e-13, atol=1e-13), name


def test_per_joint_coulomb_velocity():
    """coulomb_velocity per joint (0: sign) in Drive.friction, the symbolic friction and Y's Coulomb column,
    the generated C and the plant's right-hand side, against the closed form; a number still broadcasts."""
    from workbench.codegen import compiled
    from workbench.codegen.functions import model_functions

    d = drive_from({"coulomb_velocity": 0.1}, 3)
    assert np.array_equal(d.coulomb_velocity, [0.1] * 3) and d.as_dict()["coulomb_velocity"] == 0.1
    vs = np.array([0.05, 0.1, 0.0, 0.02, 0.05, 0.2])
    r = wb.load_robot("ur5", drive={"coulomb": DRIVE["coulomb"], "viscous": 0.5, "coulomb_velocity": vs.tolist()})
    assert np.array_equal(r.drive.coulomb_velocity, vs) and r.drive.as_dict()["coulomb_velocity"] == vs.tolist()
    rng = np.random.default_rng(SEED)
    v = rng.uniform(-0.3, 0.3, 6)
    shape = np.where(vs > 0, np.tanh(v / np.where(vs > 0, vs, 1.0)), np.sign(v))
    want = 0.5 * v + np.multiply(DRIVE["coulomb"], shape)
    sym = r.symbolic()
    assert np.allclose(np.asarray(sym.friction(v)).ravel(), want, rtol=1e-14, atol=1e-14), SEED
    assert np.allclose(r.drive.friction(v), want, rtol=1e-14, atol=1e-14), SEED
    q, _, a = r.random_state(SEED, 1)
    Y = np.asarray(sym.Y(q[:, 0], v, a[:, 0]))
    i = sym.pi_names.index("shoulder_pan_joint.Fc")
    assert np.allclose(np.diag(Y[:, i:i + 6]), shape, rtol=1e-14, atol=1e-14), SEED
    c = compiled(model_functions(r)["friction"], progress=False, jacobian=False)
    assert np.allclose(np.asarray(c(v)).ravel(), want, rtol=1e-13, atol=1e-13), SEED
    # the plant: qdd = M^-1 (tau - friction(qd) - h) at a seeded state
    cl = _ur5_design(r).closed_loop()
    x = np.concatenate([q[:, 0], v, np.zeros(cl.nx - 12)])
    tau = np.asarray(cl.outputs(0.1, x, cl.p0)[0]).ravel()
    qdd = np.asarray(cl.rhs(0.1, x, cl.p0)).ravel()[6:12]
    ref = np.linalg.solve(np.asarray(sym.M(q[:, 0])), tau - want - np.asarray(sym.h(q[:, 0], v)).ravel())
    assert np.allclose(qdd, ref, rtol=1e-10, atol=1e-10), SEED
    for bad in (0.0, -0.1, [0.1, -0.1, 0, 0, 0, 0], [0.1, 0.1]):
        with pytest.raises(WorkbenchError, match="coulomb_velocity"):
            wb.load_robot("ur5", drive={"coulomb_velocity": bad})


# ---------------------------------------------------------------------------
# both plants
# ---------------------------------------------------------------------------
def test_mujoco_mass_matrix_with_armature(ur5d):
    """mujoco_check compares mj_fullM with M: with the armature in both it passes; MuJoCo's dofs carry the drive."""
    pytest.importorskip("mujoco")
    r = ur5d.with_drive({"offset": 0.0, "coulomb": 0.0})
    c = wb.mujoco_check(r)
    assert c["passes"] and c["M_max_rel_diff"] < 1e-12, c["max_rel_diff"]
    from workbench.sim.mujoco_plant import mujoco_model

    pl = mujoco_model(r)
    assert np.array_equal(pl.model.dof_armature[pl.vadr], DRIVE["armature"])
    assert np.array_equal(pl.model.dof_damping[pl.vadr], DRIVE["viscous"])
    assert np.max(mujoco_model(wb.load_robot("ur5")).model.dof_armature) == 0.0


def _ur5_design(robot, **kw):
    return wb.Design(robot, wb.controllers.computed_torque(Kp=100.0, Kd=20.0), horizon=1.0, name="ur5_drive",
                     reference=wb.references.sinusoid(amplitude=0.3, omega=2.0, offset=[0.0, -1.2, 1.4, -1.6, -1.57, 0.0]),
                     **kw)


def test_plants_agree_with_armature_and_damping(ur5d):
    """Issue 28 part 5: on a robot with armature and viscous friction the workbench's sampled plant and MuJoCo
    (RK4 at 0.1 ms) give the same run; the drive terms matter (the bare robot's run differs)."""
    pytest.importorskip("mujoco")
    r = ur5d.with_drive({"offset": 0.0, "coulomb": 0.0})
    d = _ur5_design(r)
    own = wb.simulate(d, sampling={"rate": 1000.0})
    mj = wb.simulate(d, sampling={"rate": 1000.0}, plant="mujoco", mujoco={"integrator": "RK4", "timestep": 1e-4})
    bare = wb.simulate(_ur5_design(wb.load_robot("ur5")), sampling={"rate": 1000.0})
    dq = np.max(np.abs(own.x["q"] - mj.x["q"]))
    assert dq < 1e-10, dq
    assert np.max(np.abs(own.x["q"] - bare.x["q"])) > 1e-3
    assert mj.parameters["plant"]["drive"]["armature"] == DRIVE["armature"]


def test_plants_agree_with_offset(ur5d):
    """A drive offset on MuJoCo is a constant joint force (a bias actuator, -Fo): its run equals the
    workbench's sampled plant's (RK4 at 0.1 ms) with armature, viscous friction and the offset; without the
    offset the run differs."""
    pytest.importorskip("mujoco")
    r = ur5d.with_drive({"coulomb": 0.0})
    assert r.drive.terms == ("Ia", "Fv", "Fo")
    d = _ur5_design(r)
    own = wb.simulate(d, sampling={"rate": 1000.0})
    mj = wb.simulate(d, sampling={"rate": 1000.0}, plant="mujoco", mujoco={"integrator": "RK4", "timestep": 1e-4})
    none = wb.simulate(d, sampling={"rate": 1000.0}, plant="mujoco", mujoco={"integrator": "RK4", "timestep": 1e-4},
                       plant_robot=r.with_drive({"offset": 0.0}))
    dq = np.max(np.abs(own.x["q"] - mj.x["q"]))
    assert dq < 1e-10, dq
    assert np.max(np.abs(mj.x["q"] - none.x["q"])) > 1e-4
    assert mj.parameters["plant"]["drive"]["offset"] == DRIVE["offset"] and "bias actuator" in mj.parameters["plant"]["offset"]


def test_coulomb_agrees_where_saturated(ur5d):
    """MuJoCo's frictionloss is a soft constraint at the acceleration level; the workbench's plant is
    Fc tanh(qd / vs). Where MuJoCo's friction is saturated against the motion (qfrc_constraint = -Fc sign(qd),
    |qd| >= 20 vs so tanh is 1 to 1e-17) the accelerations agree to rounding; at states where a large applied
    torque already reverses a joint, MuJoCo's constraint force flips and the two differ (counted, not hidden)."""
    mujoco = pytest.importorskip("mujoco")
    r = ur5d.with_drive({"offset": 0.0})
    from workbench.sim.mujoco_plant import mujoco_model

    pl = mujoco_model(r)
    m = pl.model
    d = mujoco.MjData(m)
    sym = r.symbolic()
    rng = np.random.default_rng(SEED)
    vs, fc = r.drive.coulomb_velocity, np.asarray(DRIVE["coulomb"])
    agree = other = 0
    for k in range(30):
        q = rng.uniform(-np.pi, np.pi, 6)
        v = rng.choice([-1, 1], 6) * rng.uniform(20 * vs, 2.0, 6)
        tau = rng.uniform(-10, 10, 6)
        d.qpos[:], d.qvel[:], d.qfrc_applied[:] = q, v, tau
        mujoco.mj_forward(m, d)
        own = np.asarray(sym.aba(q, v, tau - np.asarray(sym.friction(v)).ravel())).ravel()
        err = np.max(np.abs(d.qacc - own)) / np.max(np.abs(own))
        if np.allclose(d.qfrc_constraint, -fc * np.sign(v), rtol=0, atol=1e-12):
            assert err < 1e-12, (SEED, k, err)
            agree += 1
        else:
            assert err > 1e-6, (SEED, k, err)
            other += 1
    assert agree >= 20, (SEED, agree, other)
    d.qpos[:], d.qvel[:], d.qfrc_applied[:] = 0.0, 0.0, 0.0
    mujoco.mj_forward(m, d)
    rest = np.asarray(sym.aba(np.zeros(6), np.zeros(6), np.zeros(6))).ravel()
    assert np.max(np.abs(d.qacc)) < np.max(np.abs(rest)), "at rest MuJoCo's friction sticks; the smooth form does not"


# ---------------------------------------------------------------------------
# plant_robot
# ---------------------------------------------------------------------------
def _heavier_urdf(tmp_path, factor=1.5):
    src = wb.load_robot("double_pendulum").urdf.read_text()
    text = re.sub(r'(<link\s+name="link2">.*?<mass\s+value=")([0-9.Ee+-]+)',
                  lambda m_: m_.group(1) + repr(float(m_.group(2)) * factor), src, count=1, flags=re.S)
    assert text != src
    p = tmp_path / "double_pendulum_heavy.urdf"
    p.write_text(text)
    return p


def _pd():
    """A controller that uses no model: the same law on any robot."""
    return wb.Controller("pd", lambda c: c.p["Kp"] * c.e + c.p["Kd"] * c.ed,
                         params={"Kp": wb.Param(2.0, lo=0, size="n"), "Kd": wb.Param(0.3, lo=0, size="n")})


def _dp(robot, **kw):
    return wb.Design(robot, _pd(), reference=wb.references.sinusoid(amplitude=0.6, omega=4.0), horizon=1.0,
                     q0=[0.2, -0.3], name="dp", **kw)


@pytest.mark.parametrize("plant", ["model", "mujoco"])
def test_plant_robot(tmp_path, plant):
    """The same robot as plant: the same run. A heavier link 2: another run, equal to the design built on the
    heavier URDF (the controller uses no model, so the two loops are the same ODE)."""
    if plant == "mujoco":
        pytest.importorskip("mujoco")
    heavy = _heavier_urdf(tmp_path)
    kw = {"sampling": {"rate": 1000.0}} if plant == "model" else {"sampling": {"rate": 1000.0}, "plant": "mujoco",
                                                                    "mujoco": {"integrator": "RK4", "timestep": 2.5e-4}}
    d = _dp("double_pendulum")
    a = wb.simulate(d, **kw)
    b = wb.simulate(d, plant_robot="double_pendulum", **kw)
    assert np.array_equal(a.x["q"], b.x["q"])
    c = wb.simulate(d, plant_robot=heavy, **kw)
    e = wb.simulate(_dp(heavy), **kw)
    assert np.max(np.abs(a.x["q"] - c.x["q"])) > 1e-3
    assert np.max(np.abs(c.x["q"] - e.x["q"])) < 1e-12, np.max(np.abs(c.x["q"] - e.x["q"]))
    assert c.parameters["plant_robot"]["name"] == "double_pendulum_heavy"


def test_plant_robot_continuous_and_drive():
    """A true plant with drive terms the controller does not know (continuous run)."""
    r = wb.load_robot("double_pendulum")
    d = _dp(r.with_drive(None))
    a = wb.simulate(d)
    b = wb.simulate(d, plant_robot=r)  # the URDF's damping, unknown to the design's model
    c = wb.simulate(_dp(r))
    assert np.max(np.abs(a.x["q"] - b.x["q"])) > 1e-4
    assert np.max(np.abs(b.x["q"] - c.x["q"])) < 1e-9  # the controller uses no model: the same loop


def test_plant_robot_refused():
    d = _dp("double_pendulum")
    with pytest.raises(WorkbenchError, match="not the kinematic tree"):
        wb.simulate(d, plant_robot="ur5")


def test_scenario_tables(tmp_path):
    heavy = _heavier_urdf(tmp_path)
    toml = tmp_path / "s.toml"
    toml.write_text(f'''robot = "double_pendulum"
horizon = 0.5
[drive]
armature = 0.002
[controller]
kind = "pd_gravity"
Kp = 2.0
Kd = 0.3
[plant]
robot = "{heavy}"
drive = {{coulomb = 0.01}}
''')
    from workbench.loop.designs import design_from_scenario
    from workbench.loop.scenarios import load_scenario

    d = design_from_scenario(load_scenario(str(toml)))
    assert np.allclose(d.robot.drive.armature, 0.002) and np.allclose(d.robot.drive.viscous, 0.05)
    assert d.plant_robot.name == "double_pendulum_heavy" and np.allclose(d.plant_robot.drive.coulomb, 0.01)
    toml.write_text(toml.read_text().replace(str(heavy), "ur5"))
    out = subprocess.run([sys.executable, "-m", "workbench.cli", "simulate", "--scenario", str(toml), "--out",
                          str(tmp_path / "o")], capture_output=True, text=True)
    assert out.returncode == 2 and "not the kinematic tree" in out.stderr and "Traceback" not in out.stderr, out.stderr
    assert not (tmp_path / "o").exists()
