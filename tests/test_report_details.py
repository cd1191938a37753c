"""Issue 14's details: portable paths, the Makefile's compiler, CLI texts, the stale-report check.

Each test computes what it asserts: the Makefile is asked what it would run (``make -n``),
outputs are searched for the checkout's absolute path, the report comparison is fed a
changed value and round-off.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from workbench.io.paths import PROJECT_ROOT, portable_path

ROOT = Path(__file__).resolve().parent.parent


def _has_machine_path(text):
    return str(PROJECT_ROOT) in text or str(Path.home()) + "/" in text or "site-packages" in text


def test_portable_path_forms(tmp_path):
    assert portable_path(PROJECT_ROOT / "urdf" / "thesis_arm.urdf") == "urdf/thesis_arm.urdf"
    pkg = tmp_path / "share" / "example-robot-data" / "robots" / "ur_description" / "urdf" / "ur5.urdf"
    assert portable_path(pkg) == "package://ur_description/urdf/ur5.urdf"
    ros = tmp_path / "my_arm" / "urdf" / "arm.urdf"
    assert portable_path(ros) == "package://my_arm/urdf/arm.urdf"
    assert portable_path(tmp_path / "x.urdf") == "x.urdf"
    assert portable_path(None) is None


@pytest.mark.skipif(shutil.which("make") is None or shutil.which("gcc") is None, reason="needs make and gcc")
def test_makefile_uses_gcc_unless_cc_is_given(tmp_path):
    from workbench.codegen import generate_bundle

    out = tmp_path / "bundle"
    manifest = generate_bundle("thesis-arm", out)
    env = {k: v for k, v in os.environ.items() if k not in ("CC", "MAKEFLAGS")}

    def compiler(*args, extra_env=None):
        p = subprocess.run(["make", "-n", "-C", str(out), *args], capture_output=True, text=True,
                           env={**env, **(extra_env or {})})
        assert p.returncode == 0, p.stderr
        line = next(x for x in p.stdout.splitlines() if "-c workbench_gen.c" in x)
        return line.split()[0]

    assert compiler() == "gcc"  # make's built-in default (cc) is replaced
    assert compiler("CC=clang") == "clang"  # the command line wins
    assert compiler(extra_env={"CC": "tcc"}) == "tcc"  # so does the environment
    # no machine path in functions.json
    text = (out / "functions.json").read_text()
    assert not _has_machine_path(text), "machine path in functions.json"
    assert manifest["urdf"] == "urdf/thesis_arm.urdf"


def test_derive_json_names_no_machine_path():
    from workbench.report.derive import derive

    d = derive("ur5", closed_forms=False, samples=5)
    text = json.dumps(d, default=str)
    assert not _has_machine_path(text)
    assert d["robot"]["urdf"].startswith("package://ur_description/")


def test_simulate_help_names_chapter_6():
    from workbench.cli import cli as main

    r = CliRunner().invoke(main, ["simulate", "--help"])
    assert r.exit_code == 0
    assert "chapter 5 or 6" in r.output and "chapter-5 scenario" not in r.output


def _place(poles):
    from workbench.analysis.observer_design import design_observer

    return design_observer("thesis-arm", "place", poles=poles)


def test_place_verdict_reflects_reached_accuracy():
    """Nearly repeated poles: scipy's place_poles does not converge; the verdict says inconclusive."""
    bad = _place([-5, -5, -5.001, -5.001]).report["design"]
    assert bad["converged"] is False and "onvergence" in bad["warning"]
    assert bad["verdict"] == "inconclusive"
    assert bad["eigenvector_condition"] > 1e3  # near-defective A - LC
    good = _place([-2, -3, -4, -5])
    g = good.report["design"]
    assert g["converged"] is True and g["verdict"] == "holds"
    # independent route: the eigenvalues of A - LC are the requested poles
    got = np.sort(np.linalg.eigvals(good.A_obs).real)
    assert np.allclose(got, [-5, -4, -3, -2], atol=1e-8)


def test_design_cli_rounds_round_off_and_says_hamiltonian_once():
    from workbench.cli import cli as main

    r = CliRunner().invoke(main, ["design", "observer", "--robot", "thesis-arm", "--method", "place", "--poles=-2,-3,-4,-5"])
    assert r.exit_code == 0, r.output
    head = r.output.splitlines()[0]
    assert "qd = [0.5, 0]" in head, head  # 0.5 cos(pi/2) = 3.06e-17 is round-off
    assert "e-17" not in r.output
    assert "printed as 0" in r.output
    assert r.output.count("Hamiltonian") == 1, r.output
    assert "pole placement: holds" in r.output


def test_compare_reports_detects_stale_data_and_tolerates_round_off(tmp_path):
    from workbench.report import compare_reports
    from workbench.report.document import _split_machine

    a, b = tmp_path / "a", tmp_path / "b"
    for d in (a, b):
        (d / "data").mkdir(parents=True)
    (a / "data" / "x.json").write_text(json.dumps({"v": [1.0, 2.0], "s": "holds", "r": 2.2e-16}))
    (b / "data" / "x.json").write_text(json.dumps({"v": [1.0 + 1e-12, 2.0], "s": "holds", "r": 3.1e-16}))
    assert compare_reports(a, b) == []
    (b / "data" / "x.json").write_text(json.dumps({"v": [1.0, 2.5], "s": "holds", "r": 0.0}))
    diffs = compare_reports(a, b)
    assert diffs and diffs[0][0] == "x.json" and "/v/1" in diffs[0][1]
    (b / "data" / "x.json").write_text(json.dumps({"v": [1.0, 2.0], "s": "fails", "r": 0.0}))
    assert "/s" in compare_reports(a, b)[0][1]
    (b / "data" / "y.json").write_text("{}")
    assert ("y.json", "missing from the committed report") in compare_reports(a, b)
    clean, machine = _split_machine({"wall_time_s": 0.01, "run": {"build_time_s": 1.0, "t_wall_daeF": 2.0, "n": 3,
                                                                   "x": 0.123456789012345}, "timings_s": {"load": 0.1}})
    assert clean == {"run": {"n": 3, "x": 0.123456789}}
    assert set(machine) == {"/wall_time_s", "/run/build_time_s", "/run/t_wall_daeF", "/timings_s"}


def test_committed_report_has_no_machine_data():
    """The committed report: no absolute path, no wall time in data/*.json, README.md or index.html text."""
    rep = ROOT / "reports" / "khan2015"
    if not (rep / "data").is_dir():
        pytest.skip("no committed report")
    for f in sorted((rep / "data").glob("*.json")):
        if f.name.startswith("bench-"):
            continue  # copies of bench/results: recorded benchmark times are their content
        text = f.read_text()
        assert not _has_machine_path(text), f"machine path in {f.name}"
        assert '"wall_time_s"' not in text and '"build_time_s"' not in text, f"wall time in {f.name}"
    md = (rep / "README.md").read_text()
    assert not _has_machine_path(md) and " s; workbench" not in md


@pytest.mark.skipif(os.environ.get("WORKBENCH_CHECK_COMMITTED_REPORT") != "1",
                    reason="full report rebuild (about 80 s): .ci/run runs `workbench report --check` instead")
def test_committed_report_is_what_the_code_builds():
    p = subprocess.run([sys.executable, "-m", "workbench.cli", "report", "--check"], cwd=ROOT, capture_output=True,
                       text=True, env=dict(os.environ, MPLBACKEND="Agg"), timeout=1200)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-2000:]
