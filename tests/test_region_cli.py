"""A confidence region after the run that identified it (issues 29/30): ``identification.json``
records the covariance and what else a region needs, ``wb.load_region`` rebuilds
``ident.region(level)`` exactly, and ``workbench sweep --region`` / ``workbench simulate --region``
use it. Bad input: one line on stderr, exit 2, nothing written.

The identification: ``workbench identify`` on a CSV log of the double pendulum of
example-robot-data, its truth changed by a seeded factor (synthetic.perturbed_urdf, seed SEED, a
0.2 kg payload) with drive terms, run on MuJoCo along a random excitation (about 6 s)."""
from __future__ import annotations

import json
import re
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from click.testing import CliRunner

import workbench as wb
from workbench.cli.main import cli
from workbench.errors import WorkbenchError
from workbench.ident import synthetic

SEED = 0
DRIVE = {"armature": 0.01, "damping": 0.05, "frictionloss": 0.05}
DESIGN_FILE = '''import workbench as wb


def design():
    return wb.Design({robot!r}, wb.controllers.pd_gravity(Kp=20.0, Kd=4.0), horizon=0.5, name="dp_pd")
'''
ISSUE_FIELDS = {"joints", "base", "condition_number", "friction", "armature", "validation", "consistent"}


def _run(*args):
    r = CliRunner().invoke(cli, [str(a) for a in args])
    return r


def _write_log(robot, log, path):
    cols = {"t": log["t"]}
    cols.update({f"q_{nm}": log["q"][:, j] for j, nm in enumerate(robot.joint_names)})
    cols.update({f"tau_{nm}": log["tau"][:, j] for j, nm in enumerate(robot.joint_names)})
    pd.DataFrame(cols).to_csv(path, index=False, float_format="%.17g")


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("region_cli")
    r = wb.load_robot("double_pendulum")
    true = wb.load_robot(synthetic.perturbed_urdf(r, tmp / "true.urdf", seed=SEED, payload=0.2))
    log = synthetic.mujoco_log(r, true, wb.ident.random_excitation(r, seed=SEED), DRIVE, seed=SEED + 1)
    _write_log(r, log, tmp / "log.csv")
    res = _run("identify", "--robot", "double_pendulum", "--data", tmp / "log.csv", "--out", tmp / "id")
    assert res.exit_code == 0, (SEED, res.output)
    ident = wb.identify("double_pendulum", tmp / "log.csv")  # the same run in Python
    (tmp / "dp_design.py").write_text(DESIGN_FILE.format(robot="double_pendulum"))
    (tmp / "arm_design.py").write_text(DESIGN_FILE.format(robot="thesis-arm"))
    return SimpleNamespace(robot=r, ident=ident, tmp=tmp, folder=tmp / "id", design=wb.load_design(tmp / "dp_design.py"))


def _same(a, b):
    assert np.array_equal(a.centre, b.centre), SEED
    assert np.array_equal(a.covariance, b.covariance), SEED
    assert a.names == b.names and a.level == b.level, SEED
    assert np.array_equal(a.standard, b.standard) and np.array_equal(a.base.grouping, b.base.grouping), SEED
    assert a.base.columns == b.base.columns and a.columns.names == b.columns.names, SEED
    assert a.robot.joint_names == b.robot.joint_names and repr(a) == repr(b), SEED


def _cmp(t):
    return t[[c for c in t.columns if c != "wall_s"]].reset_index(drop=True)


# --- the file and the loader ---------------------------------------------------------------------
def test_json_keeps_the_issue_fields_and_records_the_region(case):
    meta = json.loads((case.folder / "identification.json").read_text())
    assert ISSUE_FIELDS <= set(meta)
    assert set(meta["covariance"]) >= {"method", "bandwidth", "rows", "matrix", "names"}
    p = len(meta["base"])
    assert np.asarray(meta["covariance"]["matrix"]).shape == (p, p) and meta["covariance"]["names"] == [
        b["name"] for b in meta["base"]]
    assert meta["robot_source"]["kind"] == "name" and meta["robot_source"]["given"] == "double_pendulum"
    assert meta["options"] == {"friction": ["viscous", "coulomb"], "armature": True, "drive_terms": ["Ia", "Fv", "Fc"]}
    # the CLI's file is the Python identification's: the same covariance, bit for bit
    assert np.array_equal(np.asarray(meta["covariance"]["matrix"]), case.ident.fit.cov), SEED


