"""Offline 3D animations of runs (issue 33): the page in headless Chromium with the network off,
its scrubber set to several times, the bodies' poses read back from the three.js scene and
compared with Pinocchio's forward kinematics of the run at those times (<= 1e-6 m, 1e-6 rad);
play, pause and speed; ghosts, two runs in one scene, the study's point-mass arm as rods and
spheres; a missing mesh drawn as a box with a warning; a diverged run stopped at its divergence;
size; ``workbench simulate --animate``.

The poses on the page are the ones :mod:`workbench.viz.animation` computed with Pinocchio; the
reference here is computed again, independently of :mod:`workbench.viz.scene`: the UR5's collision
geometry through ``pinocchio.buildGeomFromUrdf`` (its own URDF parser and mesh lookup) and
``updateGeometryPlacements``, and the point masses as ``oMi * lever`` of the model's inertias.
Needs Debian's chromium and chromium-driver, as tests/test_report.py (skipped where missing,
unless WORKBENCH_REQUIRE_BROWSER=1).
"""
from __future__ import annotations

import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import workbench as wb
from workbench.sim.results import SimulationResult
from workbench.viz import AnimationWarning

from browser import chromium_driver

POS_TOL = 1e-6  # m
ROT_TOL = 1e-6  # rad


def _driver(width=900, height=600):
    return chromium_driver(width, height, args=("--enable-unsafe-swiftshader",), logs=("browser", "performance"),
                           offline=True)


def _open(d, path):
    """Load the page (network off) and wait for the player; return the URLs it requested."""
    from selenium.webdriver.support.ui import WebDriverWait

    d.get_log("performance")  # the browser's own start-up requests, before the page
    d.get(Path(path).as_uri())
    WebDriverWait(d, 120).until(lambda drv: drv.execute_script("return !!(window.wbAnimation && wbAnimation.ready)"))
    errors = [e for e in d.get_log("browser") if e.get("level") in ("SEVERE", "ERROR")]
    assert not errors, errors
    urls = []
    for e in d.get_log("performance"):
        msg = json.loads(e["message"])["message"]
        if msg.get("method") == "Network.requestWillBeSent":
            urls.append(msg["params"]["request"]["url"])
    return urls


def _scrub(d, t):
    """Set the time scrubber (the range input) to ``t`` as a user would: its value, then an input event."""
    d.execute_script("const s = document.getElementById('wb-scrub'); s.value = arguments[0];"
                     "s.dispatchEvent(new Event('input'));", float(t))
    return d.execute_script("return wbAnimation.time()")


def _rot_err(q_page, R):
    import pinocchio as pin

    Rp = pin.Quaternion(np.array(q_page[3:], dtype=float)).normalized().toRotationMatrix()  # x, y, z, w
    return float(np.linalg.norm(pin.log3(Rp.T @ R)))


def _short_ur5_run(horizon=1.0):
    design = wb.Design("ur5", wb.controllers.computed_torque(), observer=wb.observers.luenberger(),
                       reference=wb.references.sinusoid(amplitude=0.3, omega=2.0, offset=[0.0, -1.2, 1.4, -1.6, -1.57, 0.0]),
                       q0=[0.1, -1.1, 1.3, -1.5, -1.5, 0.1], horizon=horizon, name="ur5_anim")
    return wb.simulate(design)


@pytest.fixture(scope="module")
def ur5_run():
    return _short_ur5_run()


def _ur5_geometry(robot):
    import pinocchio as pin

    from workbench.model.robots import example_robot_data_dir

    share = example_robot_data_dir().parent.parent
    gm = pin.buildGeomFromUrdf(robot.model, str(robot.urdf), pin.GeometryType.COLLISION, package_dirs=[str(share)])
    return gm


