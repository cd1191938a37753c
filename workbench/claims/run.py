"""``workbench check``: compute a verdict for every claim of a derivation source.

::

    workbench check [--source NAME|FILE.py|FOLDER] [--only ID[,ID...]] [--json] [--fail-on-fails]

Prints a table (id, statement, verdict -- ``holds (proven: <method>)``, ``holds
(unrefuted)``, ``fails`` or ``inconclusive`` -- and one-line evidence, then the counts
proven / unrefuted / fails / inconclusive) or, with ``--json``, the JSON document
``{"claims": [{..., "verdict", "proven", "certificate", ...}], "counts": {...}}`` on stdout. Exit status 0 when the run completed, whatever
the verdicts; 1 with ``--fail-on-fails`` if any claim fails; 2 on errors (unknown source
or id, broken derivation file).
"""
from __future__ import annotations

import sys

import click

from ..errors import WorkbenchError

__all__ = ["check_command", "run_check"]


def _evaluate(c):
    try:
        return c.evaluate()
    except WorkbenchError:
        raise
    except Exception as exc:
        raise WorkbenchError(f"claim {c.id}: evaluation failed: {type(exc).__name__}: {exc}") from None


def _worker(args):
    """Evaluate the claims with the given ids in a fresh process (claims hold SX, not picklable);
    each finished id is put on the queue ``q`` (progress)."""
    source, ids, q = args
    from .sources import load_claims

    wanted = set(ids)
    out = []
    for c in load_claims(source):
        if c.id in wanted:
            out.append((c.id, _evaluate(c)))
            if q is not None:
                q.put(c.id)
    return out


def default_source():
    """The project's default study (``[tool.workbench] study`` of ``pyproject.toml``)."""
    from ..io.files import default_study

    s = default_study()
    if not s:
        raise WorkbenchError("give --source (no [tool.workbench] study in pyproject.toml)")
    return s


def run_check(source=None, only=None, jobs=1, progress=None):
    """Evaluate the claims of ``source`` (optionally only the ids in ``only``).

    Parameters
    ----------
    jobs : int or None
        Worker processes (None: 2 on a multi-core machine for 40 claims or more). Every
        claim is seeded by its own id and proof budgets are counted in work, not time,
        so the verdicts do not depend on ``jobs``; only the wall time does.

    Returns
    -------
    list of (Claim, Verdict)

    ``progress(done, total)`` is called after every claim (also from the worker processes).
    """
    from .sources import load_claims

    source = source or default_source()
    claims = load_claims(source)
    if only:
        known = [c.id for c in claims]
        wanted = [s.strip() for item in only for s in item.split(",") if s.strip()]
        unknown = [w for w in wanted if w not in known]
        if unknown:
            raise WorkbenchError(f"unknown claim id(s) {', '.join(unknown)}; known ids: {', '.join(known)}")
        claims = [c for c in claims if c.id in wanted]
    if jobs is None:
        import os

        jobs = 2 if (os.cpu_count() or 1) >= 2 and len(claims) >= 40 else 1
    total = len(claims)
    progress = progress or (lambda done, total: None)
    if jobs <= 1 or len(claims) < 2:
        out = []
        for k, c in enumerate(claims):
            out.append((c, _evaluate(c)))
            progress(k + 1, total)
        return out
    import multiprocessing as mp
    import queue

    ids = [c.id for c in claims]
    chunks = [ids[k::jobs] for k in range(jobs)]
    ctx = mp.get_context("spawn")
    with ctx.Manager() as mgr:
        q = mgr.Queue()
        with ctx.Pool(jobs) as pool:
            res = pool.map_async(_worker, [(str(source), ch, q) for ch in chunks])
            n = 0
            while True:
                try:
                    q.get(timeout=0.2)
                    n += 1
                    progress(n, total)
                except queue.Empty:
                    if res.ready():
                        break
            done = dict(kv for part in res.get() for kv in part)
    return [(c, done[c.id]) for c in claims]


class _CheckProgress:
    """Terminal: a moving bar over the claims on stderr. Otherwise quiet (stdout stays the table or
    the JSON document, and logs stay clean)."""

    def __init__(self):
        self.tty = sys.stderr.isatty()
        self.bar = None
        self.last = -1

    def __call__(self, done, total):
        if self.tty:
            if self.bar is None:
                from tqdm import tqdm

                self.bar = tqdm(total=total, desc="check", unit="claim", file=sys.stderr, leave=False)
            self.bar.n = done
            self.bar.refresh()

    def close(self):
        if self.bar is not None:
            self.bar.close()


@click.command("check")
@click.option("--source", default=None, help="derivations/<name>, a .py derivation file or a folder [default: the project's study, pyproject's [tool.workbench] study]")
@click.option("--only", multiple=True, metavar="ID", help="check only these claim ids (repeat or comma-separate)")
@click.option("--json", "as_json", is_flag=True, help="write the JSON document to stdout instead of the table")
@click.option("--fail-on-fails", is_flag=True, help="exit 1 if any claim fails")
@click.option("--jobs", default=None, type=click.IntRange(1, 64), help="worker processes (same verdicts); default: 2 on a multi-core machine for sources of 40 claims or more, else 1")
def check_command(source, only, as_json, fail_on_fails, jobs):
    """Compute a verdict (holds / fails / inconclusive) for every claim of a derivation; holds are proven (with a certificate) or unrefuted."""
    from .reporting import table, to_json

    bar = _CheckProgress()
    try:
        pairs = run_check(source, only, jobs=jobs, progress=bar)
    finally:
        bar.close()
    click.echo(to_json(pairs) if as_json else table(pairs))
    if fail_on_fails and any(v.verdict == "fails" for _, v in pairs):
        sys.exit(1)
