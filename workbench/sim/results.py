"""The result of a simulation (:class:`SimulationResult`) and its files: ``trajectory.csv``,
``samples.csv`` (a sampled-data run), ``summary.json`` and the figures."""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["SimulationResult", "write_result", "write_run", "json_default"]


@dataclass
class SimulationResult:
    """Result of :func:`workbench.sim.simulation.run_scenario` (and of ``simulate``).

    Attributes
    ----------
    name : str
    t : numpy.ndarray
        Output grid (includes 0, ``t_on`` and the horizon).
    x : dict of str -> numpy.ndarray
        Named signals, each ``(len(t), k)`` (module docstring).
    parameters : dict
        Resolved scenario (robot, observer, horizon, initial state, parameter blocks, solver).
    summary : dict
        Peaks, RMS and final errors, solver statistics, backend, wall time.
    runs : dict
        For a comparison scenario, ``{name: SimulationResult}`` (``t``/``x`` are the first's).
    samples : dict or None
        A sampled-data run's per-sample arrays (:mod:`workbench.sim.sampled`): ``t`` (K), ``y``
        (K x nq), ``yd``, ``tau_c``, ``tau`` (K x nv), ``z`` (K x nz, before the update); None
        for a continuous run.
    """

    name: str
    t: np.ndarray
    x: dict
    parameters: dict
    summary: dict
    runs: dict = field(default_factory=dict)
    closed_loop: object = None
    out: object = None
    samples: dict = None

    def _repr_html_(self):
        from ..report.display import simulation_html

        return simulation_html(self)

    def animate(self, path=None, **options):
        """An offline 3D animation of the run (a comparison: its runs in one scene), a
        :class:`workbench.viz.animation.Animation`; written to ``path`` if given. Options: those of
        :func:`workbench.viz.animation.animate` (``geometry``, ``ghosts``, ``fps``, ``speed``, ...).

        In a notebook the returned animation displays as a small player (its ``_repr_html_``; the
        result's own display stays its summary table and figure)."""
        from ..viz.animation import animate

        return animate(self, path, **options)


def write_result(res, folder, *, figures=True, animate=False):
    """Write a result into ``folder``: a comparison's runs each in a subfolder with the comparison's
    ``summary.json`` and ``comparison.png``, else :func:`write_run`.

    The data (CSV and JSON files) are written first, the figures after them; ``figures=False``
    writes the data only (matplotlib is then not imported). ``animate=True`` also writes
    ``animation.html`` (:meth:`SimulationResult.animate`; a comparison's runs in one scene).
    """
    folder = Path(folder)
    if res.runs:
        for nm, r in res.runs.items():
            write_run(r, folder / nm, figures=False)
        (folder / "summary.json").write_text(
            json.dumps({"parameters": res.parameters, "summary": res.summary}, indent=2, default=json_default) + "\n"
        )
        if figures:  # every run's figures and the comparison, drawn together
            from .figure_pool import draw
            from .figures import comparison_jobs, run_jobs

            draw([job for nm, r in res.runs.items() for job in run_jobs(r, folder / nm)]
                 + comparison_jobs(res.runs, folder))
    else:
        write_run(res, folder, figures=figures)
    if animate:
        res.animate(folder / "animation.html")


def write_run(res, folder, *, figures=True):
    """Write one run into ``folder``: ``trajectory.csv``, ``samples.csv`` (a sampled-data run),
    ``summary.json``, then the figures (:func:`workbench.sim.figures.run_figures`; none with
    ``figures=False``)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    cols, data = ["t"], [res.t[:, None]]
    for k, a in res.x.items():
        cols += [f"{k}{i + 1}" if a.shape[1] > 1 else k for i in range(a.shape[1])]
        data.append(a)
    np.savetxt(folder / "trajectory.csv", np.hstack(data), delimiter=",", header=",".join(cols), comments="", fmt="%.10g")
    if res.samples is not None:  # a sampled-data run: what the controller read, computed and applied
        cols, data = ["t"], [res.samples["t"][:, None]]
        for k in ("y", "yd", "tau_c", "tau", "z"):
            a = res.samples[k]
            cols += [f"{k}{i + 1}" for i in range(a.shape[1])]
            data.append(a)
        if "status" in res.samples:  # a run with limits: controller_step's status bits (workbench.codegen.limits)
            cols.append("status")
            data.append(np.asarray(res.samples["status"], dtype=float)[:, None])
        np.savetxt(folder / "samples.csv", np.hstack(data), delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    (folder / "summary.json").write_text(
        json.dumps({"parameters": res.parameters, "summary": res.summary}, indent=2, default=json_default) + "\n"
    )
    if figures:
        from .figures import run_figures

        run_figures(res, folder)


def json_default(o):
    """``json.dumps(..., default=json_default)``: numpy arrays and scalars as JSON values."""
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    raise TypeError(type(o).__name__)