def test_ur5_poses_in_the_browser_match_pinocchio(ur5_run, tmp_path):
    """Scrubber at five frame times: every collision mesh of the plant and of the reference's ghost
    at Pinocchio's pose of the run's q (resp. qr) at that time; no request leaves the page."""
    import pinocchio as pin

    res = ur5_run
    robot = res.closed_loop.robot
    anim = res.animate(tmp_path / "ur5.html", geometry="collision")
    text = (tmp_path / "ur5.html").read_text()
    assert not re.search(r"""(src|href)\s*=\s*["']?\s*(https?:)?//""", text, re.I), "a script or link to the network"
    assert "<link" not in text.lower()
    gm = _ur5_geometry(robot)
    gd = pin.GeometryData(gm)
    data = robot.model.createData()
    d = _driver()
    try:
        urls = _open(d, tmp_path / "ur5.html")
        assert urls and all(u.startswith(("file:", "data:", "blob:")) for u in urls), urls
        frames = d.execute_script("return wbAnimation.frameTimes(0)")
        assert len(frames) == anim.frames[0]
        picks = [frames[0], frames[len(frames) // 4], frames[len(frames) // 2], frames[-2], frames[-1]]
        worst = [0.0, 0.0]
        for t in picks:
            assert _scrub(d, t) == pytest.approx(t, abs=0)
            k = int(np.flatnonzero(res.t == t)[0])  # frames are output instants of the run
            for group, sig in (("run0_plant", "q"), ("run0_reference", "qr")):
                poses = d.execute_script("return wbAnimation.poses(arguments[0])", group)
                pin.forwardKinematics(robot.model, data, res.x[sig][k])
                pin.updateGeometryPlacements(robot.model, data, gm, gd)
                seen = 0
                for i, go in enumerate(gm.geometryObjects):
                    link, idx = go.name.rsplit("_", 1)
                    key = f"{link}:collision{idx}"
                    if key not in poses:
                        continue
                    seen += 1
                    M = gd.oMg[i]
                    dp = float(np.linalg.norm(np.array(poses[key][:3]) - M.translation))
                    dr = _rot_err(poses[key], M.rotation)
                    worst = [max(worst[0], dp), max(worst[1], dr)]
                    assert dp <= POS_TOL and dr <= ROT_TOL, (t, group, key, dp, dr)
                assert seen == len(gm.geometryObjects) >= 6, (seen, [g.name for g in gm.geometryObjects])
        assert worst[0] < POS_TOL, worst
    finally:
        d.quit()


def test_play_pause_and_speed(ur5_run, tmp_path):
    """Play at 1/10 speed (the speed menu) advances the time by at most a tenth of the page's wall
    time (``performance.now()``, measured in the page: the driver's round trips are slow); pause
    (the button again) stops it."""
    ur5_run.animate(tmp_path / "p.html", geometry="skeleton")
    d = _driver()
    try:
        _open(d, tmp_path / "p.html")
        out = d.execute_async_script("""const done = arguments[arguments.length - 1];
            const s = document.getElementById('wb-speed'), b = document.getElementById('wb-play');
            s.value = '0.1'; s.dispatchEvent(new Event('change'));
            const t0 = wbAnimation.time(), w0 = performance.now();
            b.click();
            setTimeout(() => { b.click(); const w = performance.now() - w0, t1 = wbAnimation.time();
              setTimeout(() => done([t0, t1, w / 1000, wbAnimation.time(), b.textContent]), 300); }, 600);""")
        t0, t1, wall, t_later, label = out
        assert 0 < t1 - t0 <= 0.1 * wall + 1e-9, out
        assert t_later == t1 and label == "Play", out
    finally:
        d.quit()


def test_two_runs_in_one_scene_and_the_point_mass_arm(tmp_path):
    """The study's chapter 5 comparison (two observers, thesis arm): two plants in two colours, drawn
    as rods and spheres; each mass sphere at Pinocchio's position of its point mass."""
    import pinocchio as pin

    res = wb.run_scenario("ch5-compare", horizon=0.3)
    a = wb.animate(res, tmp_path / "cmp.html", labels=["CHGO", "TVHGO"])
    blob = json.loads(re.search(r'<script id="wb-animation-data" type="application/json">(.*?)</script>',
                                (tmp_path / "cmp.html").read_text(), re.S).group(1).replace("<\\/", "</"))
    plants = [g for g in blob["groups"] if g["kind"] == "plant"]
    assert [g["label"].split(" ")[0] for g in plants] == ["CHGO", "TVHGO"]
    assert plants[0]["color"] != plants[1]["color"]
    assert not blob["meshes"] and a.size < 2e6, a.size
    runs = list(res.runs.values())
    robot = runs[0].closed_loop.robot
    data = robot.model.createData()
    d = _driver()
    try:
        _open(d, tmp_path / "cmp.html")
        frames = d.execute_script("return wbAnimation.frameTimes(1)")
        for t in (frames[1], frames[len(frames) // 2], frames[-1]):
            _scrub(d, t)
            for i, r in enumerate(runs):
                poses = d.execute_script("return wbAnimation.poses(arguments[0])", f"run{i}_plant")
                k = int(np.flatnonzero(r.t == t)[0])
                pin.forwardKinematics(robot.model, data, r.x["q"][k])
                for j in (1, 2):
                    name = robot.model.names[j]
                    want = data.oMi[j].act(robot.model.inertias[j].lever)
                    got = np.array(poses[f"{name}:mass"][:3])
                    assert np.linalg.norm(got - want) <= POS_TOL, (t, i, name, got, want)
                    assert f"{name}:rod0" in poses
    finally:
        d.quit()


def test_missing_mesh_is_a_box_with_a_warning(tmp_path):
    import pinocchio as pin

    urdf = tmp_path / "arm.urdf"
    urdf.write_text("""<robot name="arm"><link name="base"/>
<joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
<limit lower="-3" upper="3" effort="10" velocity="10"/></joint>
<link name="l1"><inertial><mass value="1"/><origin xyz="0.2 0 0"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>
<visual><origin xyz="0.1 0 0"/><geometry><mesh filename="package://nowhere/l1.stl"/></geometry></visual></link></robot>""")
    robot = wb.load_robot(str(urdf))
    assert robot.nq == 1 and isinstance(robot.model, pin.Model)
    t = np.linspace(0, 1, 11)
    q = np.sin(t)[:, None]
    res = SimulationResult("arm", t, {"q": q}, {"robot": str(urdf)}, {})
    with pytest.warns(AnimationWarning, match=r"link l1 visual 0: mesh package://nowhere/l1\.stl not found; drawn as a 0\.05 m box"):
        a = res.animate()
    assert len(a.problems) == 1 and "box" in a.html


def test_diverged_run_stops_at_the_divergence():
    t = np.linspace(0, 1, 101)
    q = np.column_stack([np.sin(t), np.cos(t)])
    q[61:] = np.nan
    res = SimulationResult("arm", t, {"q": q}, {"robot": "thesis-arm"}, {"status": "diverged at t = 0.605 s: |tau| > 1e8"})
    with pytest.warns(AnimationWarning, match=r"diverged at t = 0\.605 s.*stops at t = 0\.6 s"):
        a = res.animate(fps=20)
    assert a.frames == [13]  # 0, 0.05, ..., 0.6
    assert "the animation stops at t = 0.6 s" in a.html


def test_size_of_a_ten_second_ur5_animation():
    """A 10 s UR5 run (1 ms grid) with its visual meshes, two ghosts and the tool path: under 10 MB;
    each mesh file stored once although three arms use it."""
    t = np.arange(0, 10.0 + 1e-9, 1e-3)
    rng = np.random.default_rng(33)
    base = np.array([0.0, -1.2, 1.4, -1.6, -1.57, 0.0])
    q = base + 0.3 * np.sin(np.outer(t, rng.uniform(0.5, 2.0, 6)))
    res = SimulationResult("ur5", t, {"q": q, "qr": q + 0.01, "qhat": q - 0.01}, {"robot": "ur5"}, {})
    a = res.animate(geometry="visual")
    assert a.size < 10e6, f"{a.size / 1e6:.2f} MB (seed 33)"
    for name in ("base.dae", "forearm.dae", "upperarm.dae"):
        assert a.html.count(f'"file":"{name}"') == 1, name
    assert a.frames == [501]


def test_save_never_overwrites_a_users_file(ur5_run, tmp_path):
    p = tmp_path / "mine.html"
    p.write_text("<html>my notes</html>")
    with pytest.raises(wb.WorkbenchError, match="not an animation the workbench wrote"):
        ur5_run.animate(p, geometry="skeleton")
    assert p.read_text() == "<html>my notes</html>"
    q = tmp_path / "a.html"
    ur5_run.animate(q, geometry="skeleton")
    ur5_run.animate(q, geometry="skeleton", fps=10)  # its own file: replaced
    assert "<iframe" in ur5_run.animate(geometry="skeleton")._repr_html_()
    assert "<table" in ur5_run._repr_html_()  # the result's own display is unchanged


def test_simulate_cli_animate(tmp_path):
    from workbench.cli import cli

    out = tmp_path / "run"
    r = CliRunner().invoke(cli, ["simulate", "--scenario", "ch5-hgo-case4", "--out", str(out), "--no-figures", "--animate"])
    assert r.exit_code == 0, r.output
    assert (out / "animation.html").is_file() and re.search(r"animation\.html \(\d+\.\d\d MB\)", r.output), r.output
    assert "animation.html" in (out / ".workbench-output.json").read_text()


@pytest.mark.parametrize("plant", ["model", "mujoco"])
def test_sampled_run_marks_its_sample_instants(plant):
    """A sampled-data run, on the workbench's plant or on MuJoCo's: the sample instants on the time
    bar and the tool's positions at them; a MuJoCo run says so in its label."""
    # MuJoCo refuses point masses (zero inertia): the UR5 there, at a rate its PD gains stand
    robot, rate = ("ur5", 1000.0) if plant == "mujoco" else ("thesis-arm", 100.0)
    design = wb.Design(robot, wb.controllers.pd_gravity(), horizon=0.2, name="arm_pd")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = wb.simulate(design, sampling={"rate": rate}, plant=plant)
    K = len(res.samples["t"])
    assert K == round(0.2 * rate) and res.summary["status"] == "ok", (K, res.summary["status"])
    a = res.animate()
    assert any(f"sampled at {rate:g} Hz, {K} sample instants" in n for n in a.notes), a.notes
    blob = json.loads(re.search(r'<script id="wb-animation-data" type="application/json">(.*?)</script>',
                                a.html, re.S).group(1).replace("<\\/", "</"))
    g = blob["groups"][0]
    assert g["samples"] and g["sampleTimes"]
    assert ("MuJoCo plant" in g["label"]) == (plant == "mujoco"), g["label"]


def test_comparison_writes_one_animation_and_a_runner_refuses(tmp_path):
    """A comparison scenario's animation.html holds its runs in one scene; a scenario run by its own
    runner module, which takes no animate=, is one clear error line (exit 2) and writes nothing."""
    from workbench.cli import cli

    res = wb.run_scenario("ch5-compare", horizon=0.2, out=tmp_path / "cmp", figures=False, animate=True)
    page = (tmp_path / "cmp" / "animation.html").read_text()
    assert page.count('"kind":"plant"') == len(res.runs) == 2
    r = CliRunner().invoke(cli, ["simulate", "--scenario", "ch6-sync", "--out", str(tmp_path / "s"), "--animate"])
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "takes no animate=" in lines[0], r.stderr
    assert not (tmp_path / "s").exists()
