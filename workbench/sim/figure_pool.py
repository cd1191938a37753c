"""Drawing processes for a run's figures, forked before the run so that matplotlib is imported meanwhile.

A figure costs matplotlib's import (~0.4 s), its construction, its layout and its drawing, and
the run it shows costs about as much again. ``workbench simulate`` therefore starts a
:class:`FigurePool` before it loads the design: a forked process imports matplotlib while the
run is simulated, then forks a second worker, and both wait on a pipe. The figures are then
sent to them as plain data (:func:`workbench.sim.figures.run_figure_data`, which pickles) and
are built, laid out and drawn there, shared out by their number of panels; the calling process
never imports matplotlib.

:func:`draw` is the one entry point: it uses the pool that :func:`figure_pool` started, else
forks one for the call (``figure_workers() >= 2``), else draws here (``WORKBENCH_FIGURE_WORKERS=1``,
or no ``os.fork``). Each figure's PNG is the same bytes whichever process draws it: the same
code on the same data. A worker that fails or dies has its share drawn here; an exception here
(a signal that the output folder's handler turns into one) kills the workers before it
propagates, so that nothing writes after the caller cleans up.
"""
from __future__ import annotations

import os
import pickle
import signal
import struct
import sys
from contextlib import contextmanager


__all__ = ["FigurePool", "figure_pool", "draw", "running_pool", "figure_workers", "CHILD_SIGNALS"]

#: The signals a forked drawing process takes back to their default action (the parent's handlers turn
#: them into exceptions that clean up the parent's output folder: not the child's business).
CHILD_SIGNALS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP")) if s is not None)
_HEADER = struct.Struct("<Q")


def figure_workers():
    """How many processes :func:`draw` draws with: ``$WORKBENCH_FIGURE_WORKERS`` if set,
    else 2 where the process may run on two cores or more (and the platform forks), else 1."""
    env = os.environ.get("WORKBENCH_FIGURE_WORKERS", "").strip()
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            return 1
    if not hasattr(os, "fork"):
        return 1
    try:
        cores = len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        cores = os.cpu_count() or 1
    return min(2, cores)


