"""Loading derivation files: a study's (``derivations/<name>/``) or a user's own.

A derivation file is a Python module with a function ``claims()`` returning a list of
:class:`~workbench.claims.kinds.Claim`. ``--source NAME`` loads every ``*.py`` of
``derivations/NAME/`` (sorted); ``--source path/to/file.py`` loads that file;
``--source path/to/folder`` every ``*.py`` in it.
"""
from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

from ..errors import WorkbenchError
from .kinds import Claim

__all__ = ["derivations_root", "source_files", "load_claims"]


def derivations_root():
    """The repository's ``derivations/`` folder."""
    return Path(__file__).resolve().parents[2] / "derivations"


def source_files(source):
    """The derivation files of ``source`` (a name under ``derivations/``, a file or a folder)."""
    p = Path(source)
    if p.suffix == ".py":
        if not p.is_file():
            raise WorkbenchError(f"derivation file not found: {source}")
        return [p.resolve()]
    if p.is_dir():
        folder = p
    else:
        folder = derivations_root() / source
        if not folder.is_dir():
            known = sorted(d.name for d in derivations_root().iterdir() if d.is_dir() and not d.name.startswith(("_", ".")))
            raise WorkbenchError(f"unknown source {source!r}: not a .py file or folder; known: {', '.join(known)}")
    files = sorted(f for f in folder.glob("*.py") if not f.name.startswith("_"))
    if not files:
        raise WorkbenchError(f"no derivation files (*.py) in {folder}")
    return [f.resolve() for f in files]


def _import(path, required=True):
    """Import a derivation file (a study folder's files as its package's submodules)."""
    from ..io.files import load_module

    mod = load_module(path, what="derivation file")
    if not hasattr(mod, "claims"):
        if required:
            raise WorkbenchError(f"derivation file {path.name} has no function claims()")
        return None
    return mod


def load_claims(source):
    """All claims of ``source``, in file order; ids must be unique."""
    out, seen = [], {}
    files = source_files(source)
    single = Path(source).suffix == ".py"
    for path in files:
        mod = _import(path, required=single)  # in a folder, modules without claims() are its code
        if mod is None:
            continue
        try:
            cl = list(mod.claims())
        except WorkbenchError:
            raise
        except Exception as exc:
            raise WorkbenchError(f"claims() of {path.name} failed: {type(exc).__name__}: {exc}") from None
        for c in cl:
            if not isinstance(c, Claim):
                raise WorkbenchError(f"{path.name}: claims() returned a {type(c).__name__}, not a Claim")
            if c.id in seen:
                raise WorkbenchError(f"claim id {c.id!r} defined twice ({seen[c.id]} and {path.name})")
            seen[c.id] = path.name
            out.append(c)
    return out
