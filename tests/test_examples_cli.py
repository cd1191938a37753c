"""The two example designs through the command line, as a user runs them (issue 10, item 7):
simulate on generated C, export the controller with a working example.c, check the file's two
claims, and build the design's report. The example binary's tau is compared with the CasADi VM
evaluation of the same controller at the printed inputs (an independent route: the VM)."""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from workbench.io.files import project_root

EXAMPLES = project_root() / "derivations" / "examples"
pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc and make")


def _cli(*args, cwd=None):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "workbench.cli", *args], capture_output=True, text=True, env=env,
                          timeout=900, cwd=cwd)


@pytest.mark.parametrize("name", ["ur5_computed_torque", "panda_pd_gravity"])
def test_example_design_end_to_end(name, tmp_path):
    f = EXAMPLES / f"{name}.py"
    p = _cli("simulate", "--design", str(f), "--out", str(tmp_path / "sim"))
    assert p.returncode == 0, p.stderr
    s = json.loads((tmp_path / "sim" / "summary.json").read_text())
    assert s["summary"]["backend"] == "c"
    assert np.all(np.isfinite(s["summary"]["peak_abs_tau"]))
    out = tmp_path / "gen"
    p = _cli("codegen", "--design", str(f), "--out", str(out))
    assert p.returncode == 0, p.stderr
    mk = subprocess.run(["make", "example"], cwd=out, capture_output=True, text=True)
    assert mk.returncode == 0, mk.stderr
    run = subprocess.run(["./example"], cwd=out, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    printed = {ln.partition(" = ")[0]: np.array([float(v) for v in ln.partition(" = ")[2].split()]) for ln in run.stdout.splitlines()}
    man = json.loads((out / "functions.json").read_text())
    ctrl = next(fn for fn in man["functions"] if fn["name"] == "controller")
    names = [i["name"] for i in ctrl["inputs"]]
    assert names == ["t", "q", "qd", "qr", "qrd", "qrdd", "p"]
    import workbench as wb

    design = wb.load_design(f)
    fun = design.closed_loop().controller_fn
    tau = np.asarray(fun(*[printed[k] for k in names])).ravel()
    assert np.abs(printed["tau"] - tau).max() <= 1e-12 * max(1.0, np.abs(tau).max())
    p = _cli("check", "--source", str(f), "--json")
    assert p.returncode == 0, p.stderr
    claims = json.loads(p.stdout)["claims"]
    assert len(claims) == 2 and all(c["verdict"] == "holds" for c in claims), [(c["id"], c["verdict"]) for c in claims]
    rep = tmp_path / "rep"
    p = _cli("report", "--design", str(f), "--out", str(rep), "--quick")
    assert p.returncode == 0, p.stderr
    html = (rep / "index.html").read_text()
    assert "Generated code" in html and "Claims" in html
    ex = json.loads((rep / "data" / "design-example.json").read_text())
    assert ex["rows"][0][1] == "holds"
