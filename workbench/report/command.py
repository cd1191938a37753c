"""``workbench report``: the command (a study's report, ``--design FILE``, ``--check``).

The report itself is built by :mod:`.document` (a study) and :mod:`.design` (a design file).
"""
from __future__ import annotations

import sys
from pathlib import Path

import click

from ..errors import WorkbenchError
from ..io.files import default_study
from .document import build_report, compare_reports, study_module

__all__ = ["report_command"]


class Progress:
    """Terminal: a bar that moves within sections. Otherwise: one line per section on stderr."""

    def __init__(self, total):
        self.total, self.done = total, 0
        self.tty = sys.stderr.isatty()
        self.bar = None
        if self.tty:
            from tqdm import tqdm

            self.bar = tqdm(total=float(total), desc="report", file=sys.stderr, leave=False,
                            bar_format="{l_bar}{bar}| {n:.1f}/{total:.0f} sections [{elapsed}]{postfix}")

    def __call__(self, name, label, x):
        if label == "done":
            self.done += 1
            if self.bar is None:
                print(f"report: [{self.done}/{self.total}] {name} ({x:.1f} s)", file=sys.stderr, flush=True)
            else:
                self.bar.n = self.done
                self.bar.set_postfix_str(name)
            return
        if self.bar is not None:
            self.bar.n = self.done + min(max(float(x), 0.0), 0.999)
            self.bar.set_postfix_str(name if label == "start" else f"{name}: {label}")

    def close(self):
        if self.bar is not None:
            self.bar.close()


@click.command("report")
@click.option("--out", "out", type=click.Path(), default=None,
              help="Output folder [default: reports/<study>, or reports/<design> with --design].")
@click.option("--study", "study", default=None, help="A study under derivations/ [default: pyproject's [tool.workbench] study].")
@click.option("--design", "design_file", default=None, type=click.Path(path_type=Path),
              help="A design file (design() -> workbench.Design): its own report (model, claims, simulation, C code).")
@click.option("--quick", is_flag=True, help="Cases 1 and 4, shorter horizons, fewer samples (about half the time).")
@click.option("--check", "check", is_flag=True,
              help="Build into a temporary folder and compare its JSON files under data/ with OUT; exit 1 if OUT is stale.")
@click.option("--tracking-bound", "tracking_bound", type=float, default=None,
              help="--design with an identified region: the tracking-error bound (rad) of the robustness section "
                   "[robustness() of the design file: tracking_bound].")
def report_command(out, study, design_file, quick, check, tracking_bound=None):
    """Build an offline report (index.html, README.md, data/, figures/): a study's, or a design file's."""
    import tempfile

    if tracking_bound is not None and not design_file:
        raise WorkbenchError("--tracking-bound is for --design FILE (the robustness section of a design's report)")
    if design_file:
        if study or check:
            raise WorkbenchError("--design builds a design's report: do not combine it with --study or --check")
        from .design import build_design_report

        target = out or (Path("reports") / Path(design_file).stem)  # build_design_report refuses a bad one first
        path = build_design_report(design_file, target, quick=quick, robustness={"tracking_bound": tracking_bound},
                                   progress=lambda name: print(f"report: {name}", file=sys.stderr, flush=True))
        click.echo(f"wrote {Path(path) / 'index.html'}")
        return
    study = study or default_study()
    if not study:
        raise WorkbenchError("give --study NAME or --design FILE (no [tool.workbench] study in pyproject.toml)")
    rs = study_module(study)
    out = out or str(Path("reports") / study)
    bar = Progress(len(rs.SECTION_NAMES))
    try:
        if check:
            if not (Path(out) / "data").is_dir():
                raise WorkbenchError(f"--check: {out} holds no report (no data/ folder)")
            with tempfile.TemporaryDirectory() as tmp:
                fresh = build_report(Path(tmp) / "fresh", study=study, quick=quick, progress=bar)
                bar.close()
                diffs = compare_reports(out, fresh)
            if diffs:
                for n, what in diffs:
                    click.echo(f"stale: data/{n}: {what}")
                click.echo(f"{out} is not what the code builds ({len(diffs)} file(s)); run `workbench report`"
                           + (" --quick" if quick else ""))
                sys.exit(1)
            click.echo(f"{out}: data/*.json match a fresh build")
            return
        path = build_report(out, study=study, quick=quick, progress=bar)  # refuses a bad --out before the work
    finally:
        bar.close()
    click.echo(f"wrote {Path(path) / 'index.html'}")
