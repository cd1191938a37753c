"""The discrete-time step (issue 19, part 1): ``design.discretize`` and the bundle's ``controller_step``.

Independent routes:

* euler / rk4: a numpy step that evaluates the closed loop's own ``cl.controller_fn`` and
  ``cl.observer_fn`` numerically (called by input name) and does the Runge-Kutta arithmetic
  in numpy, against ``discretize``'s symbolic composition;
* zoh: ``scipy.linalg.expm`` of the augmented ``[A b; 0 0] dt`` of a model-free linear observer
  whose ``A``, ``b`` are written down by hand here;
* the generated C: ``controller_step`` loaded from the bundle's compiled shared library with
  ``casadi.external`` against the CasADi VM at seeded random inputs;
* ``deploy.c``: compiled with ``-std=c99 -pedantic -Wall -Werror`` and run.

Every random draw is seeded; the seed is in the assertion messages.
"""
from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import scipy.linalg

import workbench as wb
from workbench import codegen as cg
from workbench.errors import WorkbenchError

ROOT = Path(__file__).resolve().parents[1]
SEED = 19_2024
STRICT = "-std=c99 -pedantic -Wall -Werror -O2"
needs_gcc = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None, reason="needs gcc, make")

_DESIGNS = {}


def _design(which):
    if which not in _DESIGNS:
        if which == "ur5":
            from workbench.loop.designs import load_design

            _DESIGNS[which] = load_design(ROOT / "derivations" / "examples" / "ur5_computed_torque.py")
        elif which == "thesis":
            from workbench.loop import scenarios as scn
            from workbench.loop.designs import design_from_scenario

            _DESIGNS[which] = design_from_scenario(scn.validate(scn.load_scenario("ch5-chgo-case4")))
        elif which == "linear":
            _DESIGNS[which] = linear_observer_design()
    return _DESIGNS[which]


L1, L2 = 60.0, 900.0


def linear_observer_design():
    r"""thesis-arm, PD + gravity (no controller states) fed by a model-free linear observer
    :math:`\dot{\hat q} = \hat{\dot q} + L_1 e,\ \dot{\hat{\dot q}} = L_2 e,\ e = y - \hat q`:
    its state equation is linear in z (A constant, b = [L1 y; L2 y])."""

    def law(c):
        e = c.y - c.z["qhat"]
        return {"qhat": c.z["qdhat"] + c.p["L1"] * e, "qdhat": c.p["L2"] * e}

    obs = wb.Observer("linear_free", law, params={"L1": L1, "L2": L2}, states={"qhat": "q", "qdhat": "qd"})
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=40.0, Kd=8.0), observer=obs, horizon=2.0,
                     name="linear_observer")


# ---------------------------------------------------------------------------
# the numpy route
# ---------------------------------------------------------------------------
def _np(x):
    return np.asarray(ca.DM(x).full(), dtype=float).ravel()


class NumpyStep:
    """The step of the issue's contract, in numpy, from the closed loop's controller_fn / observer_fn."""

    def __init__(self, design):
        cl = design.closed_loop()
        self.cfn, self.ofn = cl.controller_fn, cl.observer_fn
        obs, ctrl = cl.components.get("observer"), cl.components["controller"]
        self.nzo = sum(s for _, s in obs.state_layout) if obs is not None else 0
        self.nzc = sum(s for _, s in ctrl.state_layout)
        self.npc = sum(s for _, s in cl.blocks["controller"])

    def _obs(self, s, z, y, yd, u, p):
        ins = {"t": s, "y": y, "yd": yd, "tau": u, "z": z[: self.nzo], "p": p[self.npc:]}
        out = self.ofn.call({k: ca.DM(v) for k, v in ins.items() if k in self.ofn.name_in()})
        return _np(out["z_dot"]), _np(out["qhat"]), _np(out["qdhat"])

    def _est(self, s, z, y, yd, u, p):
        if self.ofn is None:
            return y, yd
        _, qh, qdh = self._obs(s, z, y, yd, u, p)
        return qh, qdh

    def _ctrl(self, s, z, qc, qdc, ref, p):
        ins = {"t": s, "q": qc, "qd": qdc, "qr": ref[0], "qrd": ref[1], "qrdd": ref[2], "z": z[self.nzo:],
               "p": p[: self.npc]}
        out = self.cfn.call({k: ca.DM(v) for k, v in ins.items() if k in self.cfn.name_in()})
        return _np(out["tau"]), (_np(out[self.cfn.name_out(1)]) if self.nzc else np.zeros(0))

    def f(self, s, z, y, yd, u, ref, p):
        parts = []
        if self.ofn is not None:
            parts.append(self._obs(s, z, y, yd, u, p)[0])
        if self.nzc:
            qc, qdc = self._est(s, z, y, yd, u, p)
            parts.append(self._ctrl(s, z, qc, qdc, ref, p)[1])
        return np.concatenate(parts) if parts else np.zeros(0)

    def step(self, method, substeps, dt, t, y, yd, qr, qrd, qrdd, z, p):
        ref = (qr, qrd, qrdd)
        u0 = np.zeros(len(yd))
        qc, qdc = self._est(t, z, y, yd, u0, p)
        tau, _ = self._ctrl(t, z, qc, qdc, ref, p)
        if z.size == 0:
            return tau, z
        if method == "euler":
            return tau, z + dt * self.f(t, z, y, yd, tau, ref, p)
        h, zz, s = dt / substeps, z.copy(), t
        for _ in range(substeps):
            k1 = self.f(s, zz, y, yd, tau, ref, p)
            k2 = self.f(s + h / 2, zz + h / 2 * k1, y, yd, tau, ref, p)
            k3 = self.f(s + h / 2, zz + h / 2 * k2, y, yd, tau, ref, p)
            k4 = self.f(s + h, zz + h * k3, y, yd, tau, ref, p)
            zz = zz + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            s = s + h
        return tau, zz


