"""Figures drawn by the drawing processes of :mod:`workbench.sim.figure_pool`: the same PNG bytes as
drawn here, nothing lost when a worker fails or dies, and a pool started before the work is used by
every run's figures (matplotlib then stays out of the calling process)."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from workbench.sim import figure_pool as FP
from workbench.sim import figures as F

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


def _draw_one(folder, k, rows, seed):
    """A figure of ``rows`` random-walk panels (seeded), written as ``fig<k>.png``."""
    plt = F.pyplot()
    rng = np.random.default_rng([seed, k])
    t = np.linspace(0.0, 2.0, 801)
    fig, axs = plt.subplots(rows, 1, figsize=(6.4, 2.0 * rows), squeeze=False)
    for i in range(rows):
        y = np.cumsum(rng.standard_normal((t.size, 2)), axis=0) * 1e-2
        F.panel(axs[i, 0], t, [(y[:, 0], "a", "-"), (y[:, 1], "b", "--")], f"signal {i + 1} (rad)")
    F.save_figure(fig, os.path.join(folder, f"fig{k}.png"), title=f"figure {k}", plt=plt)


def _fail_outside(parent, folder, k, rows, seed):
    """As :func:`_draw_one`, but raises in any process other than ``parent``."""
    if os.getpid() != parent:
        raise RuntimeError("a worker cannot draw")
    _draw_one(folder, k, rows, seed)


def _die_outside(parent, folder, k, rows, seed):
    """As :func:`_draw_one`, but a worker dies (no answer, end of file on its pipe)."""
    if os.getpid() != parent:
        os._exit(3)
    _draw_one(folder, k, rows, seed)


ROWS = (1, 3, 2, 6, 1)


def _jobs(folder, seed, func=_draw_one, *pre):
    return [(func, (*pre, str(folder), k, rows, seed), rows) for k, rows in enumerate(ROWS)]


def _same(a, b, what, seed):
    for k in range(len(ROWS)):
        x = (a / f"fig{k}.png").read_bytes()
        y = (b / f"fig{k}.png").read_bytes()
        assert x == y, f"fig{k}.png differs when {what} (seed {seed})"


@pytest.mark.parametrize("workers", [2, 3])
def test_pool_drawing_gives_the_same_bytes(tmp_path, monkeypatch, workers):
    seed = 7
    (tmp_path / "here").mkdir()
    (tmp_path / "pool").mkdir()
    monkeypatch.setenv("WORKBENCH_FIGURE_WORKERS", "1")
    FP.draw(_jobs(tmp_path / "here", seed))
    with FP.FigurePool(workers) as pool:
        pool.run(_jobs(tmp_path / "pool", seed))
    _same(tmp_path / "here", tmp_path / "pool", f"drawn by {workers} processes", seed)


@pytest.mark.parametrize("func", [_fail_outside, _die_outside], ids=["fails", "dies"])
def test_a_failing_worker_has_its_share_drawn_here(tmp_path, func):
    """A worker that raises (answers "failed") or dies (end of file) has its figures drawn here;
    every file exists and equals the serial drawing, and a pool whose workers died still draws."""
    seed = 3
    for d in ("a", "b", "c"):
        (tmp_path / d).mkdir()
    parent = os.getpid()
    with FP.FigurePool(2) as pool:
        pool.run(_jobs(tmp_path / "a", seed, func, parent))
        pool.run(_jobs(tmp_path / "c", seed, func, parent))  # again: dead workers are not sent work
    for k in range(len(ROWS)):
        _draw_one(str(tmp_path / "b"), k, ROWS[k], seed)
    _same(tmp_path / "a", tmp_path / "b", f"a worker {func.__name__}", seed)
    _same(tmp_path / "c", tmp_path / "b", f"a worker {func.__name__} (second call)", seed)


def test_an_exception_here_kills_the_pool(tmp_path):
    """An exception in the block (a signal turned into one by the output folder's handler) kills the
    workers: none is left running after it propagates."""
    with pytest.raises(KeyboardInterrupt):
        with FP.figure_pool() as pool:
            if pool is None:
                pytest.skip("one drawing process here (figure_workers() < 2)")
            leader = pool.pid
            raise KeyboardInterrupt
    with pytest.raises(ChildProcessError):
        os.waitpid(leader, os.WNOHANG)  # reaped
    assert FP.running_pool() is None


def test_a_started_pool_draws_the_run_and_matplotlib_stays_out(tmp_path):
    """``workbench simulate``'s shape: the pool started before the run; the run's figures are drawn
    by it (the files exist) and matplotlib is never imported by the calling process."""
    script = textwrap.dedent("""
        import os, sys
        os.environ["WORKBENCH_FIGURE_WORKERS"] = "2"
        import workbench as wb
        from workbench.sim.figure_pool import figure_pool
        d = wb.Design("double_pendulum", wb.controllers.pd_gravity(Kp=20.0, Kd=5.0), horizon=0.5, name="dp")
        with figure_pool() as pool:
            assert pool is not None
            wb.simulate(d, "out")
        assert "matplotlib" not in sys.modules, "matplotlib imported by the calling process"
        print(sorted(os.listdir("out")))
    """)
    env = dict(os.environ, MPLBACKEND="Agg")
    p = subprocess.run([sys.executable, "-c", script], cwd=tmp_path, capture_output=True, text=True, env=env, timeout=300)
    assert p.returncode == 0, p.stderr[-3000:]
    for name in ("positions.png", "velocities.png", "tracking_errors.png", "torques.png", "trajectory.csv"):
        assert name in p.stdout, (name, p.stdout)


@pytest.mark.parametrize("title", [None, "a title"])
def test_one_pass_layout_equals_tight_layout(title):
    """:func:`workbench.sim.figures.tight_params` (one measurement) gives the subplot parameters
    ``fig.tight_layout(pad, rect)`` (two measurements) sets, on the shapes of the run figures:
    one panel, a column of six, a 2 x 2 grid with a zoom (seeded curves, seed 11)."""
    plt = F.pyplot()
    import matplotlib

    t = np.linspace(0.0, 5.0, 501)
    pad_in = F.LAYOUT_PAD * float(matplotlib.rcParams["font.size"]) / 72.0
    for rows, cols in ((1, 1), (6, 1), (2, 2)):
        figs = []
        for _ in range(2):
            fig, axs = plt.subplots(rows, cols, figsize=(6.4 * cols, 2.6 * rows), squeeze=False)
            r2 = np.random.default_rng(11 + rows + cols)
            for ax in axs.ravel():
                y = np.cumsum(r2.standard_normal((t.size, 3)), axis=0) * 10.0 ** r2.integers(-3, 3)
                F.panel(ax, t, [(y[:, k], f"curve {k} of a long label", "-") for k in range(3)], "signal (rad)", "panel")
            st = fig.suptitle(title, fontsize=10, y=1.0 - pad_in / fig.get_figheight(), va="top") if title else None
            figs.append((fig, st))
        top = 1.0 - (pad_in + F.TITLE_HEIGHT) / figs[0][0].get_figheight() if title else 1.0
        (a, st), (b, _) = figs
        mine = F.tight_params(a, pad=F.LAYOUT_PAD, rect=(0.0, 0.0, 1.0, top), suptitle=st)
        b.tight_layout(pad=F.LAYOUT_PAD, rect=(0.0, 0.0, 1.0, top))
        sp = b.subplotpars
        want = {"left": sp.left, "right": sp.right, "bottom": sp.bottom, "top": sp.top}
        if cols > 1:
            want["wspace"] = sp.wspace
        if rows > 1:
            want["hspace"] = sp.hspace
        assert mine.keys() == want.keys(), (rows, cols, mine, want)
        for k in want:
            assert abs(mine[k] - want[k]) < 1e-12, f"{rows}x{cols} {k}: {mine[k]} vs tight_layout's {want[k]} (seed 11)"
        plt.close(a)
        plt.close(b)
