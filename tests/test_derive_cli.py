"""`workbench derive` end to end, and its bad-input contract (issue 2, items 8-9).

The CLI runs in a subprocess, as a user runs it: bad input must give exactly one
line on stderr, a non-zero exit, no traceback and no output folder.
"""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "workbench.cli", *args], capture_output=True, text=True, cwd=cwd, env=env, timeout=300
    )


@pytest.fixture(scope="module")
def thesis_json():
    p = run("derive", "--robot", "thesis-arm", "--json")
    assert p.returncode == 0, p.stderr
    return json.loads(p.stdout)


def test_derive_thesis_arm_reports_every_function_and_verdict(thesis_json):
    d = thesis_json
    names = [f["name"] for f in d["functions"]]
    assert names == ["M", "h", "g", "C", "Mdot", "J", "Y", "Ysl", "tau"]
    assert all(f["operations"] > 0 for f in d["functions"])
    ids = {c["id"]: c for c in d["checks"]}
    for pid in ("M-spd", "(3.21)", "(3.22)", "(3.23)", "(3.24)", "tau-linear-pi", "Y-pi=RNEA"):
        assert ids[pid]["verdict"] == "holds", ids[pid]
        assert ids[pid]["evidence"], pid
    assert d["base_parameters"]["rank"] == 6  # planar 2R with gravity
    assert d["base_parameters"]["reproduction_residual"] < 1e-10


def test_closed_form_of_thesis_mass_matrix_matches_mechanics(thesis_json):
    """M11 = m1 l1^2 + m2 (l1^2 + l2^2 + 2 l1 l2 cos q2), checked by SymPy, not by string."""
    import sympy as sp

    m1, m2, l1, l2, q2 = sp.symbols("m1 m2 l1 l2 q2", real=True)
    entries = thesis_json["closed_forms"]["functions"]["M"]["entries"]
    ns = {"m1": m1, "m2": m2, "l1": l1, "l2": l2, "q2": q2, "cos": sp.cos, "sin": sp.sin}
    M11 = sp.sympify(entries[0][0], locals=ns)
    M12 = sp.sympify(entries[0][1], locals=ns)
    assert sp.simplify(M11 - (m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * sp.cos(q2)))) == 0
    assert sp.simplify(M12 - m2 * (l2**2 + l1 * l2 * sp.cos(q2))) == 0
    mathml = thesis_json["closed_forms"]["functions"]["M"]["mathml"]
    assert mathml.startswith("<math") and "<mi>l</mi>" in mathml


def test_derive_out_writes_all_files(tmp_path):
    out = tmp_path / "d"
    p = run("derive", "--robot", "thesis-arm-horizontal", "--out", str(out))
    assert p.returncode == 0, p.stderr
    for f in ("derivation.json", "derivation.md", "closed_forms.tex", "closed_forms.html"):
        assert (out / f).stat().st_size > 0, f
    d = json.loads((out / "derivation.json").read_text())
    # gravity along the joint axes has no effect: g(q) = 0 in closed form
    assert d["closed_forms"]["functions"]["g"]["entries"] == [["0"], ["0"]]
    assert not [x for x in tmp_path.iterdir() if x.name.startswith(".")], "temporary folder left behind"


URDF_FLOATING = """<robot name="f"><link name="a"/><link name="b"><inertial><mass value="1"/>
<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j" type="floating"><parent link="a"/><child link="b"/></joint></robot>"""

URDF_NEG_MASS = """<robot name="n"><link name="a"/><link name="b"><inertial><mass value="-1"/>
<inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
<limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""


@pytest.mark.parametrize(
    "case, args, needle",
    [
        ("missing file", ["--robot", "no/such/robot.urdf"], "not found"),
        ("unknown name", ["--robot", "r2d2"], "known robots"),
        ("malformed xml", ["--robot", "{malformed}"], "malformed"),
        ("floating base", ["--robot", "{floating}"], "floating"),
        ("negative mass", ["--robot", "{negmass}"], "negative mass"),
    ],
)
def test_bad_input_one_line_no_traceback_no_output(tmp_path, case, args, needle):
    (tmp_path / "bad.urdf").write_text("<robot name='x'><link name='a'></robot>")
    (tmp_path / "floating.urdf").write_text(URDF_FLOATING)
    (tmp_path / "negmass.urdf").write_text(URDF_NEG_MASS)
    subs = {"{malformed}": str(tmp_path / "bad.urdf"), "{floating}": str(tmp_path / "floating.urdf"), "{negmass}": str(tmp_path / "negmass.urdf")}
    args = [subs.get(a, a) for a in args]
    out = tmp_path / "out"
    p = run("derive", *args, "--out", str(out))
    assert p.returncode != 0, case
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, (case, p.stderr)
    assert "Traceback" not in p.stderr and needle in lines[0].lower(), (case, lines)
    assert not out.exists(), case


def test_unwritable_output_folder(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    p = run("derive", "--robot", "thesis-arm", "--no-closed-forms", "--out", str(blocker / "sub"))
    assert p.returncode != 0
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "cannot write" in lines[0], p.stderr
