"""The bundle's large functions (above BUNDLE_O2_MAX_OPS operations) in workbench_gen_large.c,
compiled at -O0 by the Makefile, declared in the one header, and equal to the CasADi VM."""
from __future__ import annotations

import json
import shutil
import subprocess

import casadi as ca
import numpy as np
import pytest

import workbench as wb
from workbench import codegen as cg

SEED = 4711

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc and make")


def _design():
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=[40.0, 30.0], Kd=8.0), observer=wb.observers.luenberger(),
                     reference=wb.references.sinusoid(0.4, 1.0), horizon=1.0, q0=[0.3, 0.2])


def test_large_functions_in_their_own_source(tmp_path, monkeypatch):
    monkeypatch.setattr(cg, "BUNDLE_O2_MAX_OPS", 300)  # the thesis arm's functions are small: split it anyway
    d = _design()
    out = tmp_path / "bundle"
    man = cg.generate_bundle(d.robot, out, design=d)
    ops = {f["name"]: f["instructions"] for f in man["functions"]}
    src = {s["file"]: s for s in man["sources"]}
    assert set(src) == {"workbench_gen.c", "workbench_gen_large.c"}, src
    large = src["workbench_gen_large.c"]["functions"]
    assert large and set(large) == {n for n, k in ops.items() if k > 300}, (large, ops)
    assert set(src["workbench_gen.c"]["functions"]) | set(large) == set(ops)
    assert src["workbench_gen_large.c"]["opt"] == "-O0" and src["workbench_gen.c"]["opt"] == "-O2"
    assert {"workbench_gen.c", "workbench_gen_large.c", "workbench_gen.h", "example.c"} <= set(man["sha256"])
    assert json.loads((out / "functions.json").read_text())["sources"] == man["sources"]
    assert not (out / "workbench_gen_large.h").exists()
    header = (out / "workbench_gen.h").read_text()
    declared = sorted(ln.split("(")[0].split()[-1] for ln in header.splitlines()
                      if ln.startswith("int ") and "(const casadi_real** arg" in ln)
    assert declared == sorted(ops)  # one header declares every function of both sources
    big_src = (out / "workbench_gen_large.c").read_text()
    for n in large:
        assert f"int {n}(const casadi_real** arg" in big_src
        assert f"int {n}(const casadi_real** arg" not in (out / "workbench_gen.c").read_text()
    dry = subprocess.run(["make", "-n", "all"], cwd=out, capture_output=True, text=True)
    assert dry.returncode == 0, dry.stderr
    line = next(x for x in dry.stdout.splitlines() if "-c workbench_gen_large.c" in x)
    assert "-O0" in line.split() and "-Werror" in line.split(), line
    mk = subprocess.run(["make", "-j2", "all"], cwd=out, capture_output=True, text=True)
    assert mk.returncode == 0, mk.stderr
    run = subprocess.run(["./example"], cwd=out, capture_output=True, text=True, timeout=30)
    assert run.returncode == 0, run.stderr
    # every function from the shared library (both objects) equals the VM at seeded random inputs
    rng = np.random.default_rng(SEED)
    funs = cg.bundle_functions(d.robot, None, d)
    for name, f in funs.items():
        ext = ca.external(name, str(out / "libworkbench_gen.so"))
        args = [rng.uniform(-1.0, 1.0, f.size_in(i)) for i in range(f.n_in())]
        for a, b in zip(f.call(args), ext.call(args)):
            a, b = np.asarray(a), np.asarray(b)
            assert np.max(np.abs(a - b), initial=0.0) <= 1e-12 * max(1.0, np.max(np.abs(a), initial=0.0)), f"{name}, seed {SEED}"


def test_small_bundle_is_one_source(tmp_path):
    d = _design()
    man = cg.generate_bundle(d.robot, tmp_path / "b", design=d)
    assert [s["file"] for s in man["sources"]] == ["workbench_gen.c"]
    assert not (tmp_path / "b" / "workbench_gen_large.c").exists()
    assert "workbench_gen_large" not in (tmp_path / "b" / "Makefile").read_text().split("OBJS =", 1)[1].split("\n", 1)[0]