def _random_point(dc, seed, dt_range=(2e-4, 2e-3)):
    """Seeded step inputs around the design's z0 / p0 (gains and adaptive estimates stay positive)."""
    rng = np.random.default_rng(seed)
    nq, nv = dc.nq, dc.nv
    z = dc.z0.copy()
    off = 0
    for name, size in dc.z_layout:
        sl = slice(off, off + size)
        u = rng.uniform(-1, 1, size)
        z[sl] = z[sl] + 0.1 * u if name in ("qhat", "qdhat") else z[sl] * (1 + 0.3 * u) + 0.01 * np.abs(u)
        off += size
    return {
        "dt": rng.uniform(*dt_range),
        "t": rng.uniform(0.0, 5.0),
        "y": rng.uniform(-1.0, 1.0, nq),
        "yd": rng.uniform(-1.0, 1.0, nv),
        "qr": rng.uniform(-1.0, 1.0, nq),
        "qrd": rng.uniform(-1.0, 1.0, nv),
        "qrdd": rng.uniform(-2.0, 2.0, nv),
        "z": z,
        "p": dc.p0 * (1 + 0.2 * rng.uniform(-1, 1, dc.p0.size)),
    }


def _rel(a, b):
    a, b = np.asarray(a, float).ravel(), np.asarray(b, float).ravel()
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b))))) if b.size else 0.0


# ---------------------------------------------------------------------------
@pytest.mark.parametrize("which,method,substeps", [
    ("ur5", "euler", 1), ("ur5", "rk4", 1), ("ur5", "rk4", 3),
    ("thesis", "euler", 1), ("thesis", "rk4", 2),
])
def test_step_equals_numpy_step(which, method, substeps):
    design = _design(which)
    dc = design.discretize(method, substeps=substeps)
    assert dc.function.name() == "controller_step"
    assert dc.function.name_in() == ["dt", "t", "y", "yd", "qr", "qrd", "qrdd", "z", "p"]
    assert dc.function.name_out() == ["tau", "z_next"]
    assert dc.nz == dc.z0.size == sum(s for _, s in dc.z_layout) > 0
    ref = NumpyStep(design)
    other = "rk4" if method == "euler" else "euler"
    for trial in range(3):
        seed = SEED + trial
        # the CHGO as printed (L4 = 1e8 + 1) has error eigenvalues near -1e8: periods of ~1e-8 s keep the
        # explicit steps finite and the methods distinguishable
        x = _random_point(dc, seed, dt_range=(5e-9, 2e-8) if which == "thesis" else (2e-4, 2e-3))
        tau, zn = dc.step(**x)
        tau_np, zn_np = ref.step(method, substeps, **x)
        assert np.all(np.isfinite(zn_np)) and np.all(np.isfinite(tau_np)), f"numpy step not finite (seed {seed})"
        e_tau, e_z = _rel(tau, tau_np), _rel(zn, zn_np)
        assert e_tau <= 1e-12, f"{which} {method}x{substeps}: tau differs from numpy by {e_tau:.3g} (seed {seed})"
        assert e_z <= 1e-12, f"{which} {method}x{substeps}: z_next differs from numpy by {e_z:.3g} (seed {seed})"
        # the comparison can tell methods apart: the other method's numpy step is farther off
        _, zn_other = ref.step(other, 1, **x)
        gap = _rel(zn_other, zn_np)
        assert gap > 1e3 * max(e_z, 1e-16), f"{which}: {method} vs {other} gap {gap:.3g} too small (seed {seed})"
        assert _rel(zn, x["z"]) > 1e-9, f"z_next == z: the step did nothing (seed {seed})"


