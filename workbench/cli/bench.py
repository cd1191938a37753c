"""``workbench bench``: run the benchmarks of ``bench/`` and write their JSON results.

``bench/`` is a top-level folder of the repository, not a package: each benchmark is
a file ``bench/bench_<name>.py`` with a function ``run(out_dir) -> dict`` that writes
``<out_dir>/<name>.json`` and returns its content. :data:`BENCHMARKS` maps a name to a
callable ``(out_dir) -> dict`` that loads its file lazily (nothing is imported until
the benchmark runs). Performance numbers live only here, never in the tests.
"""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import click

import workbench

from ..errors import WorkbenchError
from ..io.output import check_output_dir, output_dir

__all__ = ["BENCH_DIR", "BENCHMARKS", "load_bench_module", "bench_file", "run_benchmarks", "run_into", "bench_command"]

#: The repository's ``bench/`` folder.
BENCH_DIR = Path(workbench.__file__).resolve().parent.parent / "bench"


def load_bench_module(filename):
    """Import ``bench/<filename>`` as a module (``bench/`` is not a package)."""
    path = BENCH_DIR / filename
    if not path.is_file():
        raise WorkbenchError(f"benchmark file {path} not found")
    spec = importlib.util.spec_from_file_location(f"workbench_bench_{path.stem}", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def bench_file(filename, function="run"):
    """A lazy callable ``(out_dir) -> dict`` running ``function`` of ``bench/<filename>``."""

    def run(out_dir):
        return getattr(load_bench_module(filename), function)(out_dir)

    run.__doc__ = f"Run {function}() of bench/{filename}."
    run.filename = filename
    return run


#: ``{name: callable(out_dir) -> dict}``; add one line per benchmark.
BENCHMARKS = {
    "codegen": bench_file("bench_codegen.py"),
    "derive": bench_file("bench_derive.py"),
    "closed_loop": bench_file("bench_closed_loop.py"),
    "check": bench_file("bench_check.py"),
    "sync": bench_file("bench_sync.py"),
    "sweep": bench_file("bench_sweep.py"),
    "pinocchio_cpp": bench_file("bench_pinocchio_cpp.py"),
    "growth": bench_file("bench_growth.py"),
    "design": bench_file("bench_design.py"),
    "sampled": bench_file("bench_sampled.py"),
    "step": bench_file("bench_step.py"),
    "mujoco": bench_file("bench_mujoco.py"),
    "excite": bench_file("bench_excite.py"),
    "identify": bench_file("bench_identify.py"),
    "cli": bench_file("bench_cli.py"),
    "step_method": bench_file("bench_step_method.py"),
    "fmu": bench_file("bench_fmu.py"),
    "robust": bench_file("bench_robust.py"),
}


def run_benchmarks(out_dir, only=None):
    """Run the benchmarks (all, or the names in ``only``) into ``out_dir``.

    Returns
    -------
    dict
        ``{name: result dict}``.
    """
    names = list(BENCHMARKS) if not only else list(only)
    unknown = [n for n in names if n not in BENCHMARKS]
    if unknown:
        raise WorkbenchError(f"unknown benchmark {unknown[0]!r}; known: {', '.join(sorted(BENCHMARKS))}")
    out_dir = Path(out_dir)
    check_output_dir(out_dir)  # refuse before the work, not after
    return {n: run_into(BENCHMARKS[n], out_dir, name=n) for n in names}


def run_into(run, out_dir, *args, name=None, **kwargs):
    """Run one benchmark ``run(folder, *args, **kwargs)`` into ``out_dir`` by the output rules.

    The benchmark writes into a staging folder; its files are then added to ``out_dir``
    (:func:`workbench.io.output.output_dir` with ``merge=True``: the other benchmarks'
    results stay, a user's files are never overwritten, a failed run changes nothing).
    The ``__main__`` of every ``bench/bench_<name>.py`` goes through here too.
    """
    if name is None:
        import inspect

        name = Path(inspect.getsourcefile(run) or "bench").stem.removeprefix("bench_")
    with output_dir(out_dir, command=f"workbench bench --only {name}", merge=True) as tmp:
        return run(tmp, *args, **kwargs)


@click.command("bench")
@click.option("--only", "only", multiple=True, help="Run only this benchmark (repeatable).")
@click.option(
    "--out",
    "out_dir",
    default=str(BENCH_DIR / "results"),
    show_default=True,
    type=click.Path(path_type=Path),
    help="Folder of the JSON results.",
)
def bench_command(only, out_dir):
    """Run the benchmarks and write their JSON results."""
    results = run_benchmarks(out_dir, only)  # one line and exit 2 on a refused --out
    for name, res in results.items():
        summary = res.get("summary") if isinstance(res, dict) else None
        click.echo(f"{name}: {json.dumps(summary) if summary is not None else 'done'} -> {out_dir}/{name}.json")
