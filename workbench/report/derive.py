"""``workbench derive``: the derivation of one robot, with its evidence.

For a robot: the sizes and operation counts of every symbolic Function, the
derivation and check timings, the structural-property verdicts with evidence
(:mod:`workbench.model.properties`), the base-parameter set
(:mod:`workbench.model.regressor`), and for ``nv <= 3`` closed forms (SymPy, printed
as LaTeX and MathML). For a robot that declares a parameterization in its registry
entry (:attr:`workbench.Robot.parameterization`, e.g. ``"point-masses"``) the closed
forms use its symbols (masses, lengths and gravity: ``robot.symbolic("point-masses")``).

Outputs: a text report on stdout (or JSON with ``--json``); with ``--out DIR``
the files ``derivation.json``, ``derivation.md``, ``closed_forms.tex`` and
``closed_forms.html`` (MathML), written atomically.
"""
from __future__ import annotations

import json
import time
from pathlib import Path

import click
import numpy as np

from ..errors import WorkbenchError
from ..io.output import atomic_output_dir
from ..io.paths import portable_path

__all__ = ["derive", "derive_command", "render_markdown"]

CLOSED_FORM_FUNCTIONS = ("M", "g", "h", "C", "J")


def _io(f):
    ins = [{"name": f.name_in(i), "shape": list(f.size_in(i))} for i in range(f.n_in())]
    outs = [{"name": f.name_out(i), "shape": list(f.size_out(i))} for i in range(f.n_out())]
    return ins, outs


def derive(source, *, closed_forms=None, samples=200, seed=20150402, progress=None):
    """Run the derivation of ``source``; return a JSON-serialisable dict.

    Parameters
    ----------
    source : str or Path or Robot
        Anything :func:`workbench.load_robot` accepts, or a loaded robot.
    closed_forms : bool, optional
        Default: ``nv <= 3``.
    samples, seed : int
        Seeded states of the property checks.
    """
    from ..model.closed_form import latex_of, mathml_of, simplify_matrix, to_sympy
    from ..model.properties import check_properties
    from ..model.robots import Robot, load_robot

    step = progress or (lambda msg: None)
    timings = {}
    t0 = time.perf_counter()
    robot = source if isinstance(source, Robot) else load_robot(source)
    timings["load"] = time.perf_counter() - t0
    step("symbolic model")
    t0 = time.perf_counter()
    sym = robot.symbolic()
    timings["symbolic"] = time.perf_counter() - t0
    functions = []
    for name, f in sym.functions.items():
        ins, outs = _io(f)
        functions.append({"name": name, "inputs": ins, "outputs": outs, "operations": int(f.n_instructions()), "nodes": int(f.n_nodes())})
    step("property checks")
    t0 = time.perf_counter()
    checks = check_properties(robot, sym, samples=samples, seed=seed)
    timings["checks"] = time.perf_counter() - t0
    for c in checks:
        if c.id == "M-spd" and c.verdict == "fails":  # not a model: refuse it as bad input (exit 2)
            at = (c.counterexample or {}).get("point", {}).get("q")
            where = f" at q = [{', '.join(f'{v:.4g}' for v in at)}]" if at else ""
            raise WorkbenchError(
                f"robot '{robot.name}': M(q) is not positive definite{where} (smallest eigenvalue "
                f"{(c.counterexample or {}).get('lhs', float('nan')):.3g}): a body without mass or inertia?"
            )
    step("base parameters")
    t0 = time.perf_counter()
    base = sym.base
    timings["base_parameters"] = time.perf_counter() - t0
    # evidence that the base set reproduces the full regressor at fresh states
    from ..model.regressor import random_states

    Q, V, A = random_states(robot, 20, seed + 1)
    beta = base.values(sym.pi)
    resid = max(
        float(np.abs(np.asarray(base.Yb(Q[:, i], V[:, i], A[:, i])) @ beta - np.asarray(sym.Y(Q[:, i], V[:, i], A[:, i])) @ sym.pi).max())
        for i in range(Q.shape[1])
    )
    closed = None
    if closed_forms is None:
        closed_forms = robot.nv <= 3
    if closed_forms:
        step("closed forms")
        t0 = time.perf_counter()
        psym = robot.symbolic(robot.parameterization) if robot.parameterization else sym
        closed = {"parameters": list(psym.parameter_names), "functions": {}}
        for name in CLOSED_FORM_FUNCTIONS:
            expr = simplify_matrix(to_sympy(getattr(psym, name)))
            closed["functions"][name] = {
                "latex": latex_of(name, expr),
                "mathml": mathml_of(name, expr),
                "entries": [[str(expr[i, j]) for j in range(expr.shape[1])] for i in range(expr.shape[0])],
            }
        timings["closed_forms"] = time.perf_counter() - t0
    model = robot.model
    return {
        "robot": {
            "name": robot.name,
            "urdf": portable_path(robot.urdf),
            "nq": robot.nq,
            "nv": robot.nv,
            "tip": robot.tip,
            "gravity": robot.gravity.tolist(),
            "joints": [
                {"name": j.name, "type": j.kind, "axis": j.axis.tolist(), "parent": model.names[j.parent]}
                for j in sym.kinematics.joints
            ],
            "note": robot.note,
        },
        "functions": functions,
        "checks": [c.as_dict() | {"summary": c.one_line()} for c in checks],
        "base_parameters": {
            "rank": base.rank,
            "of": sym.np,
            "names": base.names,
            "columns": base.columns,
            "samples": base.samples,
            "seed": base.seed,
            "method": "QR with column pivoting on stacked Y at seeded states",
            "reproduction_residual": resid,
        },
        "closed_forms": closed,
        "timings_s": timings,
    }