def test_round_trip(case):
    for level in (0.95, 0.5):
        mem = case.ident.region(level)
        _same(wb.load_region(case.folder, level), mem)
        _same(wb.load_region(case.folder / "identification.json", level=level), mem)
    # another robot object with the same kinematics is accepted (the identified URDF as the region's robot)
    reg = wb.load_region(case.folder, robot=case.folder / "identified.urdf")
    assert np.array_equal(reg.centre, case.ident.region().centre), SEED


def test_sweep_over_the_loaded_region_equals_the_in_memory_one(case):
    kw = dict(samples=3, seed=SEED + 3, worst=0, workers=1)
    a = wb.sweep(case.design, uncertainty=case.ident.region(0.95), **kw)
    b = wb.sweep(case.design, uncertainty=wb.load_region(case.folder), **kw)
    pd.testing.assert_frame_equal(_cmp(a.table), _cmp(b.table))
    assert (a.table["status"] == "ok").all(), (SEED + 3, a.table["status"].tolist())


def test_urdf_relative_to_the_json_folder(case, tmp_path):
    """A robot given as a URDF path: the folder moved together with its URDF still loads."""
    src = tmp_path / "a"
    src.mkdir()
    shutil.copy(case.robot.urdf, src / "dp.urdf")
    r = _run("identify", "--robot", src / "dp.urdf", "--data", case.tmp / "log.csv", "--out", src / "id")
    assert r.exit_code == 0, r.output
    meta = json.loads((src / "id" / "identification.json").read_text())
    assert meta["robot_source"]["kind"] == "urdf" and meta["robot_source"]["urdf_relative"] == "../dp.urdf"
    # again into the same folder (staged inside it): still relative to the folder itself
    r = _run("identify", "--robot", src / "dp.urdf", "--data", case.tmp / "log.csv", "--out", src / "id")
    assert r.exit_code == 0, r.output
    meta = json.loads((src / "id" / "identification.json").read_text())
    assert meta["robot_source"]["urdf_relative"] == "../dp.urdf", meta["robot_source"]
    dst = tmp_path / "b"
    shutil.move(src, dst)
    reg = wb.load_region(dst / "id")
    assert Path(reg.robot.urdf).resolve() == (dst / "dp.urdf").resolve()
    mem = case.ident.region(0.95)
    assert np.array_equal(reg.centre, mem.centre) and np.array_equal(reg.covariance, mem.covariance), SEED


def test_loader_bad_input(case, tmp_path):
    with pytest.raises(WorkbenchError, match="is of robot 'double_pendulum'"):
        wb.load_region(case.folder, robot="ur5")
    with pytest.raises(WorkbenchError, match="joint placements differ"):
        wb.load_region(case.folder, robot=_other_kinematics(case, tmp_path))
    for level in (0, 1, 1.5, -0.1, float("nan"), True):
        with pytest.raises(WorkbenchError, match=r"level must be in \(0, 1\)"):
            wb.load_region(case.folder, level)
    with pytest.raises(WorkbenchError, match="not found"):
        wb.load_region(tmp_path / "nowhere")
    # malformed fields of a valid JSON: one line each, never a traceback
    edits = {"joints": lambda m: m.__setitem__("joints", None), "options": lambda m: m.__setitem__("options", "x"),
             "base_set.columns": lambda m: m["base_set"].__setitem__("columns", "x"),
             "standard": lambda m: m.__setitem__("standard", [1.0]),
             "kinematics": lambda m: m["kinematics"].__setitem__("joint_placements", [[1.0]]),
             "base": lambda m: m.__setitem__("base", {"a": 1})}
    for key, edit in edits.items():
        with pytest.raises(WorkbenchError, match="region file|is of robot"):
            wb.load_region(_tampered(case, tmp_path, edit, key.replace(".", "_")))


def _other_kinematics(case, tmp_path):
    """The double pendulum with its second joint moved by 1 cm: same joints, other kinematics."""
    text = Path(case.robot.urdf).read_text()

    m = list(re.finditer(r'<joint[^>]*type="(revolute|continuous|prismatic)"[\s\S]*?<origin([^>]*)xyz="([^"]*)"', text))[-1]
    xyz = [float(v) for v in m.group(3).split()]
    xyz[0] += 0.01
    path = tmp_path / "moved.urdf"
    path.write_text(text[:m.start(3)] + " ".join(map(str, xyz)) + text[m.end(3):])
    return path


