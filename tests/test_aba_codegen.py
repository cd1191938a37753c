"""Generated C of forward dynamics and derivatives, and ``compiled()`` / ``ode_function()``.

Independent routes: the shared library's ``forward_dynamics``, ``inverse_mass_matrix``,
``rnea_derivatives`` and ``aba_derivatives`` (loaded with ``casadi.external``) against
the CasADi VM (relative 1e-12) and Pinocchio (1e-9) at seeded states; the example
binary's printed ``qdd`` against the VM; CVODES on ``ode_function`` against CVODES on
the VM; its parameter derivatives against the VM's AD.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import workbench as wb
from workbench import codegen as cg
from workbench.codegen.sources import generate_sources
from workbench.errors import WorkbenchError

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc, make")

NEW = ["forward_dynamics", "inverse_mass_matrix", "rnea_derivatives", "aba_derivatives"]
SEED = 20261217


def _relerr(a, b):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.size == b.size, (a.shape, b.shape)
    a, b = a.ravel(order="F"), b.reshape(a.shape).ravel(order="F") if b.shape == a.shape else b.ravel()
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


@pytest.fixture(scope="module")
def xarm(tmp_path_factory):
    robot = wb.load_robot("xarm7")
    out = tmp_path_factory.mktemp("bundle") / "xarm7"
    manifest = cg.generate_bundle(robot, out, functions=NEW)
    p = subprocess.run(["make", "CC=gcc"], cwd=out, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    return robot, out, manifest


def test_model_table_registers_the_new_functions():
    assert {cg.MODEL_FUNCTIONS[n] for n in NEW} == {"aba", "Minv", "rnea_derivatives", "aba_derivatives"}
    funs = cg.model_functions(wb.load_robot("thesis-arm"))
    assert funs["forward_dynamics"].name_in() == ["q", "v", "tau"] and funs["forward_dynamics"].name_out() == ["qdd"]
    assert funs["aba_derivatives"].name_out() == ["dqdd_dq", "dqdd_dv", "dqdd_dtau"]
    assert funs["inverse_mass_matrix"].name_out() == ["Minv"]


def test_bundle_library_equals_vm_and_pinocchio(xarm):
    robot, out, manifest = xarm
    lib = str(out / f"lib{cg.BUNDLE_NAME}.so")
    assert [f["name"] for f in manifest["functions"]] == NEW
    sym = robot.symbolic()
    model, data = robot.model, robot.model.createData()
    rng = np.random.default_rng(SEED)
    ext = {n: ca.external(n, lib) for n in NEW}
    for k in range(30):
        q = pin.integrate(model, pin.neutral(model), rng.uniform(-np.pi, np.pi, model.nv))
        v, tau = rng.uniform(-2, 2, model.nv), rng.uniform(-20, 20, model.nv)
        vm = {
            "forward_dynamics": sym.aba(q, v, tau),
            "inverse_mass_matrix": sym.Minv(q),
            "rnea_derivatives": sym.rnea_derivatives(q, v, tau),
            "aba_derivatives": sym.aba_derivatives(q, v, tau),
        }
        c = {
            "forward_dynamics": ext["forward_dynamics"](q, v, tau),
            "inverse_mass_matrix": ext["inverse_mass_matrix"](q),
            "rnea_derivatives": ext["rnea_derivatives"](q, v, tau),
            "aba_derivatives": ext["aba_derivatives"](q, v, tau),
        }
        for n in NEW:
            a, b = (x if isinstance(x, tuple) else (x,) for x in (c[n], vm[n]))
            for i, (x, y) in enumerate(zip(a, b)):
                assert _relerr(x, y) <= 1e-12, f"{n} output {i}: C vs VM (seed {SEED}, state {k})"
        assert _relerr(c["forward_dynamics"], pin.aba(model, data, q, v, tau)) <= 1e-9, f"seed {SEED}, state {k}"
        dq, dv, dt = pin.computeABADerivatives(model, data, q, v, tau)
        for x, y in zip(c["aba_derivatives"], (dq, dv, dt)):
            assert _relerr(x, y) <= 1e-9, f"aba_derivatives C vs Pinocchio (seed {SEED}, state {k})"
        dq, dv, _ = pin.computeRNEADerivatives(model, data, q, v, tau)
        for x, y in zip(c["rnea_derivatives"][:2], (dq, dv)):
            assert _relerr(x, y) <= 1e-9, f"rnea_derivatives C vs Pinocchio (seed {SEED}, state {k})"


def test_example_and_manifest_handle_multi_output_functions(xarm):
    robot, out, manifest = xarm
    assert manifest["example"]["function"] == "forward_dynamics"
    on_disk = json.loads((out / "functions.json").read_text())
    ad = next(f for f in on_disk["functions"] if f["name"] == "aba_derivatives")
    assert [o["name"] for o in ad["outputs"]] == ["dqdd_dq", "dqdd_dv", "dqdd_dtau"]
    assert all(o["shape"] == [7, 7] for o in ad["outputs"])
    run = subprocess.run(["./example"], cwd=out, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    line = next(l for l in run.stdout.splitlines() if l.startswith("qdd ="))
    printed = np.array([float(x) for x in line.split("=")[1].split()])
    ins = manifest["example"]["inputs"]
    want = np.asarray(robot.symbolic().aba(ins["q"], ins["v"], ins["tau"])).ravel()
    assert _relerr(printed, want) <= 1e-12
    np.testing.assert_array_equal(printed, manifest["example"]["outputs"]["qdd"])


# ----------------------------------------------------------------------------
# compiled(): optimisation level, progress, interruption
def _small():
    x = ca.SX.sym("x", 3)
    p = ca.SX.sym("p", 2)
    t = ca.SX.sym("t")
    return ca.Function("small_rhs", [t, x, p], [ca.vertcat(x[1], -p[0] * ca.sin(x[0]) - p[1] * x[1] + t, x[0] * x[2])],
                       ["t", "x", "p"], ["xdot"])


def test_opt_level_argument_env_and_bad_values(tmp_path, monkeypatch, capsys):
    f = _small()
    e1 = cg.compiled(f, cache_dir=tmp_path, opt="O1")
    monkeypatch.setenv("WORKBENCH_OPT", "-O0")
    e0 = cg.compiled(f, cache_dir=tmp_path)
    libs = sorted(tmp_path.rglob("libsmall_rhs.so"))
    assert len(libs) == 2, "the optimisation level is part of the cache key"
    err = capsys.readouterr().err
    assert "compiling small_rhs" in err and "gcc -O1" in err and "gcc -O0" in err
    x = [0.3, -0.2, 0.5]
    assert np.allclose(np.asarray(e0(0.1, x, [2, 3])), np.asarray(e1(0.1, x, [2, 3])), rtol=1e-15, atol=0)
    with pytest.raises(WorkbenchError, match=r"\$WORKBENCH_OPT must be one of"):
        monkeypatch.setenv("WORKBENCH_OPT", "-O9")
        cg.compiled(f, cache_dir=tmp_path)
    monkeypatch.delenv("WORKBENCH_OPT")
    with pytest.raises(WorkbenchError, match="opt must be one of"):
        cg.compiled(f, cache_dir=tmp_path, opt="fast")
    cg.compiled(f, cache_dir=tmp_path, opt=1)  # cached: no message
    assert capsys.readouterr().err == ""


def test_interrupted_build_kills_gcc_and_leaves_the_cache_clean(tmp_path, monkeypatch):
    started = []
    real = subprocess.Popen

    class Interrupted(real):
        def __init__(self, *a, **kw):
            super().__init__(*a, **kw)
            started.append(self)

        def communicate(self, *a, **kw):
            raise KeyboardInterrupt

    monkeypatch.setattr(subprocess, "Popen", Interrupted)
    with pytest.raises(KeyboardInterrupt):
        cg.compiled(_small(), cache_dir=tmp_path, progress=False)
    assert started and started[0].returncode is not None, "gcc was left running"
    assert list((tmp_path / "compiled").iterdir()) == [], "temporary build folder left in the cache"


def test_jac_wrt_and_ode_function_drive_cvodes(tmp_path):
    from khan2015_study import thesis_loop

    loop = thesis_loop(wb.load_robot("thesis-arm"))
    ext, jac = cg.compiled(loop.rhs, cache_dir=tmp_path, jac_wrt="x", progress=False)
    assert jac.name() == "closed_loop_rhs_jac_x" and jac.size_out(0) == (loop.nx, loop.nx)
    rng = np.random.default_rng(SEED)
    x0 = loop.initial_state([0.5, 0.0], [0.0, 0.0], {"qhat": [0.45, 0.05]})
    for k in range(3):
        x = x0 + 0.1 * rng.uniform(-1, 1, loop.nx)
        assert _relerr(jac(0.4, x, loop.p0), _jx(loop, 0.4, x)) <= 1e-12, f"seed {SEED}, trial {k}"
        assert _relerr(ext(0.4, x, loop.p0), loop.rhs(0.4, x, loop.p0)) <= 1e-12, f"seed {SEED}, trial {k}"
    F = cg.ode_function(loop.rhs, cache_dir=tmp_path, progress=False)
    assert F.name_in() == ["t", "x", "p"] and F.name_out() == loop.rhs.name_out()
    t, x, p = ca.MX.sym("t"), ca.MX.sym("x", loop.nx), ca.MX.sym("p", loop.np)
    grid = np.linspace(0, 0.5, 6)[1:]
    res = {}
    for label, G in (("c", F), ("vm", loop.rhs)):
        integ = ca.integrator("sim", "cvodes", {"t": t, "x": x, "p": p, "ode": G(t, x, p)}, 0.0, grid,
                              {"abstol": 1e-10, "reltol": 1e-10})
        res[label] = np.asarray(integ(x0=x0, p=loop.p0)["xf"])
        if label == "c":
            assert integ.stats()["n_call_jacF"] > 0
    assert _relerr(res["c"], res["vm"]) <= 1e-9
    fwd = F._keep
    assert fwd and sum(f.calls for f in fwd) > 0, "CVODES did not use the compiled Jacobian"
    assert sum(f.vm_calls for f in fwd) == 0, "the state Jacobian needed the VM"
    # derivatives w.r.t. p (and t) are exact, not zero
    xs, ps, ts = ca.MX.sym("x", loop.nx), ca.MX.sym("p", loop.np), ca.MX.sym("t")
    J = ca.Function("J", [ts, xs, ps], [ca.jacobian(F(ts, xs, ps), ps), ca.jacobian(F(ts, xs, ps), ts)])
    Jvm = ca.Function("J", [ts, xs, ps], [ca.jacobian(loop.rhs(ts, xs, ps), ps), ca.jacobian(loop.rhs(ts, xs, ps), ts)])
    xi = x0 + 0.01
    got, want = J(0.3, xi, loop.p0), Jvm(0.3, xi, loop.p0)
    assert float(ca.norm_inf(want[0])) > 1.0
    for a, b in zip(got, want):
        assert _relerr(a, b) <= 1e-12
    with pytest.raises(WorkbenchError, match="has no input 'z'"):
        cg.ode_function(loop.rhs, wrt="z", cache_dir=tmp_path)


def _jx(loop, t, x):
    xs = ca.SX.sym("x", loop.nx)
    return np.asarray(ca.Function("j", [xs], [ca.jacobian(loop.rhs(t, xs, loop.p0), xs)])(x))


def test_composed_aba_derivatives_equal_fused_in_c(tmp_path):
    """Above the inlining limit, aba_derivatives calls the bundle's forward_dynamics,
    inverse_mass_matrix and rnea_derivatives; generated C equals the fused SX graph."""
    robot = wb.load_robot("ur5")
    fused = cg.model_functions(robot)["aba_derivatives"]
    funs = cg.model_functions(robot, inline_max_ops=10)
    comp = funs["aba_derivatives"]
    assert comp.class_name() == "MXFunction" and fused.class_name() == "SXFunction"
    assert comp.name_in() == fused.name_in() and comp.name_out() == fused.name_out()
    src = generate_sources(funs, tmp_path, name="b")
    text = src.read_text()
    assert text.count("int rnea_derivatives(") == 1  # called, not duplicated
    lib = tmp_path / "libb.so"
    subprocess.run(["gcc", "-O1", "-fPIC", "-shared", str(src), "-o", str(lib), "-lm"], check=True)
    ext = ca.external("aba_derivatives", str(lib))
    rng = np.random.default_rng(SEED + 5)
    model = robot.model
    for k in range(10):
        q = pin.integrate(model, pin.neutral(model), rng.uniform(-np.pi, np.pi, model.nv))
        v, tau = rng.uniform(-2, 2, model.nv), rng.uniform(-20, 20, model.nv)
        for a, b in zip(ext(q, v, tau), fused(q, v, tau)):
            assert _relerr(a, b) <= 1e-12, f"seed {SEED + 5}, state {k}"


def test_pinocchio_cpp_bench_skips_with_its_reason(tmp_path, monkeypatch):
    """Without the pin wheel's C++ files the benchmark writes its reason, not a failure."""
    from workbench.cli.bench import BENCHMARKS, load_bench_module

    assert "pinocchio_cpp" in BENCHMARKS and "growth" in BENCHMARKS
    mod = load_bench_module("bench_pinocchio_cpp.py")
    monkeypatch.setattr(mod, "_prefix", lambda: None)
    res = mod.run(tmp_path, log=lambda msg: None)
    assert "pin wheel" in res["skipped"]
    assert json.loads((tmp_path / "pinocchio_cpp.json").read_text())["skipped"] == res["skipped"]


def test_growth_op_counts_and_exponent_fit(tmp_path):
    """Op counts are deterministic: RNEA and ABA grow about linearly from 6 to 12 joints,
    CRBA faster; the exponent fit recovers a known power law."""
    from workbench.cli.bench import load_bench_module

    mod = load_bench_module("bench_growth.py")
    assert abs(mod.fit_exponent([2, 4, 8], [3 * 2**2.5, 3 * 4**2.5, 3 * 8**2.5]) - 2.5) < 1e-12
    c6, c12 = mod.op_counts(6, tmp_path), mod.op_counts(12, tmp_path)
    k = {name: np.log(c12[name] / c6[name]) / np.log(2) for name in c6}
    assert k["rnea"] < 1.3 and k["aba"] < 1.3, k
    assert k["crba"] > k["rnea"], k
