"""Rate limits over an identified region (issue 30, part 4): ``design.rate_limits(over=region, draws=N,
seed=s)`` and ``workbench design rate --region``.

The worst case is the smallest period over the draws and is reported with its draw; each draw is
re-evaluated by another route (the draw's robot written as a URDF with its drive terms and given as
the design's ``plant_robot``, no region involved); the identified robot's limit lies inside the draws' range;
bad input is one line on stderr and exit 2, with nothing written.

The identification: the double pendulum of example-robot-data, its truth changed by a seeded factor
(synthetic.perturbed_urdf, seed SEED, a 0.2 kg payload) with drive terms, run on MuJoCo along a
random excitation (a few seconds)."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import workbench as wb
from workbench.errors import WorkbenchError
from workbench.ident import synthetic
from workbench.ident.consistent import identified_urdf
from workbench.ident.draws import draw

SEED = 0
DRAWS = 6
SAMPLES = 5  # reference samples per draw
DRIVE = {"armature": 0.01, "damping": 0.05, "frictionloss": 0.05}
REGION_FILE = '''import tempfile
from pathlib import Path

import workbench as wb
from workbench.ident import synthetic


def region():
    robot = wb.load_robot("double_pendulum")
    true = wb.load_robot(synthetic.perturbed_urdf(robot, Path(tempfile.mkdtemp()) / "true.urdf", seed={seed}, payload=0.2))
    log = synthetic.mujoco_log(robot, true, wb.ident.random_excitation(robot, seed={seed}), {drive}, seed={seed} + 1)
    return wb.identify(robot, log).region(0.95)


def design():
    return wb.Design("double_pendulum", wb.controllers.pd_gravity(Kp=20.0, Kd=4.0), horizon=0.5, name="dp_pd")
'''.format(seed=SEED, drive=DRIVE)
ARM_FILE = '''import workbench as wb


def design():
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(), horizon=0.5, name="arm_pd")
'''


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("robust_rates")
    r = wb.load_robot("double_pendulum")
    true = wb.load_robot(synthetic.perturbed_urdf(r, tmp / "true.urdf", seed=SEED, payload=0.2))
    log = synthetic.mujoco_log(r, true, wb.ident.random_excitation(r, seed=SEED), DRIVE, seed=SEED + 1)
    region = wb.identify(r, log).region(0.95)
    (tmp / "dp.py").write_text(REGION_FILE)
    (tmp / "arm.py").write_text(ARM_FILE)
    design = wb.Design(r, wb.controllers.pd_gravity(Kp=20.0, Kd=4.0), horizon=0.5, name="dp_pd")
    res = design.rate_limits(over=region, draws=DRAWS, seed=SEED, samples=SAMPLES)
    return SimpleNamespace(robot=r, region=region, design=design, res=res, tmp=tmp)


def _draw_plant_limits(case, standard, name):
    """The limits of the design with the robot of standard parameters ``standard`` as its plant robot
    (a URDF of its inertias, damping and friction, its armature as a drive table: the route without a
    region)."""
    nv = case.robot.nv
    terms = case.region.columns.terms
    x = np.asarray(standard, float)
    path = case.tmp / f"{name}.urdf"
    path.write_text(identified_urdf(case.robot, x, terms))
    drive = {"armature": x[10 * nv + terms.index("Ia") * nv:][:nv].tolist()} if "Ia" in terms else None
    d = wb.Design(case.robot, wb.controllers.pd_gravity(Kp=20.0, Kd=4.0), horizon=0.5, name=name,
                  plant_robot=wb.load_robot(path, drive=drive))
    return d.rate_limits(samples=SAMPLES)


def test_worst_is_the_smallest_draw_and_reevaluates(case):
    res = case.res
    assert res["draws"] == DRAWS and res["seed"] == SEED and res["samples"] == SAMPLES
    for part in ("observer", "closed_loop"):
        for m in ("euler", "rk4", "zoh"):
            vals = np.array(res["per_draw"][part][m])
            w = res["worst"][part][m]
            assert vals.size == DRAWS, (part, m)
            assert np.all(w["value"] <= vals), (part, m, w, vals, f"seed {SEED}")
            assert w["value"] == vals[w["draw"]] == res[part][m] == res["range"][part][m][0], (part, m, f"seed {SEED}")
            assert res["range"][part][m][1] == vals.max()
    # a PD + gravity design without observer: no observer limit; the closed loop is limited and varies over the region
    assert res["observer"]["euler"] == np.inf
    lo, hi = res["range"]["closed_loop"]["euler"]
    assert 0 < lo < hi < 1, (lo, hi, f"seed {SEED}")
    # the worst draw re-evaluated: the same seeded draws, its robot as the plant of a design without region
    dr = draw(case.region, DRAWS, SEED)
    i = res["worst"]["closed_loop"]["euler"]["draw"]
    rob = res["robots"][i]
    assert np.allclose(list(rob["base"].values()), dr.beta[i], rtol=0, atol=1e-14), f"seed {SEED}"
    assert np.allclose(list(rob["standard"].values()), dr.standard[i], rtol=0, atol=1e-14), f"seed {SEED}"
    assert rob["mahalanobis2"] <= case.region.radius2
    for k in (i, (i + 1) % DRAWS):  # the worst and another draw
        got = _draw_plant_limits(case, dr.standard[k], f"draw{k}")["closed_loop"]["euler"]
        want = res["per_draw"]["closed_loop"]["euler"][k]
        assert got == pytest.approx(want, rel=2e-5), (k, got, want, f"seed {SEED}")


def test_nominal_is_the_identified_robot_inside_the_range(case):
    res = case.res
    nom = res["nominal"]["closed_loop"]["euler"]
    lo, hi = res["range"]["closed_loop"]["euler"]
    assert lo <= nom <= hi, (lo, nom, hi, f"seed {SEED}")
    # the identified robot (the fit the draws start from) as a plant robot gives the same limit
    got = _draw_plant_limits(case, case.region.standard, "identified")["closed_loop"]["euler"]
    assert got == pytest.approx(nom, rel=2e-5), (got, nom)
    # the design as given (the nominal URDF's inertias: another robot) is reported beside it
    assert res["given"]["closed_loop"]["euler"] == case.design.rate_limits(samples=SAMPLES)["closed_loop"]["euler"]
    # a design whose uncertainty is the region: its own plant is the identified robot, no "given"
    d = case.design.with_changes(uncertainty=case.region)
    r2 = d.rate_limits(over=case.region, draws=2, seed=SEED, samples=SAMPLES)
    assert r2["given"] is None and r2["nominal"]["closed_loop"]["euler"] == nom
    r3 = case.design.rate_limits(over=case.region, draws=2, seed=SEED, samples=SAMPLES)  # the same draws, either design
    assert r2["per_draw"] == r3["per_draw"] and r2["worst"] == r3["worst"], f"seed {SEED}"


def test_rate_warnings_name_the_worst_draw(case):
    lo, hi = case.res["range"]["closed_loop"]["euler"]
    rate = 2.0 / (lo + hi)  # a period between the worst and the best draw
    res = case.design.rate_limits(rate, over=case.region, draws=DRAWS, seed=SEED, samples=SAMPLES)
    i = res["worst"]["closed_loop"]["euler"]["draw"]
    assert res["rate"] == rate and res["noise_gain"] is None
    assert any(f"euler closed loop of draw {i} (the worst robot) is unstable" in w for w in res["warnings"]), res["warnings"]
    res = case.design.rate_limits(2.0 / lo, over=case.region, draws=DRAWS, seed=SEED, samples=SAMPLES)
    assert res["warnings"] == [], f"seed {SEED}"


def test_bad_input_python(case):
    other = wb.Design("thesis-arm", wb.controllers.pd_gravity(), horizon=0.5)
    with pytest.raises(WorkbenchError, match="the region is of robot 'double_pendulum'"):
        other.rate_limits(over=case.region, draws=2)
    for n in (0, -1, 2.5, True):
        with pytest.raises(WorkbenchError, match="draws must be a whole number of robots >= 1"):
            case.design.rate_limits(over=case.region, draws=n)
    with pytest.raises(WorkbenchError, match="give over=region too"):
        case.design.rate_limits(draws=3)
    with pytest.raises(WorkbenchError, match="over= must be an identified region"):
        case.design.rate_limits(over=0.1, draws=3)
    with pytest.raises(WorkbenchError, match="samples must be >= 1"):
        case.design.rate_limits(over=case.region, draws=2, samples=0)


def _cli(cwd, *args):
    return subprocess.run([sys.executable, "-m", "workbench.cli", "design", "rate", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600)


def test_cli_region(case):
    tmp = case.tmp
    r = _cli(tmp, "--design", "dp.py", "--region", "dp.py:region", "--draws", str(DRAWS), "--seed", str(SEED),
             "--samples", str(SAMPLES), "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    for part in ("observer", "closed_loop"):
        for m in ("euler", "rk4", "zoh"):
            want = case.res["worst"][part][m]
            got = data["worst"][part][m]
            assert got["draw"] == want["draw"], (part, m, f"seed {SEED}")
            assert (got["value"] == "inf") if want["value"] == np.inf else got["value"] == want["value"], (part, m)
    # the table, and --limits reaching the loop (gravity = "robot": the robot's own compensation)
    r = _cli(tmp, "--design", "dp.py", "--region", "dp.py:region", "--draws", "2", "--samples", "3",
             "--limits", 'torque = 50, gravity = "robot"')
    assert r.returncode == 0, r.stderr
    assert "over 2 robots drawn from the region" in r.stdout and "identified robot (s)" in r.stdout
    before = sorted(p.name for p in tmp.iterdir())
    for bad, msg in ((["--design", "arm.py", "--region", "dp.py:region", "--draws", "2"], "the region is of robot"),
                     (["--design", "dp.py", "--region", "dp.py:region", "--draws", "0"], "--draws must be >= 1"),
                     (["--design", "dp.py", "--region", "dp.py:region", "--draws", "-3"], "--draws must be >= 1"),
                     (["--design", "dp.py", "--draws", "3"], "give --region too"),
                     (["--design", "dp.py", "--region", "dp.py:nothere"], "has no region 'nothere'"),
                     (["--design", "dp.py", "--region", "design"], "not an identified region"),
                     (["--design", "dp.py", "--region", "dp.py:region", "--limits", "torque = "], "--limits must be")):
        r = _cli(tmp, *bad)
        assert r.returncode == 2, (bad, r.stdout, r.stderr)
        assert r.stdout == "" and len(r.stderr.strip().splitlines()) == 1 and msg in r.stderr, (bad, r.stderr)
        assert "Traceback" not in r.stderr
    assert sorted(p.name for p in tmp.iterdir()) == before  # nothing written
