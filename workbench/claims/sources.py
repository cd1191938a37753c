"""Loading derivation files: the thesis's (``derivations/<name>/``) or a user's own.

A derivation file is a Python module with a function ``claims()`` returning a list of
:class:`~workbench.claims.kinds.Claim`. ``--source khan2015`` loads every ``*.py`` of
``derivations/khan2015/`` (sorted); ``--source path/to/file.py`` loads that file;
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


def _import(path):
    name = "wb_derivation_" + "_".join(path.with_suffix("").parts[-2:]).replace("-", "_").replace(".", "_")
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except WorkbenchError:
        raise
    except Exception as exc:
        raise WorkbenchError(f"cannot load derivation file {path}: {type(exc).__name__}: {exc}") from None
    if not hasattr(mod, "claims"):
        raise WorkbenchError(f"derivation file {path} has no function claims()")
    return mod


def load_claims(source):
    """All claims of ``source``, in file order; ids must be unique."""
    out, seen = [], {}
    for path in source_files(source):
        mod = _import(path)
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
