"""``workbench report --design FILE``: the offline report of a user's design.

Sections, each built from a live computation (nothing typed):

* **model** -- the robot (joints, nq, nv, tip), the symbolic model's operation counts and the
  structural property checks with their evidence (:func:`workbench.report.derive.derive`);
* **claims** -- the design file's ``claims()``, if it has one, through the claims engine;
* **simulation** -- the design simulated with CVODES on the generated C (figures, summary, the run
  in 3D: :mod:`workbench.viz`);
* **robustness over the identified set** -- with an identified region (the design's
  ``uncertainty``): tracking over drawn robots, the worst robot, claims over the region and the
  rate limits over it (:mod:`workbench.report.robust`);
* **generated code** -- the C bundle of the design: its functions, the example client built
  with ``make`` and run, its output compared with the CasADi virtual machine, and the hashes.
  The bundle is generated right after the model section and gcc compiles it in the background
  while the claims and the simulation are built (:class:`BundleBuild`); the section comes last.

``timings.json`` records each section's wall time (``codegen``: generating the bundle plus
waiting for gcc and running the example) and the whole command's.
"""
from __future__ import annotations

import html
import os
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

from ..codegen.discrete import DEFAULT_METHOD
from ..errors import WorkbenchError
from .blocks import fmt_period
from .render import Figure, Section, Table

__all__ = ["design_sections", "build_design_report"]


def _fmt(v):
    a = np.atleast_1d(np.asarray(v, dtype=float))
    return ", ".join(f"{x:.4g}" for x in a)


def model_section(design):
    from .derive import derive

    d = derive(design.robot, closed_forms=False)
    r = design.robot
    s = Section("model", "Model", f"Robot '{r.name}': {r.nq} configuration and {r.nv} velocity coordinates, "
                f"tip frame '{r.tip}', from {Path(str(r.urdf)).name}. Every check below is computed from the "
                "Pinocchio model (workbench derive).")
    rows = [[p["id"], p["statement"], p["verdict"], p.get("summary", p.get("method", ""))] for p in d["checks"]]
    s.blocks.append(Table("design-properties", ["id", "statement", "verdict", "evidence"], rows,
                          "Structural properties of the symbolic model, with evidence.", "workbench derive"))
    ops = [[f["name"], str(f["operations"])] for f in d["functions"]]
    s.blocks.append(Table("design-operations", ["function", "SX operations"], ops, "Symbolic model functions.", "workbench derive"))
    s.data["design-derivation"] = {"checks": d["checks"], "functions": d["functions"]}
    return s


def claims_section(design, keep=None):
    """The claims section; ``keep`` (a dict) receives the evaluated ``(claim, verdict)`` pairs under ``"pairs"``."""
    s = Section("claims", "Claims", "The design file's claims(), decided by the claims engine (workbench check).")
    if not design.source:
        s.blocks.append("The design has no file: no claims.")
        return s
    from ..io.files import load_module

    mod = load_module(design.source, what="design file")
    if not hasattr(mod, "claims"):
        s.blocks.append("The design file has no claims().")
        return s
    from ..claims.run import run_check
    from ..claims import record

    pairs = run_check(source=str(design.source))
    if keep is not None:
        keep["pairs"] = pairs
    recs = [record(c, v) for c, v in pairs]
    rows = [[r["id"], r["statement"], r["verdict"] + (" (proven)" if r.get("proven") else ""), r.get("method", "")]
            for r in recs]
    s.blocks.append(Table("design-claims", ["id", "statement", "verdict", "method"], rows,
                          "Claims of the design file with computed verdicts.", f"workbench check --source {Path(design.source).name}"))
    s.data["design-claims"] = recs
    return s