# --- the command line ------------------------------------------------------------------------------
def test_cli_sweep_table_equals_python(case, tmp_path):
    out = tmp_path / "sweep"
    s = SEED + 5
    r = _run("sweep", "--scenario", case.tmp / "dp_design.py", "--region", case.folder, "--n", 3, "--seed", s,
             "--workers", 1, "--out", out, "--no-figures", "--worst-case", "--budget", 4)
    assert r.exit_code == 0, (s, r.output)
    py = wb.sweep(case.design, uncertainty=case.ident.region(0.95), samples=3, seed=s, workers=1)
    cli_tab = pd.read_csv(out / "table.csv")
    want = _cmp(py.table)
    got = cli_tab[list(want.columns)]
    num = [c for c in want.columns if c != "status"]
    assert list(got["status"]) == list(want["status"]) == ["ok"] * 3, s
    assert np.allclose(got[num].to_numpy(float), want[num].to_numpy(float), rtol=1e-12, atol=0), s
    files = {p.name for p in (out / "draws").iterdir()}
    assert {"0.urdf", "0.json", "2.urdf", "draws.json"} <= files, (s, files)
    wc = json.loads((out / "worst_case.json").read_text())
    assert wc["verdict"] == "worst" and wc["radius2"] > 0 and wc["mahalanobis2"] <= wc["radius2"] * (1 + 1e-9), s
    summary = json.loads((out / "summary.json").read_text())
    assert summary["info"]["region"]["draws"] == 3 and summary["worst_case"]["metric"] == "peak_abs_tau", s


def test_cli_simulate_with_a_region(case, tmp_path):
    r = _run("simulate", "--design", case.tmp / "dp_design.py", "--region", case.folder, "--level", 0.9,
             "--out", tmp_path / "sim", "--no-figures")
    assert r.exit_code == 0, r.output
    got = json.loads((tmp_path / "sim" / "summary.json").read_text())
    want = wb.simulate(case.design.with_changes(uncertainty=case.ident.region(0.9))).summary
    nominal = wb.simulate(case.design).summary
    g = np.asarray(_find(got, "peak_abs_tau"), float)
    assert np.allclose(g, want["peak_abs_tau"], rtol=1e-9), SEED
    assert not np.allclose(g, nominal["peak_abs_tau"], rtol=1e-6), SEED  # the identified plant, not the URDF's


def _find(d, key):
    if isinstance(d, dict):
        if key in d:
            return d[key]
        for v in d.values():
            x = _find(v, key)
            if x is not None:
                return x
    return None


def _tampered(case, tmp_path, edit, name):
    folder = tmp_path / name
    folder.mkdir()
    text = (case.folder / "identification.json").read_text()
    if callable(edit):
        meta = json.loads(text)
        edit(meta)
        text = json.dumps(meta)
    else:
        text = edit
    (folder / "identification.json").write_text(text)
    return folder


def _not_psd(meta):
    c = np.asarray(meta["covariance"]["matrix"])
    c[0, 0] = -abs(c[0, 0])
    meta["covariance"]["matrix"] = c.tolist()


BAD = {
    "another robot": (lambda c, t: ["--scenario", c.tmp / "arm_design.py", "--region", c.folder, "--n", 2], "is of robot"),
    "level 0": (lambda c, t: ["--region", c.folder, "--level", 0, "--n", 2], r"level must be in \(0, 1\)"),
    "level 1": (lambda c, t: ["--region", c.folder, "--level", 1, "--n", 2], r"level must be in \(0, 1\)"),
    "level 1.5": (lambda c, t: ["--region", c.folder, "--level", 1.5, "--n", 2], r"level must be in \(0, 1\)"),
    "not PSD": (lambda c, t: ["--region", _tampered(c, t, _not_psd, "psd"), "--n", 2], "not positive semidefinite"),
    "not symmetric": (lambda c, t: ["--region", _tampered(c, t, lambda m: m["covariance"]["matrix"][0].__setitem__(
        1, m["covariance"]["matrix"][0][1] + 1.0), "sym"), "--n", 2], "not symmetric"),
    "n 0": (lambda c, t: ["--region", c.folder, "--n", 0], "samples must be a positive integer"),
    "n -2": (lambda c, t: ["--region", c.folder, "--n", -2], "samples must be a positive integer"),
    "no n": (lambda c, t: ["--region", c.folder], "needs --n"),
    "missing file": (lambda c, t: ["--region", t / "nowhere", "--n", 2], "region file not found"),
    "garbled file": (lambda c, t: ["--region", _tampered(c, t, '{"joints": [', "garbled"), "--n", 2], "not valid JSON"),
    "older file": (lambda c, t: ["--region", _tampered(c, t, lambda m: m["covariance"].pop("matrix"), "old"), "--n", 2],
                   "has no 'covariance.matrix'"),
    "wrong shape": (lambda c, t: ["--region", _tampered(c, t, lambda m: m["covariance"].__setitem__(
        "matrix", m["covariance"]["matrix"][1:]), "shape"), "--n", 2], "covariance must be"),
    "with --sample": (lambda c, t: ["--region", c.folder, "--n", 2, "--sample", "plant.theta=uniform(0,1)"], "not --sample"),
}


