"""Loading user files by path: design files, derivation files, ``file.py:name`` references.

A file inside a folder that has an ``__init__.py`` is imported as a submodule of that
folder's package (named after the folder), so study folders can use relative imports
(``from .controller import ...``). Loaded modules are cached by resolved path.
"""
from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

from ..errors import WorkbenchError

__all__ = ["load_module", "load_object", "project_root", "project_config", "default_study"]


def project_root():
    """The repository folder (the parent of the ``workbench`` package)."""
    return Path(__file__).resolve().parents[2]


_CONFIG_CACHE = {}


def project_config():
    """The ``[tool.workbench]`` table of the project's ``pyproject.toml`` (``{}`` without one).

    Read from :func:`project_root`; cached by the file's modification time. A file that
    is not valid TOML is a :class:`WorkbenchError`.
    """
    import tomllib

    path = project_root() / "pyproject.toml"
    try:
        stamp = path.stat().st_mtime_ns
    except OSError:
        return {}
    hit = _CONFIG_CACHE.get(path)
    if hit is not None and hit[0] == stamp:
        return hit[1]
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError):
        return {}
    except tomllib.TOMLDecodeError as exc:
        raise WorkbenchError(f"pyproject.toml is not valid TOML: {exc}") from None
    tool = data.get("tool", {})
    cfg = tool.get("workbench", {}) if isinstance(tool, dict) else {}
    if not isinstance(cfg, dict):
        raise WorkbenchError("pyproject.toml: [tool.workbench] must be a table")
    _CONFIG_CACHE[path] = (stamp, cfg)
    return cfg


def _load_package(folder):
    folder = folder.resolve()
    name = folder.name.replace("-", "_")
    mod = sys.modules.get(name)
    if mod is not None:
        paths = [Path(p).resolve() for p in getattr(mod, "__path__", [])]
        if folder in paths:
            return name
        raise WorkbenchError(f"cannot load package folder {folder.name!r}: a different module named {name!r} is loaded")
    spec = importlib.util.spec_from_file_location(name, folder / "__init__.py", submodule_search_locations=[str(folder)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    try:
        spec.loader.exec_module(mod)
    except Exception as exc:
        sys.modules.pop(name, None)
        raise WorkbenchError(f"cannot load package {folder}: {type(exc).__name__}: {exc}") from None
    return name


def load_module(path, *, what="file"):
    """Import the Python file ``path`` (cached); errors are one-line :class:`WorkbenchError`."""
    path = Path(path)
    if path.suffix != ".py":
        raise WorkbenchError(f"{what} {path} is not a .py file")
    if not path.is_file():
        raise WorkbenchError(f"{what} not found: {path}")
    path = path.resolve()
    try:
        if (path.parent / "__init__.py").is_file():
            pkg = _load_package(path.parent)
            if path.name == "__init__.py":
                return sys.modules[pkg]
            return importlib.import_module(f"{pkg}.{path.stem}")
        name = "wb_user_" + "_".join(path.with_suffix("").parts[-2:]).replace("-", "_").replace(".", "_")
        mod = sys.modules.get(name)
        if mod is not None and Path(getattr(mod, "__file__", "")).resolve() == path:
            return mod
        spec = importlib.util.spec_from_file_location(name, path)
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        try:
            spec.loader.exec_module(mod)
        except BaseException:
            sys.modules.pop(name, None)
            raise
        return mod
    except WorkbenchError:
        raise
    except Exception as exc:
        msg = (str(exc).strip().splitlines() or [""])[-1]
        raise WorkbenchError(f"cannot load {what} {path.name}: {type(exc).__name__}: {msg}") from None


def load_object(ref, *, base=None, what="function"):
    """``"path/to/file.py:name"`` (relative to ``base``) -> the object ``name`` of that file."""
    if not isinstance(ref, str) or ":" not in ref:
        raise WorkbenchError(f"{what} reference must be 'file.py:name', got {ref!r}")
    file, _, name = ref.rpartition(":")
    p = Path(file)
    if not p.is_absolute() and base is not None:
        p = Path(base) / p
    mod = load_module(p, what=f"{what} file")
    if not hasattr(mod, name):
        raise WorkbenchError(f"{p.name} has no {what} {name!r}")
    return getattr(mod, name)


def default_study():
    """The project's default study: ``[tool.workbench] study`` of ``pyproject.toml``."""
    import tomllib

    try:
        cfg = tomllib.loads((project_root() / "pyproject.toml").read_text())
        return cfg["tool"]["workbench"]["study"]
    except (OSError, KeyError, tomllib.TOMLDecodeError):
        return None