def simulation_section(design, quick=False):
    from ..sim.simulation import simulate

    horizon = min(design.horizon, 2.0) if quick else design.horizon
    with tempfile.TemporaryDirectory(prefix="wb-design-report-") as tmp:
        res = simulate(design, Path(tmp) / "run", horizon=horizon)
        figs = sorted((Path(tmp) / "run").glob("*.png"))
        s = Section("simulation", "Simulation", f"{design.name}: CVODES (BDF, exact Jacobian) on the generated C "
                    f"right-hand side ({res.summary['backend']}), {horizon:g} s.")
        for f in figs:
            s.blocks.append(Figure(f"{design.name}-{f.name}", f.read_bytes(), f"{design.name}: {f.stem.replace('_', ' ')}.",
                                   f"workbench simulate --design {Path(design.source).name if design.source else design.name}"))
    s.blocks.append(animation_block(design, res))
    sm = res.summary
    rows = [["peak |tau| (N m)", _fmt(sm["peak_abs_tau"])], ["rms tracking error", _fmt(sm["rms_tracking_error"])],
            ["final tracking error", _fmt(sm["final_tracking_error"])], ["solver steps", str(sm["solver_stats"].get("nsteps"))]]
    for k in ("max_abs_position_estimation_error", "max_abs_velocity_estimation_error"):
        if k in sm:
            rows.append([k.replace("_", " "), _fmt(sm[k])])
    s.blocks.insert(0, Table("design-simulation", ["quantity", "value"], rows, "Simulation summary.", "workbench simulate --design"))
    s.data["design-simulation"] = {"parameters": res.parameters, "summary": {k: v for k, v in sm.items() if k != "solver_stats"}}
    blocks, data = deployment_blocks(design, res)
    s.blocks += blocks
    s.data["design-deployment-run"] = data
    table, data = mujoco_block(design, res, data.pop("_sampled", None))
    s.blocks.append(table)
    s.data["design-mujoco-run"] = data
    return s


def animation_block(design, res):
    """The run in 3D (:meth:`workbench.sim.results.SimulationResult.animate`: the URDF's collision meshes,
    the reference's and the estimate's ghosts, the tool path) as an ``("html", iframe, markdown)`` block:
    the page embedded in ``index.html`` (offline), a sentence in ``README.md``."""
    import warnings

    from ..viz.scene import AnimationWarning

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", AnimationWarning)  # a missing mesh is said on the page and below
        anim = res.animate(geometry="collision", fps=25)
    cmd = f"workbench simulate --design {Path(design.source).name if design.source else design.name} --animate"
    say = (f"The run in 3D: the plant's arm, translucent ghosts of the reference and of the observer's estimate, "
           f"the tool's path; play, pause, scrub the time, or slow it down ({sum(anim.frames)} frames, "
           f"{anim.size / 1e6:.1f} MB, no network).") + (" " + "; ".join(anim.problems) + "." if anim.problems else "")
    frame = (f'<figure id="fig-{design.name}-animation">{anim.iframe(height=460)}'
             f"<figcaption>{html.escape(say)} Produced by <code>{html.escape(cmd)}</code>.</figcaption></figure>")
    return ("html", frame, f"*{say.replace('The run in 3D', 'The run in 3D (in index.html)')}* Produced by `{cmd}`.")


