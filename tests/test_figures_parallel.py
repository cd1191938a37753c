"""Figures drawn by forked processes (:func:`workbench.sim.figures.save_figures`): the same PNG
bytes as drawn here, and nothing lost when a child fails."""
from __future__ import annotations

import os

import numpy as np
import pytest

from workbench.sim import figures as F

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


def _jobs(folder, seed):
    plt = F.pyplot()
    rng = np.random.default_rng(seed)
    t = np.linspace(0.0, 2.0, 801)
    out = []
    for k, rows in enumerate((1, 3, 2, 6, 1)):
        fig, axs = plt.subplots(rows, 1, figsize=(6.4, 2.0 * rows), squeeze=False)
        for i in range(rows):
            y = np.cumsum(rng.standard_normal((t.size, 2)), axis=0) * 1e-2
            F.panel(axs[i, 0], t, [(y[:, 0], "a", "-"), (y[:, 1], "b", "--")], f"signal {i + 1} (rad)")
        out.append((fig, folder / f"fig{k}.png", f"figure {k}"))
    return out


@pytest.mark.parametrize("workers", [2, 3])
def test_forked_drawing_gives_the_same_bytes(tmp_path, workers):
    seed = 7
    (tmp_path / "here").mkdir()
    (tmp_path / "forked").mkdir()
    F.save_figures(_jobs(tmp_path / "here", seed), workers=1)
    F.save_figures(_jobs(tmp_path / "forked", seed), workers=workers)
    for k in range(5):
        a = (tmp_path / "here" / f"fig{k}.png").read_bytes()
        b = (tmp_path / "forked" / f"fig{k}.png").read_bytes()
        assert a == b, f"fig{k}.png differs when drawn by {workers} processes (seed {seed})"


def test_a_failing_child_has_its_share_drawn_here(tmp_path, monkeypatch):
    """A child that cannot draw (here: save_figure raises outside this process) exits non-zero and
    the parent draws its figures; every file exists and equals the serial drawing."""
    parent = os.getpid()
    real = F.save_figure

    def flaky(fig, path, **kw):
        if os.getpid() != parent:
            raise RuntimeError("child cannot draw")
        return real(fig, path, **kw)

    monkeypatch.setattr(F, "save_figure", flaky)
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    F.save_figures(_jobs(tmp_path / "a", 3), workers=2)
    monkeypatch.setattr(F, "save_figure", real)
    F.save_figures(_jobs(tmp_path / "b", 3), workers=1)
    for k in range(5):
        assert (tmp_path / "a" / f"fig{k}.png").read_bytes() == (tmp_path / "b" / f"fig{k}.png").read_bytes(), k


def test_workers_from_the_environment(monkeypatch):
    monkeypatch.setenv("WORKBENCH_FIGURE_WORKERS", "1")
    assert F.figure_workers() == 1
    monkeypatch.setenv("WORKBENCH_FIGURE_WORKERS", "3")
    assert F.figure_workers() == 3
    monkeypatch.delenv("WORKBENCH_FIGURE_WORKERS")
    assert 1 <= F.figure_workers() <= 2
