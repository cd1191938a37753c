"""Output folders that never destroy a user's files.

Every command that writes a folder (``simulate``, ``codegen``, ``report``, ``sweep``,
``derive --out``, ``bench``, ``design ... --out``, and the study scripts) writes it
through :func:`output_dir`, which follows one set of rules:

* An ``--out`` that is an existing file is refused, and so is an existing folder that
  is not empty and was not written by the workbench. The refusal is one
  :class:`~workbench.errors.WorkbenchError` line naming the files in the way; nothing
  is touched.
* Every folder the workbench writes holds a manifest, :data:`MANIFEST`
  (``.workbench-output.json``): the command, the workbench version and the files it
  wrote (paths relative to the folder, sorted; no time stamp, no machine path, so a
  committed manifest rebuilds the same).
* Rebuilding such a folder replaces the files the manifest lists. Files the user added
  keep their place; a new output file whose path a user's file already holds is
  refused, before anything is moved.
* A failed or interrupted run (an exception, ``SIGINT``, ``SIGTERM``, ``SIGHUP``) leaves
  the previous output as it was and removes its temporary folder. The output is
  written into a hidden staging folder first (beside a new target, inside an existing
  one) and moved into place only once it is complete; the moves themselves run with
  those signals deferred and are rolled back on an error. A staging folder left by a
  process killed outright (``SIGKILL``) is removed by the next run into the same target.

A single file (``wb.log(res, path)``) is written by :func:`write_file` under the same rule: the
manifest of the file's folder lists it, and an existing file is replaced only if that manifest
already lists it (the folder's other files are the user's and are left alone).

The staging folders are named ``.workbench-tmp-<pid>-*`` (inside the target) or
``.<target>.workbench-tmp-<pid>-*`` (beside it); a live process's folder is never
removed.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import tempfile
import threading
from contextlib import contextmanager
from pathlib import Path

from ..errors import WorkbenchError

__all__ = ["MANIFEST", "OutputPlan", "output_dir", "atomic_output_dir", "check_output_dir", "read_manifest", "written_files",
           "write_file"]

#: The manifest file of every folder the workbench writes.
MANIFEST = ".workbench-output.json"

#: Marker of the manifest (``"written_by"``) and the staging prefix.
WRITER = "workbench"
_TMP = "workbench-tmp-"
_SIGNALS = tuple(s for s in (getattr(signal, n, None) for n in ("SIGINT", "SIGTERM", "SIGHUP")) if s is not None)


class OutputPlan:
    """What :func:`check_output_dir` found at a target.

    Attributes
    ----------
    target : pathlib.Path
        The resolved folder.
    exists : bool
        Whether it exists already (as a folder).
    owned : set of str
        The files the workbench wrote there before (from the manifest; empty for a new
        or empty folder).
    """

    def __init__(self, target, exists, owned):
        self.target, self.exists, self.owned = target, exists, set(owned)


def read_manifest(folder):
    """The manifest of ``folder`` as a dict, or ``None`` where there is none.

    Raises
    ------
    WorkbenchError
        Where the file exists but is not a workbench manifest.
    """
    path = Path(folder) / MANIFEST
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        data = None
    if not (isinstance(data, dict) and data.get("written_by") == WRITER and isinstance(data.get("files"), list)
            and all(isinstance(f, str) for f in data["files"])):
        raise WorkbenchError(f"refusing to write into {folder}: its {MANIFEST} is not a workbench manifest")
    bad = [f for f in data["files"] if not _safe_relative(f)]
    if bad:
        raise WorkbenchError(f"refusing to write into {folder}: its {MANIFEST} lists a path outside the folder ({bad[0]!r})")
    return data


def written_files(folder):
    """The files the workbench wrote into ``folder`` (its manifest's list; empty without one)."""
    m = read_manifest(folder)
    return [] if m is None else list(m["files"])


def _safe_relative(p):
    parts = Path(p).parts
    return bool(parts) and not Path(p).is_absolute() and ".." not in parts and parts[0] != MANIFEST


def _ours(name, target_name=None):
    """Whether a folder entry is a staging folder of this module: inside a target
    (``target_name=None``) or beside the target ``target_name``."""
    if target_name is None:
        return name.startswith("." + _TMP)
    return name.startswith(f".{target_name}.{_TMP}")


def _pid_of(name):
    try:
        return int(name.split(_TMP, 1)[1].split("-", 1)[0])
    except (IndexError, ValueError):
        return None


def _alive(pid):
    if pid is None:
        return True  # unknown: leave it
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:
        return True
    return True


def _remove_stale(folder, target_name=None):
    """Remove staging folders of dead processes from ``folder``."""
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return
    for e in entries:
        if _ours(e.name, target_name) and not _alive(_pid_of(e.name)):
            shutil.rmtree(e.path, ignore_errors=True)


def _listing(names, limit=5):
    names = sorted(names)
    head = ", ".join(names[:limit])
    return head + (f" and {len(names) - limit} more" if len(names) > limit else "")


def _walk_files(root):
    """Relative posix paths of the files (and symlinks) under ``root``, sorted."""
    root = Path(root)
    out = []
    for dirpath, dirnames, filenames in os.walk(root):
        d = Path(dirpath)
        for n in list(dirnames):
            if (d / n).is_symlink():
                out.append((d / n).relative_to(root).as_posix())
                dirnames.remove(n)
        out.extend((d / n).relative_to(root).as_posix() for n in filenames)
    return sorted(out)


def check_output_dir(target):
    """Refuse a target the rules forbid; return what is there.

    Parameters
    ----------
    target : str or pathlib.Path
        The output folder (``--out``).

    Returns
    -------
    OutputPlan

    Raises
    ------
    WorkbenchError
        ``target`` is an existing file, or a non-empty folder that was not written by
        the workbench (the message names the files in the way).
    """
    t = Path(target).expanduser()
    try:
        t = t.resolve()
    except OSError as exc:
        raise WorkbenchError(f"cannot use output folder {target}: {exc.strerror or exc}") from None
    if t.exists() and not t.is_dir():
        raise WorkbenchError(f"refusing to write into {target}: it is an existing file, not a folder")
    if not t.exists():
        return OutputPlan(t, False, ())
    try:
        entries = [e for e in os.listdir(t) if not _ours(e) and e != MANIFEST]
    except OSError as exc:
        raise WorkbenchError(f"cannot read output folder {target}: {exc.strerror or exc}") from None
    manifest = read_manifest(t)
    if manifest is None:
        if entries:
            raise WorkbenchError(
                f"refusing to write into {target}: it holds files the workbench did not write "
                f"({_listing(entries)}); give an empty or new folder")
        return OutputPlan(t, True, ())
    return OutputPlan(t, True, manifest["files"])


class _Deferred:
    """Signals turned into exceptions while a run writes, deferred while files move."""

    def __init__(self):
        self.pending = None
        self.defer = False
        self.old = {}

    def _handler(self, signum, frame):
        if self.defer:
            self.pending = signum
            return
        self._raise(signum)

    @staticmethod
    def _raise(signum):
        if signum == getattr(signal, "SIGINT", None):
            raise KeyboardInterrupt
        raise SystemExit(128 + signum)

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            for s in _SIGNALS:
                try:
                    self.old[s] = signal.signal(s, self._handler)
                except (ValueError, OSError):
                    pass
        return self

    def __exit__(self, *exc):
        for s, h in self.old.items():
            signal.signal(s, h)
        self.old = {}
        return False

    @contextmanager
    def deferred(self):
        self.defer = True
        try:
            yield
        finally:
            self.defer = False
        if self.pending is not None:
            s, self.pending = self.pending, None
            self._raise(s)


def _current_command():
    try:
        import click

        ctx = click.get_current_context(silent=True)
    except ImportError:
        ctx = None
    return ctx.command_path if ctx is not None and ctx.command_path else WRITER


def _manifest_text(command, files):
    from .. import __version__

    return json.dumps({"written_by": WRITER, "command": command, "version": __version__, "files": sorted(files)},
                      indent=2) + "\n"


@contextmanager
def output_dir(target, *, command=None, merge=False):
    """Yield a staging folder; move its files into ``target`` on success, by the rules above.

    .. math::

        \\mathrm{target}' = (\\mathrm{target} \\setminus \\mathrm{owned}) \\cup \\mathrm{new}

    (with ``merge=True``: :math:`\\mathrm{target} \\cup \\mathrm{new}`, the files of earlier
    runs that this run did not write are kept and stay in the manifest).

    Parameters
    ----------
    target : str or pathlib.Path
        The output folder.
    command : str, optional
        What wrote it, for the manifest (``"workbench codegen"``); default: the running
        click command's path, else ``"workbench"``.
    merge : bool
        Keep the workbench's earlier files that this run does not write (``workbench bench
        --only NAME`` adds one result to a folder of results).

    Yields
    ------
    pathlib.Path
        An empty staging folder to write the output into.

    Raises
    ------
    WorkbenchError
        The target is refused (see :func:`check_output_dir`), a new file's path is held
        by a user's file, or the file system refuses a write.
    """
    plan = check_output_dir(target)
    t = plan.target
    command = command or _current_command()
    created = []
    staging = None
    with _Deferred() as sig:  # before the staging folder exists: a signal always finds the cleanup
        try:
            with sig.deferred():
                staging = _make_staging(plan, created, target)
            yield staging
            with sig.deferred():
                if plan.exists:
                    _commit_into(plan, staging, command, merge, target)
                else:
                    (staging / MANIFEST).write_text(_manifest_text(command, _walk_files(staging)))
                    os.rename(staging, t)
        except BaseException:
            if staging is not None:
                shutil.rmtree(staging, ignore_errors=True)
            _rmdirs(created)
            raise
        finally:
            if staging is not None and staging.exists() and plan.exists:
                shutil.rmtree(staging, ignore_errors=True)


def _make_staging(plan, created, shown):
    """The staging folder: inside an existing target, beside a new one (``created``: parents made)."""
    t = plan.target
    try:
        if plan.exists:
            _remove_stale(t)
            staging = Path(tempfile.mkdtemp(prefix=f".{_TMP}{os.getpid()}-", dir=t))
        else:
            p = t.parent
            missing = []
            while not p.exists():
                missing.append(p)
                p = p.parent
            t.parent.mkdir(parents=True, exist_ok=True)
            created.extend(missing)
            _remove_stale(t.parent, t.name)
            staging = Path(tempfile.mkdtemp(prefix=f".{t.name}.{_TMP}{os.getpid()}-", dir=t.parent))
        os.chmod(staging, 0o755)  # mkdtemp's 0700 is not what an output folder should have
    except OSError as exc:
        _rmdirs(created)
        raise WorkbenchError(f"cannot write output folder {shown}: {exc.strerror or exc}") from None
    return staging


def _rmdirs(dirs):
    for d in dirs:  # deepest first
        try:
            d.rmdir()
        except OSError:
            pass


def _commit_into(plan, staging, command, merge, shown):
    """Move the staged files into an existing target (rolled back on any error)."""
    t = plan.target
    owned = check_output_dir(t).owned  # the target may have changed since the first check: read it again
    new = [f for f in _walk_files(staging) if f != MANIFEST]
    removed = set() if merge else owned - set(new)
    in_way = []
    for f in new:
        dest = t / f
        if f in owned:
            if dest.is_dir() and not dest.is_symlink():
                in_way.append(f)
        elif dest.exists() or dest.is_symlink():
            in_way.append(f)
        parts = Path(f).parts
        for k in range(1, len(parts)):
            comp = "/".join(parts[:k])
            c = t / comp
            if (c.is_symlink() or (c.exists() and not c.is_dir())) and comp not in removed:
                in_way.append(comp)
    if in_way:
        raise WorkbenchError(f"refusing to write into {shown}: files the workbench did not write are in the way "
                             f"({_listing(set(in_way))}); move them or give another folder")
    backup = staging / ".old"
    moved_old, placed, made = [], [], []
    try:
        for f in sorted(removed | (set(new) & owned)):
            src = t / f
            if src.exists() or src.is_symlink():
                b = backup / f
                b.parent.mkdir(parents=True, exist_ok=True)
                os.rename(src, b)
                moved_old.append(f)
        for f in new:
            dest = t / f
            parent = dest.parent
            todo = []
            while not parent.exists():
                todo.append(parent)
                parent = parent.parent
            for d in reversed(todo):
                d.mkdir()
                made.append(d)
            os.rename(staging / f, dest)
            placed.append(f)
        final = (owned | set(new)) if merge else set(new)
        mtmp = staging / (MANIFEST + ".new")
        mtmp.write_text(_manifest_text(command, final))
        os.replace(mtmp, t / MANIFEST)
    except BaseException as exc:
        for f in reversed(placed):
            try:
                os.remove(t / f)
            except OSError:
                pass
        _rmdirs(reversed(made))
        for f in reversed(moved_old):
            try:
                (t / f).parent.mkdir(parents=True, exist_ok=True)
                os.rename(backup / f, t / f)
            except OSError:
                pass
        if isinstance(exc, OSError):
            raise WorkbenchError(f"cannot write output folder {shown}: {exc.strerror or exc}") from None
        raise
    # folders that only held the workbench's removed files
    for f in sorted(removed, key=lambda s: -s.count("/")):
        d = (t / f).parent
        while d != t:
            try:
                d.rmdir()
            except OSError:
                break
            d = d.parent


def atomic_output_dir(target, *, command=None, merge=False):
    """Yield a staging folder; move it into ``target`` on success (see :mod:`workbench.io.output`).

    The writing commands' name for :func:`output_dir`: the folder follows its rules
    (a user's files are never deleted or
    overwritten; every written folder holds a ``.workbench-output.json`` manifest).
    """
    return output_dir(target, command=command, merge=merge)


def write_file(path, text, *, command=None, what="write"):
    """Write one file ``path`` into a folder that may hold the user's files, by the rules above.

    An existing ``path`` is replaced only if the manifest of its folder (:data:`MANIFEST`)
    lists it, i.e. the workbench wrote it; the file is then added to that manifest (created if
    the folder has none; the other files it lists keep their place). The text goes to a
    temporary file first and is moved into place complete.

    Parameters
    ----------
    path : str or pathlib.Path
    text : str
    command : str, optional
        What wrote it, for the manifest (default: the running click command's path).
    what : str
        Names the writer in the one-line error.

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    WorkbenchError
        ``path`` is a folder, its folder does not exist, it exists and the workbench did not
        write it, the folder's manifest is not the workbench's, or the file system refuses.
    """
    p = Path(path)
    if p.is_dir():
        raise WorkbenchError(f"{what}: {p} is a folder; give a file name")
    folder = p.parent
    if not folder.is_dir():
        raise WorkbenchError(f"{what}: folder {folder} does not exist")
    manifest = read_manifest(folder)
    owned = set(manifest["files"]) if manifest else set()
    existed = p.exists() or p.is_symlink()
    if existed and (p.name not in owned or p.is_symlink()):
        raise WorkbenchError(f"{what}: {p} exists and the workbench did not write it ({folder / MANIFEST} "
                             f"does not list it); not overwritten")
    tmp = folder / f".{p.name}.{_TMP}{os.getpid()}"
    mtmp = folder / f".{MANIFEST}.{_TMP}{os.getpid()}"
    try:
        tmp.write_text(text, encoding="utf-8")
        os.replace(tmp, p)
        try:
            mtmp.write_text(_manifest_text(command or (manifest or {}).get("command") or _current_command(),
                                           owned | {p.name}), encoding="utf-8")
            os.replace(mtmp, folder / MANIFEST)
        except BaseException:
            if not existed:  # not listed: a file the manifest does not own must not stay behind
                p.unlink(missing_ok=True)
            raise
    except OSError as exc:
        raise WorkbenchError(f"{what}: cannot write {p}: {exc.strerror or exc}") from None
    finally:
        for f in (tmp, mtmp):
            try:
                f.unlink()
            except OSError:
                pass
    return p