def mujoco_block(design, cont, sampled):
    """The deployment run on MuJoCo's physics (:mod:`workbench.sim.mujoco_plant`, default options) against
    the same sampled-data run on the workbench's plant (``sampled``) and the continuous ideal (``cont``):
    per run the largest joint difference from the MuJoCo run and the peak torque. A robot MuJoCo
    refuses is one row saying why. ``(table, data)``."""
    import math
    import warnings

    from ..errors import WorkbenchError
    from ..sim.sampled import SampledDataWarning
    from ..sim.simulation import simulate

    T = float(sampled.t[-1]) if sampled is not None else min(float(design.horizon), DEPLOY_HORIZON)
    src = (f"workbench simulate --design {Path(design.source).name if design.source else design.name} --plant mujoco "
           f"--rate {DEPLOY_RATE:g} --step-method {DEPLOY_METHOD} --encoder-counts {DEPLOY_SENSOR['encoder_counts']}")
    head = ["run", "max |q - q MuJoCo| (rad)", "peak |tau| (N m)", "status"]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SampledDataWarning)  # the deployment table names the limits
            mj = simulate(design, horizon=T, sampling={"rate": DEPLOY_RATE, "method": DEPLOY_METHOD},
                          sensor=dict(DEPLOY_SENSOR), plant="mujoco")
    except WorkbenchError as exc:
        return (Table("design-mujoco", head, [["MuJoCo", "-", "-", f"not run: {exc}"]],
                      "The deployment run on MuJoCo's physics: not run.", src), {"status": f"not run: {exc}"})
    pl = mj.parameters["plant"]
    ok = mj.summary["status"] == "ok"
    data = {"mujoco_version": pl["mujoco_version"], "integrator": pl["integrator"], "timestep": pl["timestep"],
            "check": f"M, h within {pl['check']['tolerance']:g} of the model's", "status": mj.summary["status"], "runs": {}}
    rows = []
    for key, label, r in (("mujoco", f"MuJoCo {pl['mujoco_version']} ({pl['integrator']}, {pl['timestep'] * 1e3:g} ms)", mj),
                          ("sampled", "workbench plant, same loop", sampled), ("continuous", "continuous ideal", cont)):
        if r is None:
            continue
        keep = r.t <= T + 1e-12
        qm = np.column_stack([np.interp(r.t[keep], mj.t, mj.x["q"][:, j]) for j in range(mj.x["q"].shape[1])])
        st = r.summary.get("status", "ok")
        diff = float(np.max(np.abs(r.x["q"][keep] - qm))) if ok and st == "ok" else math.nan
        peak = np.max(np.abs(r.x["tau"][keep]), axis=0) if st == "ok" else None
        rows.append([label, "0" if key == "mujoco" and ok else ("-" if math.isnan(diff) else f"{diff:.3g}"),
                     "-" if peak is None else _fmt(peak), st])
        data["runs"][key] = {"max_abs_q_difference": 0.0 if key == "mujoco" and ok else _sig(diff, 3),
                             "peak_abs_tau": None if peak is None else [_sig(v, 4) for v in peak], "status": st}
    cap = (f"The {DEPLOY_RATE:g} Hz deployment run on MuJoCo's physics (the robot's URDF through MuJoCo's importer; "
           f"its M and h within {pl['check']['tolerance']:g} of the model's on seeded states) against the same loop on the workbench's "
           f"plant and the continuous ideal, first {T:g} s.")
    return Table("design-mujoco", head, rows, cap, src), data


#: The deployment run: rate (Hz), step method (the one default,
#: :data:`workbench.codegen.discrete.DEFAULT_METHOD`), sensor, and its longest horizon (s).
DEPLOY_RATE = 1000.0
DEPLOY_METHOD = DEFAULT_METHOD
DEPLOY_SENSOR = {"encoder_counts": 2 ** 17}
DEPLOY_HORIZON = 2.0


def _sig(x, digits):
    """``x`` to ``digits`` significant digits; None for NaN, inf kept (the data are independent of round-off)."""
    import math

    x = float(x)
    if math.isnan(x):
        return None
    return x if not math.isfinite(x) or x == 0 else float(f"{x:.{digits}g}")