def render_markdown(d):
    """A Markdown rendering of :func:`derive`'s result."""
    r = d["robot"]
    lines = [f"# Derivation: {r['name']}", "", f"URDF `{r['urdf']}`, nq = {r['nq']}, nv = {r['nv']}, tip frame `{r['tip']}`, gravity {r['gravity']}.", ""]
    if r.get("note"):
        lines += [f"Note: {r['note']}.", ""]
    lines += ["## Functions", "", "| name | inputs | outputs | operations |", "|---|---|---|---|"]
    for f in d["functions"]:
        ins = ", ".join(f"{i['name']} {i['shape'][0]}x{i['shape'][1]}" for i in f["inputs"])
        outs = ", ".join(f"{o['name']} {o['shape'][0]}x{o['shape'][1]}" for o in f["outputs"])
        lines.append(f"| {f['name']} | {ins} | {outs} | {f['operations']} |")
    lines += ["", "## Structural properties", "", "| id | statement | verdict | evidence |", "|---|---|---|---|"]
    for c in d["checks"]:
        lines.append(f"| {c['id']} | {c['statement']} | {c['verdict']} | {c['method']}: {c['summary']} |")
    b = d["base_parameters"]
    lines += ["", f"## Base parameters ({b['rank']} of {b['of']})", "", f"{b['method']}, {b['samples']} states, seed {b['seed']}; "
              f"|Yb beta - Y pi| at 20 fresh states: {b['reproduction_residual']:.1e}.", ""]
    lines += [f"{i + 1}. `{n}`" for i, n in enumerate(b["names"])]
    if d.get("closed_forms"):
        cf = d["closed_forms"]
        lines += ["", "## Closed forms", "", f"Parameters: {', '.join(cf['parameters']) or 'numeric (URDF)'}.", ""]
        for name, e in cf["functions"].items():
            lines += ["$$", e["latex"], "$$", ""]
    lines += ["", "## Timings (s)", ""] + [f"- {k}: {v:.3f}" for k, v in d["timings_s"].items()]
    return "\n".join(lines) + "\n"