@pytest.mark.parametrize("name", list(BAD))
def test_cli_sweep_bad_input(case, tmp_path, name):
    make, msg = BAD[name]
    args = make(case, tmp_path)
    if "--scenario" not in args:
        args = ["--scenario", case.tmp / "dp_design.py"] + args
    out = tmp_path / "out"
    r = _run("sweep", *args, "--seed", SEED, "--out", out, "--no-figures")
    lines = r.stderr.strip().splitlines()
    assert r.exit_code == 2 and len(lines) == 1 and lines[0].startswith("workbench: error:"), (name, r.stderr, r.output)
    assert re.search(msg, lines[0]), (name, lines[0])
    assert not out.exists(), name


def test_cli_bad_input_leaves_an_earlier_output_unchanged(case, tmp_path):
    out = tmp_path / "sweep"
    r = _run("sweep", "--scenario", case.tmp / "dp_design.py", "--region", case.folder, "--n", 2, "--seed", SEED,
             "--workers", 1, "--out", out, "--no-figures")
    assert r.exit_code == 0, r.output
    before = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
    for extra in (["--level", "2"], ["--n", "0"], ["--scenario", case.tmp / "arm_design.py"]):
        args = ["--scenario", case.tmp / "dp_design.py", "--region", case.folder, "--n", 2] + extra
        r = _run("sweep", *args, "--seed", SEED, "--out", out, "--no-figures")
        assert r.exit_code == 2 and len(r.stderr.strip().splitlines()) == 1, (extra, r.stderr)
        after = {p: p.read_bytes() for p in out.rglob("*") if p.is_file()}
        assert after == before, extra


def test_cli_simulate_bad_input(case, tmp_path):
    out = tmp_path / "sim"
    cases = [(["--design", case.tmp / "arm_design.py", "--region", case.folder], "is of robot"),
             (["--design", case.tmp / "dp_design.py", "--region", case.folder, "--level", 0], r"level must be in \(0, 1\)"),
             (["--design", case.tmp / "dp_design.py", "--region", _tampered(case, tmp_path, _not_psd, "psd")],
              "not positive semidefinite"),
             (["--design", case.tmp / "dp_design.py", "--region", case.folder, "--plant-robot", "double_pendulum"],
              "not both"),
             (["--scenario", "ch5-compare", "--region", case.folder], "is a comparison"),
             (["--scenario", "ch5-chgo-case1", "--region", case.folder, "--rate", 500], "is of robot 'double_pendulum'")]
    for args, msg in cases:
        r = _run("simulate", *args, "--out", out, "--no-figures")
        lines = r.stderr.strip().splitlines()
        assert r.exit_code == 2 and len(lines) == 1 and re.search(msg, lines[0]), (args, r.stderr)
        assert not out.exists(), args


def test_design_rate_takes_the_identify_folder(case):
    """``workbench design rate --region DIR`` (an identify output folder) gives the limits of the loaded region."""
    r = _run("design", "rate", "--design", case.tmp / "dp_design.py", "--region", case.folder, "--level", 0.9,
             "--draws", 2, "--seed", SEED, "--samples", 3, "--json")
    assert r.exit_code == 0, r.output
    got = json.loads(r.output)
    want = case.design.rate_limits(samples=3, over=case.ident.region(0.9), draws=2, seed=SEED)
    for part in ("observer", "closed_loop"):
        for m in ("euler", "rk4", "zoh"):
            w, g = want["worst"][part][m], got["worst"][part][m]
            assert g["draw"] == w["draw"], (part, m, f"seed {SEED}")
            assert (g["value"] == "inf") if w["value"] == np.inf else np.isclose(g["value"], w["value"], rtol=1e-12), (part, m)
    r = _run("design", "rate", "--design", case.tmp / "arm_design.py", "--region", case.folder, "--draws", 2)
    assert r.exit_code == 2 and len(r.output.strip().splitlines()) == 1, r.output