def deployment_blocks(design, cont):
    """The design as a robot runs it: the controller step at :data:`DEPLOY_RATE` Hz (:data:`DEPLOY_METHOD`,
    17-bit encoders) on the continuous plant, against the continuous run ``cont`` (the simulation
    section's, over its first :data:`DEPLOY_HORIZON` s), and the largest stable period per step method
    over the sampled run's horizon.

    ``([heading, table, figure], data)``. The limits are those :func:`workbench.simulate` computed for
    its stability warning (``workbench.analysis.rates.rate_limits`` of the design over the run's horizon at
    :data:`workbench.sim.sampled_parts.WARNING_SAMPLES` reference samples, cached on the closed loop); computed
    here only when that cache is absent.
    """
    import math
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..sim.sampled import SampledDataWarning
    from ..sim.simulation import simulate

    T = min(float(design.horizon), DEPLOY_HORIZON, float(cont.t[-1]))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SampledDataWarning)
        res = simulate(design, horizon=T, sampling={"rate": DEPLOY_RATE, "method": DEPLOY_METHOD}, sensor=dict(DEPLOY_SENSOR))
    cl = design.closed_loop()
    from ..sim.sampled_parts import WARNING_SAMPLES, rate_limits_key

    d = design.with_changes(keep_closed_loop=True, horizon=T)
    lim = cl.cached("sampled_rate_limits", dict).get(rate_limits_key(d, DEPLOY_METHOD))
    if not isinstance(lim, dict):  # the simulation did not leave its limits: compute them
        lim = d.rate_limits(samples=WARNING_SAMPLES)
    status = res.summary.get("status", "ok")
    keep = cont.t <= T + 1e-12
    tc, ec = cont.t[keep], cont.x["e"][keep]
    es = np.column_stack([np.interp(tc, res.t, res.x["e"][:, j]) for j in range(ec.shape[1])])
    diff = float(np.max(np.abs(es - ec))) if status == "ok" else math.nan
    src = (f"workbench simulate --design {Path(design.source).name if design.source else design.name} --rate "
           f"{DEPLOY_RATE:g} --step-method {DEPLOY_METHOD} --encoder-counts {DEPLOY_SENSOR['encoder_counts']}")
    bits = int(math.log2(DEPLOY_SENSOR["encoder_counts"]))
    row = [f"{DEPLOY_RATE:g}", DEPLOY_METHOD] + [fmt_period(lim["observer"][m]) for m in ("euler", "rk4", "zoh")] \
        + [fmt_period(lim["closed_loop"][m]) for m in ("euler", "rk4", "zoh")] \
        + ["-" if math.isnan(diff) else f"{diff:.3g}", status]
    table = Table("design-deployment", ["rate (Hz)", "step", "observer: euler (s)", "observer: rk4 (s)", "observer: zoh (s)",
                                        "closed loop: euler (s)", "closed loop: rk4 (s)", "closed loop: zoh (s)",
                                        "max |e - e continuous| (rad)", "status"], [row],
                  f"Largest stable period per step method of the observer and of the sampled-data loop (workbench.analysis.rates, "
                  f"worst over {lim['samples']} reference samples of the {T:g} s run; inf: every period), and the "
                  f"{DEPLOY_RATE:g} Hz run ({DEPLOY_METHOD} step, {bits}-bit encoders) against the continuous one.",
                  src)
    fig, axes = plt.subplots(2, 1, figsize=(7, 5.5), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j in range(ec.shape[1]):
        c = colors[j % len(colors)]
        axes[0].plot(tc, ec[:, j], color=c, lw=1.5, label=f"joint {j + 1}, continuous")
        axes[0].plot(tc, es[:, j], "--", color=c, lw=1.0, label=f"joint {j + 1}, {DEPLOY_RATE / 1000:g} kHz")
        if status == "ok":
            axes[1].semilogy(tc, np.maximum(np.abs(es[:, j] - ec[:, j]), 1e-12), color=c, lw=1.0, label=f"joint {j + 1}")
    axes[0].set_ylabel("qr - q")
    axes[0].set_title(f"{design.name}: sampled at {DEPLOY_RATE:g} Hz ({DEPLOY_METHOD}, {bits}-bit encoders) vs continuous"
                      + ("" if status == "ok" else f"\n{status}"), fontsize=9)
    axes[1].set_ylabel("|e sampled - e continuous|")
    axes[1].set_xlabel("t (s)")
    if status != "ok":
        axes[1].text(0.5, 0.5, status, transform=axes[1].transAxes, ha="center", va="center", fontsize=8, wrap=True)
    if status == "ok" and diff > 0:
        axes[1].set_ylim(bottom=1e-4 * diff)
    for ax in axes:
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6, ncol=3 if ec.shape[1] > 3 else 2, loc="best", framealpha=0.6)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    figure = Figure(f"{design.name}-deployment.png", buf.getvalue(),
                    f"{design.name}: joint errors qr - q sampled at {DEPLOY_RATE:g} Hz ({DEPLOY_METHOD} step, {bits}-bit "
                    f"encoders) against the continuous run, first {T:g} s"
                    + ("." if status == "ok" else f"; the sampled run {status}."), src)
    data = {"rate": DEPLOY_RATE, "method": DEPLOY_METHOD, "sensor": dict(DEPLOY_SENSOR), "horizon": T,
            "observer": {m: _sig(v, 4) for m, v in lim["observer"].items()},
            "closed_loop": {m: _sig(v, 4) for m, v in lim["closed_loop"].items()},
            "rate_limit_samples": lim["samples"], "status": status,
            "max_abs_tracking_difference": _sig(diff, 3),
            "rms_tracking_error": [_sig(v, 4) for v in res.summary["rms_tracking_error"]] if status == "ok" else None,
            "warned_unstable": any(issubclass(w.category, SampledDataWarning) for w in caught)}
    from ..analysis.rates import json_ready

    data = json_ready(data)
    data["_sampled"] = res  # for mujoco_block (not data: simulation_section takes it out)
    return [("heading", "deployment", f"Deployment: sampled at {DEPLOY_RATE:g} Hz"), table, figure], data


