"""Generated C (issue 4 item 3): the bundle, its build, and ``compiled()`` for the simulator.

Independent routes: every generated Function, loaded from the shared library with
``casadi.external``, is compared with the CasADi virtual machine at seeded random
inputs (relative error <= 1e-12); the model Functions also with Pinocchio numerics
(1e-10); the example binary's printed ``tau`` with the VM at the documented state; a
client compiled with ``-Wextra`` includes the header and calls the C API directly.
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import casadi as ca
import numpy as np
import pytest

import workbench as wb
from workbench import codegen as cg
from workbench.errors import WorkbenchError

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc, make")

STRICT = "-std=c99 -pedantic -Wall -Werror -O2"
SEED = 20150407
RTOL = 1e-12


def _make(folder):
    p = subprocess.run(["make", f"CFLAGS={STRICT}", "CC=gcc"], cwd=folder, capture_output=True, text=True)
    assert p.returncode == 0, p.stdout + p.stderr
    return folder


DESIGN_FUNCTIONS = ["controller", "observer", "closed_loop_rhs", "closed_loop_jac"]


def thesis_design():
    """The chapter-5 CHGO case-4 design (its scenario file)."""
    from workbench.loop import scenarios as scn
    from workbench.loop.designs import design_from_scenario

    return design_from_scenario(scn.validate(scn.load_scenario("ch5-chgo-case4")))


@pytest.fixture(scope="module")
def thesis(tmp_path_factory):
    design = thesis_design()
    robot = design.robot
    out = tmp_path_factory.mktemp("bundle") / "thesis"
    manifest = cg.generate_bundle(robot, out, design=design)
    _make(out)
    funs = cg.bundle_functions(robot, design=design)
    _DESIGN[robot.name] = design
    return robot, out, manifest, funs


@pytest.fixture(scope="module")
def ur5(tmp_path_factory):
    robot = wb.load_robot("ur5")
    out = tmp_path_factory.mktemp("bundle") / "ur5"
    manifest = cg.generate_bundle(robot, out, functions=list(cg.MODEL_FUNCTIONS))
    _make(out)
    funs = cg.bundle_functions(robot, list(cg.MODEL_FUNCTIONS))
    return robot, out, manifest, funs


def _random_inputs(robot, fun, seed):
    """Seeded inputs around the documented example state (gains stay positive)."""
    rng = np.random.default_rng(seed)
    base = cg.example_inputs(robot, fun, _DESIGN.get(robot.name))
    out = {}
    for name, val in base.items():
        u = rng.uniform(-1, 1, val.size)
        if name in ("p", "t", "ahat", "etahat"):  # gains and the bounds' estimates stay positive (5.9)-(5.10)
            out[name] = val * (1 + 0.3 * u) + (0.1 * np.abs(u) if name == "t" else 0.0)
        else:
            out[name] = val + 0.4 * u
    return out


_DESIGN = {}


def _vm(fun, inputs):
    res = fun.call({k: ca.DM(v) for k, v in inputs.items()})
    return [np.asarray(ca.DM(res[n]).full()) for n in fun.name_out()]


def _relerr(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.size == b.size, (a.shape, b.shape)
    a, b = a.ravel(order="F"), b.ravel(order="F")
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b))))) if b.size else 0.0


# ---------------------------------------------------------------------------
def test_bundle_contains_every_required_function(thesis):
    robot, out, manifest, funs = thesis
    names = [f["name"] for f in manifest["functions"]]
    required = list(cg.MODEL_FUNCTIONS) + DESIGN_FUNCTIONS
    assert names == required, names
    assert manifest["design"]["components"] == {"controller": "robust_adaptive", "observer": "chgo",
                                                "disturbance": "sinusoid", "reference": "sinusoid"}
    header = (out / "workbench_gen.h").read_text()
    for n in required:
        assert f"int {n}(const casadi_real** arg" in header, n
    for f in manifest["functions"]:
        fun = funs[f["name"]]
        assert [i["name"] for i in f["inputs"]] == fun.name_in()
        assert [o["name"] for o in f["outputs"]] == fun.name_out()
        assert all(not i["name"].startswith("i") or not i["name"][1:].isdigit() for i in f["inputs"]), f
        for k, i in enumerate(f["inputs"]):
            assert i["shape"] == list(fun.size_in(k))
        assert f["instructions"] == fun.n_instructions() > 0
    # model functions keep the symbolic model's input/output names
    sym = robot.symbolic()
    for n, attr in cg.MODEL_FUNCTIONS.items():
        assert funs[n].name_in() == getattr(sym, attr).name_in()
        assert funs[n].name_out() == getattr(sym, attr).name_out()


def test_manifest_hashes_versions_and_layouts(thesis):
    robot, out, manifest, _ = thesis
    import hashlib

    from khan2015_study import control

    on_disk = json.loads((out / "functions.json").read_text())
    assert on_disk == manifest
    assert manifest["robot"] == "thesis-arm" and manifest["casadi_version"] == ca.__version__
    assert not manifest["urdf"].startswith("/"), manifest["urdf"]  # no machine path
    for fn, digest in manifest["sha256"].items():
        assert hashlib.sha256((out / fn).read_bytes()).hexdigest() == digest, fn
    lay = manifest["parameter_layouts"]
    assert lay["controller"] == [[n, s] for n, s in control.controller_layout(2, control.theta_size(robot))]
    assert lay["observer"] == [["L1", 1], ["L2", 1], ["L3", 1], ["L4", 1]]
    cl = thesis_design().closed_loop()
    assert lay["closed_loop_rhs"] == [[n, s] for n, s in cl.param_layout]
    assert manifest["state_layouts"]["closed_loop_rhs"] == [[n, s] for n, s in cl.state_layout]
    # every layout adds up to its Function's parameter input
    sizes = {f["name"]: {i["name"]: i["nnz"] for i in f["inputs"]} for f in manifest["functions"]}
    for name, entries in lay.items():
        assert sum(s for _, s in entries) == sizes[name]["p"], name


@pytest.mark.parametrize("bundle", ["thesis", "ur5"])
def test_shared_library_equals_virtual_machine(bundle, request):
    robot, out, manifest, funs = request.getfixturevalue(bundle)
    lib = str(out / "libworkbench_gen.so")
    for k, (name, fun) in enumerate(funs.items()):
        ext = ca.external(name, lib)
        assert ext.name_in() == fun.name_in() and ext.name_out() == fun.name_out(), name
        for trial in range(3):
            seed = SEED + 100 * k + trial
            x = _random_inputs(robot, fun, seed)
            for o, (a, b) in enumerate(zip(_vm(ext, x), _vm(fun, x))):
                err = _relerr(a, b)
                assert np.all(np.isfinite(b)), f"{name}: VM output not finite (seed {seed})"
                assert err <= RTOL, f"{bundle}/{name} output {fun.name_out(o)}: C vs VM rel. error {err:.3g} (seed {seed})"


@pytest.mark.parametrize("bundle", ["thesis", "ur5"])
def test_model_functions_equal_pinocchio(bundle, request):
    import pinocchio as pin

    robot, out, _, _ = request.getfixturevalue(bundle)
    lib = str(out / "libworkbench_gen.so")
    ext = {n: ca.external(n, lib) for n in cg.MODEL_FUNCTIONS}
    model = robot.model
    data = model.createData()
    Q, V, _ = robot.random_state(SEED, 5)
    for k in range(Q.shape[1]):
        q, v = Q[:, k], V[:, k]
        M = pin.crba(model, data, q)
        M = np.triu(M) + np.triu(M, 1).T
        ref = {
            "mass_matrix": (M, (q,)),
            "nonlinear_effects": (pin.nonLinearEffects(model, data, q, v), (q, v)),
            "gravity": (pin.computeGeneralizedGravity(model, data, q), (q,)),
            "coriolis_matrix": (pin.computeCoriolisMatrix(model, data, q, v).copy(), (q, v)),
            "jacobian": (
                pin.computeFrameJacobian(model, data, q, robot.tip_id, pin.LOCAL_WORLD_ALIGNED).copy(),
                (q,),
            ),
        }
        for name, (expected, args) in ref.items():
            got = np.asarray(ext[name](*args))
            err = _relerr(got.reshape(np.shape(expected)), expected)
            assert err <= 1e-10, f"{bundle}/{name}: C vs Pinocchio error {err:.3g} (seed {SEED}, state {k})"


def test_example_prints_vm_tau_at_documented_state(thesis):
    robot, out, manifest, funs = thesis
    p = subprocess.run(["./example"], cwd=out, capture_output=True, text=True, timeout=30)
    assert p.returncode == 0, p.stderr
    printed = {}
    for line in p.stdout.splitlines():
        name, _, vals = line.partition(" = ")
        printed[name] = np.array([float(v) for v in vals.split()])
    # the design's default point, rebuilt here from the scenario's printed values: case 4 starts
    # at q = [0.5, 0], qd = 0; at t = 0.5 the reference 0.5 [sin t, cos t]; the controller's states
    # ahat = 0.02, etahat = 0.02, Thetahat = 0.01; gains K = 2, Lambda = diag(5, 8), delta = 0.2,
    # sigma = 0.1, gamma_a = gamma_eta = 0.03, Gamma = 0.5
    t = cg.EXAMPLE_T
    state = {
        "t": [t],
        "q": [0.5, 0.0],
        "qd": [0.0, 0.0],
        "qr": 0.5 * np.array([np.sin(t), np.cos(t)]),
        "qrd": 0.5 * np.array([np.cos(t), -np.sin(t)]),
        "qrdd": -0.5 * np.array([np.sin(t), np.cos(t)]),
        "z": [0.02, 0.02, 0.01, 0.01],
        "p": [2.0, 2.0, 5.0, 8.0, 0.2, 0.1, 0.03, 0.03, 0.5, 0.5],
    }
    assert funs["controller"].name_in() == ["t", "q", "qd", "qr", "qrd", "qrdd", "z", "p"]
    for k, v in state.items():
        assert np.allclose(printed[k], v, rtol=1e-15, atol=1e-15), k
    tau = _vm(funs["controller"], state)[0].ravel()
    err = _relerr(printed["tau"], tau)
    assert err <= RTOL, f"example tau {printed['tau']} vs VM {tau}: {err:.3g}"
    assert "t = 0.5" in (out / "example.c").read_text()  # documented in the source comment
    assert np.allclose(manifest["example"]["outputs"]["tau"], tau, rtol=1e-15)


CLIENT = r"""
#include <stdio.h>
#include "workbench_gen.h"
int main(void) {
    const casadi_real q[2] = {0.3, -0.7};
    casadi_real M[4];
    const casadi_real* arg[mass_matrix_SZ_ARG];
    casadi_real* res[mass_matrix_SZ_RES];
    casadi_int iw[mass_matrix_SZ_IW + 1];
    casadi_real w[mass_matrix_SZ_W + 1];
    int mem, i;
    arg[0] = q;
    res[0] = M;
    mass_matrix_incref();
    mem = mass_matrix_checkout();
    if (mass_matrix(arg, res, iw, w, mem)) return 1;
    mass_matrix_release(mem);
    mass_matrix_decref();
    printf("%s", mass_matrix_name_in(0));
    for (i = 0; i < 4; ++i) printf(" %.17g", M[i]);
    printf("\n");
    return 0;
}
"""


def test_header_compiles_in_strict_wextra_client(thesis, tmp_path):
    robot, out, _, funs = thesis
    (tmp_path / "client.c").write_text(CLIENT)
    exe = tmp_path / "client"
    cmd = ["gcc", "-std=c99", "-pedantic", "-Wall", "-Wextra", "-Werror", f"-I{out}", "client.c",
           str(out / "libworkbench_gen.a"), "-lm", "-o", str(exe)]
    p = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    run = subprocess.run([str(exe)], capture_output=True, text=True, timeout=30)
    assert run.returncode == 0
    name, *vals = run.stdout.split()
    assert name == "q"
    M = np.asarray(funs["mass_matrix"]([0.3, -0.7])).ravel(order="F")
    assert _relerr([float(v) for v in vals], M) <= RTOL


def test_bundle_is_atomic_and_bad_input_is_clean(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(WorkbenchError):
        cg.generate_bundle("thesis-arm", blocker / "sub", functions=["mass_matrix"])
    with pytest.raises(WorkbenchError):
        cg.generate_bundle("thesis-arm", blocker, functions=["mass_matrix"])
    with pytest.raises(WorkbenchError, match="unknown function"):
        cg.generate_bundle("thesis-arm", tmp_path / "b", functions=["nope"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def _cli(*args):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "workbench.cli", *args], capture_output=True, text=True, env=env,
                          timeout=300)


def test_cli_codegen_prints_functions_and_rejects_bad_input(tmp_path):
    out = tmp_path / "gen"
    p = _cli("codegen", "--scenario", "ch5-chgo-case4", "--out", str(out))
    assert p.returncode == 0, p.stderr
    for name in list(cg.MODEL_FUNCTIONS) + DESIGN_FUNCTIONS:
        line = next(ln for ln in p.stdout.splitlines() if ln.split() and ln.split()[0] == name)
        assert int(line.split()[1]) > 0 and "operations" in line
    assert (out / "workbench_gen.c").is_file() and (out / "Makefile").is_file()
    bad = _cli("codegen", "--robot", "no-such-robot", "--out", str(tmp_path / "bad"))
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    assert "Traceback" not in bad.stderr and not (tmp_path / "bad").exists()
    (tmp_path / "f").write_text("x")
    bad = _cli("codegen", "--out", str(tmp_path / "f" / "sub"))
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr
    bad = _cli("bench", "--only", "no-such-benchmark", "--out", str(tmp_path / "r"))
    assert bad.returncode == 2 and "unknown benchmark" in bad.stderr


# ---------------------------------------------------------------------------
# compiled()
# ---------------------------------------------------------------------------
@pytest.fixture(scope="module")
def loop():
    from khan2015_study import thesis_loop

    return thesis_loop(wb.load_robot("thesis-arm"))


def test_compiled_function_and_its_generated_jacobian(loop, tmp_path):
    ext = cg.compiled(loop.rhs, cache_dir=tmp_path)
    assert ext.class_name() == "External" and ext.name() == "closed_loop_rhs"
    jac = ext.jacobian()
    assert jac.class_name() == "External" and jac.name() == "jac_closed_loop_rhs"  # generated, not FD
    rng = np.random.default_rng(SEED)
    for trial in range(3):
        x = loop.initial_state([0.5, 0.0], [0.0, 0.0]) + 0.2 * rng.uniform(-1, 1, loop.nx)
        t = float(rng.uniform(0, 3))
        a, b = np.asarray(ext(t, x, loop.p0)), np.asarray(loop.rhs(t, x, loop.p0))
        assert _relerr(a, b) <= RTOL, f"rhs seed {SEED} trial {trial}"
        # Jacobian of an expression built on the external == the closed loop's own J
        xs = ca.MX.sym("x", loop.nx)
        Jf = ca.Function("Jf", [xs], [ca.jacobian(ext(t, xs, loop.p0), xs)])
        err = _relerr(np.asarray(Jf(x)), np.asarray(loop.jac(t, x, loop.p0)))
        assert err <= RTOL, f"jacobian rel. error {err:.3g} (seed {SEED} trial {trial})"
    # the cache is keyed by the source: a second call reuses the library
    libs = sorted(tmp_path.rglob("*.so"))
    again = cg.compiled(loop.rhs, cache_dir=tmp_path)
    assert sorted(tmp_path.rglob("*.so")) == libs and len(libs) == 1
    assert np.allclose(np.asarray(again(0.1, x, loop.p0)), np.asarray(ext(0.1, x, loop.p0)), rtol=0, atol=0)


def test_compiled_rhs_drives_cvodes_with_generated_jacobian(loop, tmp_path, monkeypatch):
    monkeypatch.setenv("WORKBENCH_CACHE", str(tmp_path / "env-cache"))
    ext = cg.compiled(loop.rhs)  # default root from $WORKBENCH_CACHE
    assert list((tmp_path / "env-cache" / "compiled").glob("closed_loop_rhs-*/libclosed_loop_rhs.so"))
    t, x, p = ca.MX.sym("t"), ca.MX.sym("x", loop.nx), ca.MX.sym("p", loop.np)
    grid = np.linspace(0, 0.5, 6)[1:]
    opts = {"abstol": 1e-10, "reltol": 1e-10}
    x0 = loop.initial_state([0.5, 0.0], [0.0, 0.0], {"qhat": [0.45, 0.05]})
    res = {}
    for label, F in (("c", ext), ("vm", loop.rhs)):
        integ = ca.integrator("sim", "cvodes", {"t": t, "x": x, "p": p, "ode": F(t, x, p)}, 0.0, grid, opts)
        res[label] = np.asarray(integ(x0=x0, p=loop.p0)["xf"])
        if label == "c":
            jacF = integ.get_function("jacF")
            calls = [
                jacF.instruction_MX(k).which_function()
                for k in range(jacF.n_instructions())
                if jacF.instruction_MX(k).is_call()
            ]
            assert any(f.name() == "jac_closed_loop_rhs" and f.class_name() == "External" for f in calls), calls
            assert integ.stats()["n_call_jacF"] > 0
            xi = x0 + 0.01
            jv = np.asarray(jacF(0.3, xi, [], loop.p0, [])[0])
            assert _relerr(jv, np.asarray(loop.jac(0.3, xi, loop.p0))) <= RTOL
    assert np.all(np.isfinite(res["c"]))
    err = _relerr(res["c"], res["vm"])
    assert err <= 1e-9, f"CVODES on C vs VM: {err:.3g}"


def test_compiled_rejects_non_functions(tmp_path):
    with pytest.raises(WorkbenchError):
        cg.compiled("not a function", cache_dir=tmp_path)


def test_bench_registry_and_numpy_reference_step_equal_vm():
    """The benchmark's numpy step is the same computation as the Functions (seeded inputs)."""
    from workbench.cli import bench
    from workbench.model.point_masses import point_mass_values

    assert callable(bench.BENCHMARKS["codegen"])
    mod = bench.load_bench_module("bench_codegen.py")
    robot = wb.load_robot("thesis-arm")
    ctrl, obs = mod.study_functions(robot)
    v = point_mass_values(robot)
    step = mod.numpy_step_factory(v["m1"], v["m2"], v["l1"], v["l2"], v["g"])
    for trial in range(3):
        seed = SEED + 7 + trial
        rng = np.random.default_rng(seed)
        ci = {k: v_ * (1 + 0.3 * rng.uniform(-1, 1, v_.size)) if k in ("p", "t", "ahat", "etahat") else v_ + 0.4 * rng.uniform(-1, 1, v_.size)
              for k, v_ in mod.documented_inputs(robot, ctrl).items()}
        oi = {k: v_ * (1 + 0.3 * rng.uniform(-1, 1, v_.size)) if k == "p" else v_ + 0.4 * rng.uniform(-1, 1, v_.size)
              for k, v_ in mod.documented_inputs(robot, obs).items()}
        args = [ci[k] if ci[k].size > 1 or k == "Thetahat" else float(ci[k][0]) for k in ctrl.name_in()]
        got = step(args, [oi[k] for k in obs.name_in()])
        vm_c = _vm(ctrl, ci)
        vm_o = _vm(obs, {**oi, "tau": vm_c[0].ravel()})
        for a, b in zip(got, vm_c + vm_o):
            assert _relerr(a, b) <= 1e-10, f"numpy vs VM (seed {seed})"
    with pytest.raises(WorkbenchError, match="unknown benchmark"):
        bench.run_benchmarks("/nonexistent-unused", only=["nope"])


def test_compiled_same_name_different_functions_coexist(tmp_path):
    """Two closed loops (CHGO, TVHGO) share the name closed_loop_rhs: separate libraries, no mix-up."""
    from khan2015_study import thesis_loop

    robot = wb.load_robot("thesis-arm")
    loops = [thesis_loop(robot, observer=o) for o in ("chgo", "tvhgo")]
    exts = [cg.compiled(c.rhs, cache_dir=tmp_path) for c in loops]
    assert len(list(tmp_path.rglob("libclosed_loop_rhs.so"))) == 2
    rng = np.random.default_rng(SEED + 1)
    for c, e in zip(loops, exts):
        x = c.initial_state([0.5, 0.0], [0.0, 0.0]) + 0.1 * rng.uniform(-1, 1, c.nx)
        assert _relerr(np.asarray(e(0.7, x, c.p0)), np.asarray(c.rhs(0.7, x, c.p0))) <= RTOL, f"seed {SEED + 1}"
