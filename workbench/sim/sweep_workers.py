"""Where the runs of a sweep execute: serially, in local worker processes (``fork``: they inherit the
compiled design) or on a Dask cluster (each worker rebuilds the design once from its recipe), and
Ctrl-C during a sweep."""
from __future__ import annotations

import math

import numpy as np

from ..errors import WorkbenchError
from .sweep_runner import runner_for

__all__ = ["run_rows", "run_serial", "run_local", "run_dask", "nominal_robot", "StopOnSigint", "recipe", "connect"]

_FORK = {}      # group id -> Runner (inherited by forked workers)
_WORKER = {}    # recipe key -> Runner (built once per Dask worker process)


def run_rows(runner, idx, P, X0):
    """``[(run index, metrics row, status), ...]`` of the runs ``idx`` at parameters ``P`` and initial states ``X0``."""
    out = []
    for k, p, x0 in zip(idx, P, X0):
        row, status, _ = runner.run(x0, p)
        out.append((int(k), row, status))
    return out


def _fork_chunk(gid, idx, P, X0):
    return run_rows(_FORK[gid], idx, P, X0)


def _ignore_sigint():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


def nominal_robot(robot, masses):
    """The robot with nominal ``masses``, under a name of its own (components cache their
    model functions by robot name)."""
    from ..loop.designs import apply_nominal

    r = apply_nominal(robot, {"masses": [float(m) for m in masses]})
    r.name = f"{r.name}[m={','.join(f'{float(m):.17g}' for m in masses)}]"
    return r


class StopOnSigint:
    """Ctrl-C during a sweep: the run in flight finishes, then the sweep stops (a second Ctrl-C
    interrupts at once). CasADi turns a KeyboardInterrupt inside a solver call into a solver
    error, so the first Ctrl-C only sets :attr:`flag`."""

    def __init__(self):
        self.flag = False
        self.old = None

    def _handler(self, signum, frame):
        if self.flag:
            raise KeyboardInterrupt
        self.flag = True

    def __enter__(self):
        import signal

        try:
            self.old = signal.signal(signal.SIGINT, self._handler)
        except ValueError:  # not the main thread: Ctrl-C is not ours to handle
            self.old = None
        return self

    def __exit__(self, *exc):
        import signal

        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
        return False

    def check(self):
        if self.flag:
            raise KeyboardInterrupt


def _recipe_design(recipe):
    """Rebuild a design on a worker from its recipe (source file, horizon, grid, solver, nominal, and the
    sampled-data tables)."""
    from ..loop.designs import design_from_scenario, load_design

    src = recipe["source"]
    if src.endswith(".py"):
        d = load_design(src)
    else:
        from ..loop import scenarios as scn
        from .simulation import resolve_scenario

        d = design_from_scenario(resolve_scenario(scn.load_scenario(src), {}))
    if recipe.get("nominal") is not None:
        d = d.with_changes(robot=nominal_robot(d.robot, recipe["nominal"]))
    # the sampled-data tables do not show in the right-hand side probe: carried explicitly
    tables = {k: recipe[k] for k in ("sampling", "sensor", "actuator", "plant", "mujoco") if k in recipe}
    if recipe.get("plant_offsets") is not None:  # a design over an identified region (plant.dpi)
        from ..loop.plant import PlantOffsets

        tables["uncertainty"] = PlantOffsets(recipe["plant_offsets"], recipe.get("plant_drive"))
    return d.with_changes(horizon=recipe["horizon"], grid_step=recipe["grid_step"], solver=recipe["solver"], **tables)


def _dask_chunk(recipe, idx, P, X0):
    key = repr(sorted((k, repr(v)) for k, v in recipe.items()))
    runner = _WORKER.get(key)
    if runner is None:
        if recipe.get("sampled"):
            from .sampled import runner_for as sampled_runner_for

            runner = sampled_runner_for(_recipe_design(recipe), recipe["backend"])
        else:
            runner = runner_for(_recipe_design(recipe), recipe["backend"])
        t, x, p, f = recipe["probe"]
        got = np.array(runner.rhs(t, x, p)).ravel()
        if not np.allclose(got, f, rtol=1e-12, atol=1e-12):
            raise RuntimeError("the design rebuilt on the worker differs from the client's (right-hand side at a probe point)")
        _WORKER[key] = runner
    return run_rows(runner, idx, P, X0)