class BundleBuild:
    """The design's C bundle generated into a temporary folder and ``make -jN example`` started
    in the background: gcc (the report's longest step) runs while the other sections are built.
    :meth:`finish` waits for it and runs ``./example``; :meth:`close` stops it and removes the folder."""

    def __init__(self, design):
        from ..codegen import generate_bundle

        self.proc = None
        self._tmp = tempfile.TemporaryDirectory(prefix="wb-design-bundle-")
        try:
            self.out = Path(self._tmp.name) / "bundle"
            self.manifest = generate_bundle(design.robot, self.out, design=design)
            self._log = Path(self._tmp.name) / "make.log"
            with open(self._log, "w") as log:  # a file, not a pipe: nobody reads it while make runs
                self.proc = subprocess.Popen(["make", f"-j{max(1, os.cpu_count() or 1)}", "example"], cwd=self.out,
                                             stdout=log, stderr=subprocess.STDOUT, text=True)
        except BaseException:
            self.close()
            raise

    def finish(self):
        """(the bundle's functions.json, what ./example printed); the folder is removed."""
        try:
            if self.proc.wait() != 0:
                last = (self._log.read_text().strip().splitlines() or ["?"])[-1]
                raise WorkbenchError(f"the design's bundle does not build: {last}")
            run = subprocess.run(["./example"], cwd=self.out, capture_output=True, text=True, timeout=60)
            if run.returncode != 0:
                raise WorkbenchError(f"the design's example client failed: {run.stderr.strip()[:200]}")
            return self.manifest, run.stdout
        finally:
            self.close()

    def close(self):
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self._tmp.cleanup()


def start_codegen(design):
    """Generate the design's bundle and start compiling it (:class:`BundleBuild`)."""
    return BundleBuild(design)


