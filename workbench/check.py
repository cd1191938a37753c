"""``workbench check``: compute a verdict for every claim of a derivation source.

::

    workbench check [--source khan2015] [--only ID[,ID...]] [--json] [--fail-on-fails]

Prints a table (id, statement, verdict, one-line evidence) or, with ``--json``, the JSON
document ``{"claims": [...]}`` on stdout. Exit status 0 when the run completed, whatever
the verdicts; 1 with ``--fail-on-fails`` if any claim fails; 2 on errors (unknown source
or id, broken derivation file).
"""
from __future__ import annotations

import sys

import click

from .errors import WorkbenchError

__all__ = ["check_command", "run_check"]


def run_check(source="khan2015", only=None):
    """Evaluate the claims of ``source`` (optionally only the ids in ``only``).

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
    out = []
    for c in claims:
        try:
            v = c.evaluate()
        except WorkbenchError:
            raise
        except Exception as exc:
            raise WorkbenchError(f"claim {c.id}: evaluation failed: {type(exc).__name__}: {exc}") from None
        out.append((c, v))
    return out


@click.command("check")
@click.option("--source", default="khan2015", show_default=True, help="derivations/<name>, a .py derivation file or a folder")
@click.option("--only", multiple=True, metavar="ID", help="check only these claim ids (repeat or comma-separate)")
@click.option("--json", "as_json", is_flag=True, help="write the JSON document to stdout instead of the table")
@click.option("--fail-on-fails", is_flag=True, help="exit 1 if any claim fails")
def check_command(source, only, as_json, fail_on_fails):
    """Compute a verdict (holds / fails / inconclusive) for every claim of a derivation."""
    from .claims import table, to_json

    pairs = run_check(source, only)
    click.echo(to_json(pairs) if as_json else table(pairs))
    if fail_on_fails and any(v.verdict == "fails" for _, v in pairs):
        sys.exit(1)