def _import_matplotlib():
    """matplotlib and pyplot on the Agg backend (as :func:`workbench.sim.figures.pyplot`)."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot  # noqa: F401


def _write_all(fd, data):
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _read_exact(fd, n):
    """``n`` bytes from ``fd``, or ``None`` at end of file."""
    chunks, got = [], 0
    while got < n:
        b = os.read(fd, min(n - got, 1 << 20))
        if not b:
            return None
        chunks.append(b)
        got += len(b)
    return b"".join(chunks)


def _run_share(share):
    for func, args in share:
        func(*args)


def _serve(task_fd, done_fd):
    """A worker's loop: read a share (a pickled list of ``(function, args)``), draw it, answer one byte
    (``0`` done, ``1`` failed); return at end of file (the pool closed, or the parent died)."""
    while True:
        head = _read_exact(task_fd, _HEADER.size)
        if head is None:
            return
        body = _read_exact(task_fd, _HEADER.unpack(head)[0])
        if body is None:
            return
        ok = b"\x01"
        try:
            _run_share(pickle.loads(body))
            ok = b"\x00"
        except Exception:  # the parent draws this share itself
            pass
        _write_all(done_fd, ok)


class FigurePool:
    """``workers`` drawing processes (a forked leader, which imports matplotlib and forks the others).

    Parameters
    ----------
    workers : int
        Number of drawing processes (>= 1; :func:`figure_workers` by default).

    Use as a context manager, or call :meth:`close`. :meth:`run` shares jobs out among the workers.
    """

    def __init__(self, workers=None):
        self.workers = max(1, int(figure_workers() if workers is None else workers))
        pipes = [(os.pipe(), os.pipe()) for _ in range(self.workers)]  # (task r, w), (done r, w)
        sys.stdout.flush()
        sys.stderr.flush()
        pid = os.fork()
        if pid == 0:  # the leader: its own process group, so that the pool is killed as one
            code = 1
            try:
                os.setpgid(0, 0)
                for sg in CHILD_SIGNALS:
                    signal.signal(sg, signal.SIG_DFL)
                for (tr, tw), (dr, dw) in pipes:
                    os.close(tw)
                    os.close(dr)
                _import_matplotlib()  # the import, shared with the workers forked next
                mine, followers = 0, []
                for i in range(1, self.workers):
                    pid = os.fork()
                    if pid == 0:
                        mine, followers = i, []
                        break
                    followers.append(pid)
                for i, ((tr, _), (_, dw)) in enumerate(pipes):
                    if i != mine:
                        os.close(tr)
                        os.close(dw)
                _serve(pipes[mine][0][0], pipes[mine][1][1])
                for pid in followers:  # reaped here: their CPU time is counted in the parent's children
                    os.waitpid(pid, 0)
                code = 0
            finally:
                os._exit(code)
        self.pid = pid
        try:
            os.setpgid(pid, pid)  # also here: whichever of the two runs first
        except OSError:
            pass
        self._task = []
        self._done = []
        for (tr, tw), (dr, dw) in pipes:
            os.close(tr)
            os.close(dw)
            self._task.append(tw)
            self._done.append(dr)
        self._alive = [True] * self.workers

    def __enter__(self):
        return self

    def __exit__(self, kind, value, tb):
        if kind is None:
            self.close()
        else:
            self.kill()

    def run(self, jobs):
        """Draw ``jobs = [(function, args, weight), ...]``: heaviest first to the least loaded worker;
        a worker that fails or has died has its share run here. Returns when every job is done."""
        jobs = list(jobs)
        alive = [i for i in range(self.workers) if self._alive[i]]
        if not alive:
            _run_share([(f, a) for f, a, _ in jobs])
            return
        shares, loads = {i: [] for i in alive}, {i: 0 for i in alive}
        for func, args, weight in sorted(jobs, key=lambda j: -j[2]):
            i = min(alive, key=lambda k: loads[k])
            shares[i].append((func, args))
            loads[i] += max(1, weight)
        failed = []
        try:
            sent = []
            for i, share in shares.items():
                if not share:
                    continue
                body = pickle.dumps(share, protocol=pickle.HIGHEST_PROTOCOL)
                try:
                    _write_all(self._task[i], _HEADER.pack(len(body)) + body)
                    sent.append(i)
                except OSError:  # the worker is gone
                    self._alive[i] = False
                    failed += share
            for i in sent:
                answer = _read_exact(self._done[i], 1)
                if answer != b"\x00":
                    if answer is None:
                        self._alive[i] = False
                    failed += shares[i]
        except BaseException:
            self.kill()
            raise
        _run_share(failed)

    def close(self):
        """End the workers (end of file on their pipes) and reap the leader."""
        for fd in self._task + self._done:
            try:
                os.close(fd)
            except OSError:
                pass
        self._task, self._done = [], []
        self._reap()

    def kill(self):
        """Kill every worker now (the whole process group) and reap the leader."""
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError, OSError):
            try:
                os.kill(self.pid, signal.SIGKILL)
            except (ProcessLookupError, OSError):
                pass
        self.close()

    def _reap(self):
        if self.pid:
            try:
                os.waitpid(self.pid, 0)
            except ChildProcessError:
                pass
            self.pid = 0


_RUNNING = []


def running_pool():
    """The pool :func:`figure_pool` started, or ``None``."""
    return _RUNNING[-1] if _RUNNING else None


@contextmanager
def figure_pool(enabled=True):
    """Start a :class:`FigurePool` for the block (``enabled`` and :func:`figure_workers` >= 2 and
    ``os.fork``), used by every :func:`draw` inside it; yields the pool or ``None``."""
    if not enabled or figure_workers() < 2 or not hasattr(os, "fork"):
        yield None
        return
    pool = FigurePool()
    _RUNNING.append(pool)
    try:
        with pool:
            yield pool
    finally:
        _RUNNING.remove(pool)


def draw(jobs):
    """Run drawing jobs ``[(function, args, weight), ...]``: on the running pool, else on a pool forked
    for the call (:func:`figure_workers` >= 2), else here, in order."""
    jobs = list(jobs)
    if not jobs:
        return
    pool = running_pool()
    if pool is not None:
        pool.run(jobs)
        return
    workers = min(figure_workers(), len(jobs))
    if workers < 2 or not hasattr(os, "fork"):
        _run_share([(f, a) for f, a, _ in jobs])
        return
    with FigurePool(workers) as pool:
        pool.run(jobs)
