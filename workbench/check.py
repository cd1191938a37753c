"""``workbench check``: compute a verdict for every claim of a derivation source.

::

    workbench check [--source khan2015] [--only ID[,ID...]] [--json] [--fail-on-fails]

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

from .errors import WorkbenchError

__all__ = ["check_command", "run_check"]


def _evaluate(c):
    try:
        return c.evaluate()
    except WorkbenchError:
        raise
    except Exception as exc:
        raise WorkbenchError(f"claim {c.id}: evaluation failed: {type(exc).__name__}: {exc}") from None


def _worker(args):
    """Evaluate the claims with the given ids in a fresh process (claims hold SX, not picklable)."""
    source, ids = args
    from .claims import load_claims

    wanted = set(ids)
    return [(c.id, _evaluate(c)) for c in load_claims(source) if c.id in wanted]


def run_check(source="khan2015", only=None, jobs=1):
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
    """
    from .claims import load_claims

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
    if jobs <= 1 or len(claims) < 2:
        return [(c, _evaluate(c)) for c in claims]
    import multiprocessing as mp

    ids = [c.id for c in claims]
    chunks = [ids[k::jobs] for k in range(jobs)]
    with mp.get_context("spawn").Pool(jobs) as pool:
        done = dict(kv for part in pool.map(_worker, [(str(source), ch) for ch in chunks]) for kv in part)
    return [(c, done[c.id]) for c in claims]


@click.command("check")
@click.option("--source", default="khan2015", show_default=True, help="derivations/<name>, a .py derivation file or a folder")
@click.option("--only", multiple=True, metavar="ID", help="check only these claim ids (repeat or comma-separate)")
@click.option("--json", "as_json", is_flag=True, help="write the JSON document to stdout instead of the table")
@click.option("--fail-on-fails", is_flag=True, help="exit 1 if any claim fails")
@click.option("--jobs", default=None, type=click.IntRange(1, 64), help="worker processes (same verdicts); default: 2 on a multi-core machine for sources of 40 claims or more, else 1")
def check_command(source, only, as_json, fail_on_fails, jobs):
    """Compute a verdict (holds / fails / inconclusive) for every claim of a derivation; holds are proven (with a certificate) or unrefuted."""
    from .claims import table, to_json

    pairs = run_check(source, only, jobs=jobs)
    click.echo(to_json(pairs) if as_json else table(pairs))
    if fail_on_fails and any(v.verdict == "fails" for _, v in pairs):
        sys.exit(1)