def test_z0_p0_and_layouts_follow_the_design():
    design = _design("thesis")
    dc = design.discretize()
    cl = design.closed_loop()
    assert [n for n, _ in dc.z_layout] == ["qhat", "qdhat", "ahat", "etahat", "Thetahat"]
    pfull = design.parameter_values()
    assert np.array_equal(dc.p0, np.concatenate([cl.block_vector("controller", pfull), cl.block_vector("observer", pfull)]))
    x0 = design.initial_state(p=pfull)
    sl = cl.state_slices()
    assert np.array_equal(dc.z0, np.concatenate([x0[sl[n]] for n, _ in dc.z_layout]))


# ---------------------------------------------------------------------------
# zoh
# ---------------------------------------------------------------------------
@pytest.mark.parametrize("dt", [1e-3, 2e-2, 0.2])
def test_zoh_equals_expm_on_a_linear_observer(dt):
    design = _design("linear")
    dc = design.discretize("zoh")
    n = dc.nv
    assert dc.z_layout == [("qhat", n), ("qdhat", n)]
    seed = SEED + int(dt * 1e4)
    x = _random_point(dc, seed)
    x["dt"] = dt
    x["p"] = dc.p0.copy()  # the documented L1, L2 (Kp, Kd do not enter f)
    I, Z = np.eye(n), np.zeros((n, n))
    A = np.block([[-L1 * I, I], [-L2 * I, Z]])
    b = np.concatenate([L1 * x["y"], L2 * x["y"]])
    aug = np.zeros((2 * n + 1, 2 * n + 1))
    aug[: 2 * n, : 2 * n], aug[: 2 * n, 2 * n] = A, b
    E = scipy.linalg.expm(aug * dt)
    z_ref = E[: 2 * n, : 2 * n] @ x["z"] + E[: 2 * n, 2 * n]
    tau, zn = dc.step(**x)
    err = _rel(zn, z_ref)
    assert err <= 1e-12, f"zoh vs scipy expm at dt={dt}: {err:.3g} (seed {seed})"
    tau_e, zn_e = design.discretize("euler").step(**x)
    assert np.array_equal(tau, tau_e), f"zoh and euler give different tau (seed {seed})"
    assert _rel(zn_e, z_ref) > 1e3 * max(err, 1e-16), f"euler as exact as zoh at dt={dt}? (seed {seed})"
    if dt >= 0.2:  # beyond euler's limit 2/|lambda| (lambda = -30 +- 0i double root: 1/15 s): zoh stays bounded
        assert np.max(np.abs(zn)) < 10 * max(1.0, np.max(np.abs(x["z"])) + np.max(np.abs(x["y"])))


@pytest.mark.parametrize("which", ["thesis", "ur5"])
def test_zoh_refused_on_nonlinear_observers(which):
    design = _design(which)
    with pytest.raises(WorkbenchError) as info:
        design.discretize("zoh")
    msg = str(info.value)
    assert "\n" not in msg and "linear in z" in msg and "zoh" in msg, msg


def test_discretize_bad_arguments():
    design = _design("linear")
    for kw, part in ((dict(method="bogus"), "unknown step method"), (dict(method="euler", substeps=2), "rk4"),
                     (dict(method="rk4", substeps=0), "substeps"), (dict(method="rk4", substeps=1.5), "substeps")):
        with pytest.raises(WorkbenchError, match=part):
            design.discretize(**kw)


# ---------------------------------------------------------------------------
# the C bundle
# ---------------------------------------------------------------------------
def _bundle(tmp_path, which, **kw):
    design = _design(which)
    out = tmp_path / f"{which}-{kw.get('step_method', 'default')}"
    man = cg.generate_bundle(design.robot, out, functions=["controller"], design=design, **kw)
    return design, out, man