def codegen_section(design, build=None):
    """The generated-code section; ``build``: a :class:`BundleBuild` started earlier (default: start one now)."""
    s = Section("codegen", "Generated code", "The design's C bundle (workbench codegen --design): the example client "
                "is built with make and run; its printed outputs are compared with the CasADi virtual machine.")
    man, stdout = (build if build is not None else start_codegen(design)).finish()
    printed = {}
    for line in stdout.splitlines():
        k, _, v = line.partition(" = ")
        printed[k] = np.array([float(x) for x in v.split()])
    ex = man["example"]
    worst = 0.0
    for name, vals in ex["outputs"].items():
        ref = np.asarray(vals, dtype=float)
        got = printed.get(name, np.full(ref.shape, np.nan))
        worst = max(worst, float(np.max(np.abs(got - ref)) / max(1.0, float(np.max(np.abs(ref))))) if ref.size else 0.0)
    rows = [[f["name"], ", ".join(i["name"] for i in f["inputs"]), ", ".join(o["name"] for o in f["outputs"]), str(f["instructions"])]
            for f in man["functions"]]
    s.blocks.append(Table("design-functions", ["function", "inputs", "outputs", "operations"], rows,
                          "Functions of the bundle.", "workbench codegen --design"))
    verdict = "holds" if worst <= 1e-12 else "fails"
    s.blocks.append(Table("design-example", ["check", "verdict", "evidence"],
                          [["example.c (C) == CasADi VM at the design's default point", verdict, f"max rel. difference {worst:.2e}"]],
                          "Generated code against the virtual machine.", "make example && ./example"))
    s.data["design-codegen"] = {"functions": man["functions"], "example": ex, "sha256": man["sha256"], "max_rel_difference": worst}
    return s


def design_sections(design, *, quick=False, progress=None, times=None, robustness=None):
    """The report's sections for ``design`` (module docstring); ``times`` (a dict) receives each
    section's wall time, s; ``robustness``: options of the section over the identified region
    (:mod:`workbench.report.robust`, over the design file's ``robustness()``; checked first)."""
    from .robust import region_of_design, robustness_options, robustness_section

    progress = progress or (lambda name: None)
    times = {} if times is None else times
    out, bundle, kept = [], {}, {}
    ropts = robustness_options(design, robustness)  # bad options: one line, before any work
    robust = (lambda: robustness_section(design, ropts, pairs=kept.get("pairs"))) \
        if region_of_design(design, ropts) is not None else (lambda: None)

    def timed(name, build):
        t0 = time.perf_counter()
        value = build()
        times[name] = times.get(name, 0.0) + time.perf_counter() - t0
        return value

    def start():  # generate the C now; gcc compiles it while claims and simulation are built
        progress("codegen (generating; compiling in the background)")
        bundle["build"] = start_codegen(design)

    try:
        for name, build in (("model", lambda: model_section(design)), ("codegen", start),
                            ("claims", lambda: claims_section(design, kept)), ("simulation", lambda: simulation_section(design, quick)),
                            ("robustness", robust),
                            ("codegen", lambda: codegen_section(design, bundle.pop("build")))):
            if build is not start:
                progress(name)
            section = timed(name, build)
            if section is not None:
                out.append(section)
    finally:
        if bundle.get("build") is not None:  # an earlier section failed: stop gcc, remove the folder
            bundle.pop("build").close()
    return out


def build_design_report(design_file, out, *, quick=False, progress=None, robustness=None):
    """Build the offline report of a design file into ``out`` (atomically); ``robustness``: options of
    the section over the identified region (:data:`workbench.report.robust.OPTIONS`)."""
    from ..loop.designs import load_design
    from .document import write_report

    from ..io.output import check_output_dir

    check_output_dir(out)  # refuse before the work, not after
    started = time.perf_counter()
    design = load_design(design_file)
    times = {"load design": time.perf_counter() - started}
    sections = design_sections(design, quick=quick, progress=progress, times=times, robustness=robustness)
    meta = {"title": f"Design report: {design.name}", "subtitle": design.title or f"{design.name} on robot '{design.robot.name}'",
            "command": f"workbench report --design {Path(design_file).name}" + (" --quick" if quick else "")}
    return write_report(out, sections, meta, section_seconds=times, started=started)