def recipe(design, runner, nominal, backend):
    """What a Dask worker needs to rebuild ``design`` (its source file, horizon, grid, solver, nominal masses,
    back end, sampled-data tables) and a probe of its right-hand side to check the rebuild against."""
    src = design.source
    if not src:
        raise WorkbenchError(
            f"design {design.name}: client= needs a design that Dask workers can rebuild: a scenario name or file, "
            "or a design file (workbench.load_design)"
        )
    rng = np.random.default_rng(1)
    cl = runner.cl
    x = design.initial_state(p=design.parameter_values()) + 1e-3 * rng.standard_normal(cl.nx)
    p = design.parameter_values()
    f = np.array(runner.rhs(0.3, x, p)).ravel()
    from ..loop.plant import plant_drive_of, plant_offsets_of
    from .sampled import SampledRunner

    dpi = plant_offsets_of(design.robot, design.uncertainty)
    drive = {k: [float(x) for x in v] for k, v in plant_drive_of(design.uncertainty).items()} if dpi is not None else None
    return {"plant_offsets": None if dpi is None else [float(v) for v in dpi], "plant_drive": drive or None, "source": str(src), "horizon": design.horizon, "grid_step": design.grid_step, "solver": dict(design.solver),
            "nominal": None if nominal is None else [float(v) for v in nominal], "backend": backend,
            "probe": (0.3, x, p, f), "sampled": isinstance(runner, SampledRunner),
            **{k: getattr(design, k, None) for k in ("sampling", "sensor", "actuator", "plant", "mujoco")}}


def _chunks(idx, size):
    for a in range(0, len(idx), size):
        yield idx[a : a + size]


def connect(address, timeout=5):
    """A :class:`dask.distributed.Client` of the scheduler at ``address`` (error after ``timeout`` s)."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise WorkbenchError("--scheduler needs dask.distributed (pip install 'dask[distributed]')") from None
    try:
        return Client(address, timeout=timeout)
    except Exception as exc:  # OSError, TimeoutError, ValueError of a malformed address
        msg = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:160]
        raise WorkbenchError(f"cannot reach the Dask scheduler at {address} within {timeout} s: {msg}") from None


def run_serial(work, take):
    """Run the planned ``work`` (``[(gid, nominal, design, runner, runs, P, X0), ...]``) in this process,
    one run at a time; ``take(results)`` receives each run's :func:`run_rows`."""
    for gid, nom, d, runner, good, P, X0 in work:
        for j, k in enumerate(good):
            take(run_rows(runner, [k], P[j : j + 1], X0[j : j + 1]))


def run_local(work, workers, take):
    """Run ``work`` in ``workers`` local processes forked from this one (they inherit the compiled
    runners). The first run of each group runs here first (a warm-up: integrators, compiled outputs and
    maps are built before the fork); ``work`` is updated in place to what the workers ran."""
    import concurrent.futures as cf
    import multiprocessing as mp

    _FORK.clear()
    for j, (gid, nom, d, runner, good, P, X0) in enumerate(work):
        _FORK[gid] = runner
        if good:  # warm up in the parent (integrators, compiled outputs, maps): forked workers inherit them
            take(run_rows(runner, good[:1], P[:1], X0[:1]))
            work[j] = (gid, nom, d, runner, good[1:], P[1:], X0[1:])
    ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("fork"), initializer=_ignore_sigint)
    try:
        futures = []
        for gid, nom, d, runner, good, P, X0 in work:
            size = max(1, min(64, math.ceil(len(good) / (workers * 8))))
            pos = {k: j for j, k in enumerate(good)}
            for ch in _chunks(good, size):
                sel = [pos[k] for k in ch]
                futures.append(ex.submit(_fork_chunk, gid, ch, P[sel], X0[sel]))
        for fut in cf.as_completed(futures):
            take(fut.result())
    except KeyboardInterrupt:
        for fut in futures:
            fut.cancel()
        ex.shutdown(wait=False, cancel_futures=True)
        raise
    else:
        ex.shutdown()
    finally:
        _FORK.clear()


def run_dask(client, work, backend, take):
    """Run ``work`` on the Dask cluster of ``client``: chunks of runs as tasks, each worker rebuilding a
    design once from its :func:`recipe`; a failed task cancels the others (one-line :class:`WorkbenchError`)."""
    futures = []
    for gid, nom, d, runner, good, P, X0 in work:
        rec = recipe(d, runner, nom, backend)
        nw = max(1, len(client.scheduler_info().get("workers", {})) or 1)
        # about 16 tasks a worker: the last ones are short, so no worker idles long at the end
        # (a task costs the scheduler ~2 ms, bench/bench_sweep.py)
        size = max(1, min(math.ceil(len(good) / (nw * 16)), 256))
        pos = {k: j for j, k in enumerate(good)}
        for ch in _chunks(good, size):
            sel = [pos[k] for k in ch]
            futures.append(client.submit(_dask_chunk, rec, ch, P[sel], X0[sel], pure=False))
    from dask.distributed import as_completed

    try:
        for fut in as_completed(futures):
            try:
                chunk = fut.result()
            except Exception as exc:  # a worker that cannot rebuild the design, a lost connection
                for f in futures:
                    f.cancel()
                msg = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:200]
                raise WorkbenchError(f"Dask task failed: {type(exc).__name__}: {msg}") from None
            take(chunk)
    except KeyboardInterrupt:
        for fut in futures:
            fut.cancel()
        raise