def _make(folder, *targets):
    p = subprocess.run(["make", f"CFLAGS={STRICT}", "CC=gcc", *targets], cwd=folder, capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stdout + p.stderr
    return p


@needs_gcc
@pytest.mark.parametrize("which,kw", [
    ("thesis", {}),
    ("ur5", {"step_method": "rk4", "substeps": 2}),
    ("linear", {"step_method": "zoh"}),
])
def test_c_controller_step_equals_vm(tmp_path, which, kw):
    design, out, man = _bundle(tmp_path, which, **kw)
    method, substeps = kw.get("step_method", "euler"), kw.get("substeps", 1)
    dc = design.discretize(method, substeps=substeps)
    sec = man["controller_step"]
    assert json.loads((out / "functions.json").read_text())["controller_step"] == sec
    assert (sec["method"], sec["substeps"], sec["default_method"]) == (method, substeps, "euler")
    assert sec["inputs"] == {n: int(dc.function.sparsity_in(i).nnz()) for i, n in enumerate(dc.function.name_in())}
    assert list(sec["inputs"]) == ["dt", "t", "y", "yd", "qr", "qrd", "qrdd", "z", "p"]
    assert list(sec["outputs"]) == ["tau", "z_next"]
    assert [[n, s] for n, s, _ in sec["z_layout"]] == [[n, s] for n, s in dc.z_layout]
    assert [[n, s] for n, s, _ in sec["p_layout"]] == [[n, s] for n, s in dc.p_layout]
    assert [k for _, _, k in sec["z_layout"]] == list(np.cumsum([0] + [s for _, s in dc.z_layout])[:-1])
    assert sec["p0"] == dc.p0.tolist() and sec["z0"] == dc.z0.tolist()
    assert sec["work"] == {"sz_arg": dc.function.sz_arg(), "sz_res": dc.function.sz_res(),
                           "sz_iw": dc.function.sz_iw(), "sz_w": dc.function.sz_w()}
    # the rest of the bundle's contract is unchanged: controller_step is in its own source and header
    assert "controller_step" not in [f["name"] for f in man["functions"]]
    assert "controller_step" not in (out / "workbench_gen.h").read_text()
    src = (out / "controller_step.c").read_text()
    assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", src), "controller_step.c allocates"
    assert re.findall(r"#include\s*<([^>]+)>", src) == ["math.h"]
    header = (out / "controller_step.h").read_text()
    assert "controller_step_work(&sz_arg, &sz_res, &sz_iw, &sz_w)" in header
    assert "int controller_step(const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* w, int mem);" in header
    _make(out, "libworkbench_gen.so")
    ext = ca.external("controller_step", str(out / "libworkbench_gen.so"))
    assert ext.name_in() == dc.function.name_in() and ext.name_out() == dc.function.name_out()
    worst = 0.0
    for trial in range(5):
        seed = SEED + 1000 + trial
        x = _random_point(dc, seed, dt_range=(5e-9, 2e-8) if which == "thesis" else (2e-4, 2e-3))
        a = ext.call({k: ca.DM(v) for k, v in x.items()})
        b = dc.function.call({k: ca.DM(v) for k, v in x.items()})
        for name in ("tau", "z_next"):
            va, vb = _np(a[name]), _np(b[name])
            assert np.all(np.isfinite(vb)), f"{which}: VM {name} not finite (seed {seed})"
            rel = float(np.max(np.abs(va - vb) / np.maximum(np.abs(vb), 1e-300))) if vb.size else 0.0
            worst = max(worst, rel)
            assert rel <= 1e-15, f"{which}/{method}: C vs VM {name} rel. error {rel:.3g} (seed {seed})"
    # and the compiled step is the one the design's Python step makes
    x = _random_point(dc, SEED + 2000)
    assert _rel(_np(ext.call({k: ca.DM(v) for k, v in x.items()})["z_next"]), dc.step(**x)[1]) <= 1e-15, SEED + 2000


@needs_gcc
@pytest.mark.parametrize("which,status", [("ur5", "finite"), ("thesis", "diverged")])
def test_deploy_compiles_strict_and_runs(tmp_path, which, status):
    design, out, man = _bundle(tmp_path, which)
    dep = man["controller_step"]["deploy"]
    assert dep["file"] == "deploy.c" and dep["make"] == "make deploy" and "stub" in dep["plant"]
    text = (out / "deploy.c").read_text()
    assert text.index("#define _POSIX_C_SOURCE") < text.index("#include")
    assert "CLOCK_MONOTONIC" in text and "POSIX" in text
    loop = text[text.index("for (k = 0; k < steps; ++k)"):text.index("controller_step_release(mem);")]
    assert "malloc" not in loop and "controller_step(arg, res, iw, w, mem)" in loop  # buffers made before the loop
    p = _make(out, "deploy")
    assert "-std=c99 -pedantic -Wall -Werror" in p.stdout, p.stdout
    run = subprocess.run(["./deploy", "300"], cwd=out, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stdout + run.stderr
    m = re.search(r"^time per call: mean ([0-9.]+) us, min ([0-9.]+) us, max ([0-9.]+) us \((\d+) calls", run.stdout, re.M)
    assert m, run.stdout
    mean, lo, hi, calls = float(m[1]), float(m[2]), float(m[3]), int(m[4])
    assert 0 < lo <= mean <= hi, run.stdout
    assert re.search(rf"^status: {status}", run.stdout, re.M), run.stdout
    if status == "finite":
        assert calls == 300, run.stdout
        err = float(re.search(r"max \|qr - q\| = (\S+)", run.stdout)[1])
        # the stub plant is the nominal model and the design computed torque on it: it tracks
        assert np.isfinite(err) and err < 1e-2, run.stdout
    else:  # the CHGO as printed (L4 = 1e8 + 1) has no stable euler step at 1 kHz (issue 19)
        assert calls < 300, run.stdout
    bad = subprocess.run(["./deploy", "-3"], cwd=out, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and len(bad.stderr.strip().splitlines()) == 1, bad.stderr


# ---------------------------------------------------------------------------
# the command line
# ---------------------------------------------------------------------------
def _cli(*args):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run([sys.executable, "-m", "workbench.cli", *args], capture_output=True, text=True, env=env,
                          timeout=600)


UR5 = str(ROOT / "derivations" / "examples" / "ur5_computed_torque.py")


@pytest.mark.parametrize("args,needle", [
    (["--design", UR5, "--step-method", "bogus"], "bogus"),
    (["--design", UR5, "--step-method", "zoh"], "linear in z"),
    (["--design", UR5, "--step-method", "euler", "--substeps", "2"], "substeps"),
    (["--robot", "thesis-arm", "--step-method", "rk4"], "needs a design"),
])
def test_codegen_cli_bad_step_input(tmp_path, args, needle):
    out = tmp_path / "x"
    p = _cli("codegen", *args, "--out", str(out))
    assert p.returncode == 2, p.stdout + p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], p.stderr
    assert not out.exists(), "output folder written on bad input"
    assert not any(tmp_path.iterdir()), list(tmp_path.iterdir())


def test_codegen_cli_step_method(tmp_path):
    out = tmp_path / "x"
    p = _cli("codegen", "--scenario", "ch5-chgo-case4", "--out", str(out), "--step-method", "rk4", "--substeps", "3")
    assert p.returncode == 0, p.stderr
    assert "controller_step (rk4, 3 substeps)" in p.stdout, p.stdout
    man = json.loads((out / "functions.json").read_text())
    sec = man["controller_step"]
    assert (sec["method"], sec["substeps"]) == ("rk4", 3)
    assert (out / "deploy.c").is_file() and "controller_step.o" in (out / "Makefile").read_text()
    for fn in ("controller_step.c", "controller_step.h", "deploy.c"):
        assert fn in man["sha256"], fn


def test_one_default_step_method_everywhere():
    """discretize, Design.discretize, the bundle's step, sampled runs, the sampled maps and the design
    report's deployment run share workbench.codegen.discrete.DEFAULT_METHOD, and the CLI help and the
    docs name that one (issue 28: the defaults once simulated one controller and exported another)."""
    import inspect
    from pathlib import Path

    from click.testing import CliRunner

    from workbench.analysis import sampled_maps
    from workbench.cli import cli
    from workbench.codegen import discrete, step
    from workbench.report import design as design_report
    from workbench.sim.sampled_settings import DEFAULTS

    m = discrete.DEFAULT_METHOD
    assert m in discrete.METHODS
    assert inspect.signature(discrete.discretize).parameters["method"].default == m
    for f in (sampled_maps.observer_map, sampled_maps.sampled_loop_map):
        assert inspect.signature(f).parameters["method"].default == m, f.__name__
    assert step.DEFAULT_METHOD == DEFAULTS["method"] == design_report.DEPLOY_METHOD == m
    d = wb.Design("thesis-arm", wb.controllers.pd_gravity(), observer=wb.observers.luenberger(), horizon=0.1)
    assert d.discretize().method == step.prepare_step(d).dc.method == m
    for cmd in ("codegen", "simulate"):
        out = CliRunner().invoke(cli, [cmd, "--help"], terminal_width=200).output
        text = " ".join(out[out.index("--step-method ["):].split())  # the option, not the docstring
        assert f"default: {m})" in text[:300] or f"default {m}]" in text[:300], (cmd, text[:300])
    root = Path(__file__).resolve().parent.parent
    assert f"defaults to `\"{m}\"`" in (root / "docs" / "guide" / "simulation.md").read_text()
    assert f"default method is `{m}` everywhere" in (root / "docs" / "guide" / "codegen.md").read_text()