def _text(d):
    r = d["robot"]
    out = [f"robot {r['name']}: nq={r['nq']} nv={r['nv']} tip={r['tip']} gravity={r['gravity']}", "", "functions (SX operations):"]
    for f in d["functions"]:
        ins = ", ".join(i["name"] for i in f["inputs"])
        shp = "x".join(str(s) for s in f["outputs"][0]["shape"])
        out.append(f"  {f['name']:5s}({ins}) -> {shp:7s} {f['operations']:8d} ops")
    out += ["", "properties:"]
    for c in d["checks"]:
        out.append(f"  {c['id']:14s} {c['verdict']:12s} {c['statement']}  [{c['method']}: {c['summary']}]")
    b = d["base_parameters"]
    out += ["", f"base parameters: {b['rank']} of {b['of']} (reproduction residual {b['reproduction_residual']:.1e})"]
    out += [f"  {n}" for n in b["names"]]
    if d.get("closed_forms"):
        out += ["", "closed forms (LaTeX; MathML in --json / --out):"]
        for name, e in d["closed_forms"]["functions"].items():
            out.append(f"  {e['latex']}")
    out += ["", "timings: " + ", ".join(f"{k} {v:.2f}s" for k, v in d["timings_s"].items())]
    return "\n".join(out)


@click.command("derive")
@click.option("--robot", "source", required=True, help="URDF path or known robot name (workbench derive --robot ur5).")
@click.option("--out", "out", type=click.Path(), default=None, help="Write derivation.json/.md and closed forms here (a new, empty or workbench-written folder).")
@click.option("--json", "as_json", is_flag=True, help="Print the derivation as JSON on stdout.")
@click.option("--closed-forms/--no-closed-forms", default=None, help="Default: on for nv <= 3.")
@click.option("--mujoco", "mujoco", is_flag=True, help="Also compare MuJoCo's M and bias forces with the model's (wb.mujoco_check).")
def derive_command(source, out, as_json, closed_forms, mujoco):
    """Derive the symbolic model of a robot, with property checks and evidence."""
    import sys

    if out:
        from ..io.output import check_output_dir

        check_output_dir(out)  # refuse before the work, not after
    tty = sys.stderr.isatty()
    d = derive(source, closed_forms=closed_forms, progress=(lambda m: click.echo(f"... {m}", err=True)) if tty else None)
    if mujoco:
        from ..sim.mujoco_plant import mujoco_check

        d["mujoco_check"] = mujoco_check(source)
    if out:
        with atomic_output_dir(out, command="workbench derive") as tmp:
            try:
                (tmp / "derivation.json").write_text(json.dumps(d, indent=2))
                (tmp / "derivation.md").write_text(render_markdown(d))
                if d.get("closed_forms"):
                    cf = d["closed_forms"]["functions"]
                    (tmp / "closed_forms.tex").write_text("\n".join(f"\\[ {e['latex']} \\]" for e in cf.values()) + "\n")
                    html = "".join(f"<p>{e['mathml']}</p>\n" for e in cf.values())
                    (tmp / "closed_forms.html").write_text(
                        f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>{d['robot']['name']} closed forms</title></head><body>\n{html}</body></html>\n"
                    )
            except OSError as exc:
                raise WorkbenchError(f"cannot write output folder {out}: {exc.strerror or exc}") from None
    if as_json:
        click.echo(json.dumps(d, indent=2))
    else:
        click.echo(_text(d))
        if mujoco:
            c = d["mujoco_check"]
            click.echo(f"MuJoCo {c['mujoco']} check: max relative difference of M, h = {c['max_rel_diff']:.3g} "
                       f"(M {c['M_max_rel_diff']:.3g}, h {c['h_max_rel_diff']:.3g}) on {c['n']} seeded states (seed {c['seed']}); "
                       + ("passes" if c["passes"] else "FAILS") + f" the tolerance {c['tolerance']:g}")
            if c.get("passive_note"):
                click.echo(f"note: {c['passive_note']}")
        if out:
            click.echo(f"\nwrote {Path(out).resolve()}")
