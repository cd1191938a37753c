"""Compiled Functions for the simulator: ``compiled()`` and the cache of gcc-built libraries.

:func:`compiled` turns a ``casadi.Function`` into a ``casadi.external`` loaded from a shared
library built with gcc (``-O2`` by default, :data:`OPT_LEVELS`, ``$WORKBENCH_OPT``) and cached
under :func:`cache_root` by a hash of the generated source, the compiler and its flags;
:func:`cached_library` does the same for a hand-written C translation unit. A build prints one
progress line on stderr, and an interrupted build kills gcc and leaves the cache clean.
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

from ..errors import WorkbenchError
from .sources import generate_sources, jacobian_wrt

__all__ = ["OPT_LEVELS", "DEFAULT_OPT", "COMPILE_FLAGS", "cache_root", "cached_library", "compiled"]

#: Flags of every shared library :func:`compiled` builds (after the optimisation level).
COMPILE_FLAGS = ("-fPIC", "-shared")

#: Optimisation levels :func:`compiled` accepts (argument ``opt`` or ``$WORKBENCH_OPT``).
OPT_LEVELS = ("-O0", "-O1", "-O2", "-O3", "-Os")

#: Default optimisation level.
DEFAULT_OPT = "-O2"


def cache_root(cache_dir=None):
    """Cache folder of :func:`compiled`: ``cache_dir``, ``$WORKBENCH_CACHE`` or ``~/.cache/workbench``."""
    if cache_dir is not None:
        return Path(cache_dir)
    env = os.environ.get("WORKBENCH_CACHE")
    return Path(env) if env else Path.home() / ".cache" / "workbench"


def cached_library(name, source, *, flags=("-O2",), args=(), key="", cache_dir=None, progress=None):
    """A shared library ``lib<name>.so`` built once from the C text ``source`` into the cache.

    The library lives in ``<root>/compiled/<name>-<hash>/`` (``root``: :func:`cache_root`), the
    hash covering the source, the compiler, ``flags``, ``args``, CasADi's version and ``key``
    (anything else the build depends on, e.g. a linked library's version). An existing library
    is reused; a build goes to a temporary folder renamed into place (a concurrent build of the
    same library loses the race harmlessly). The command is ``$CC flags -fPIC -shared source.c
    args -o lib<name>.so -lm``, run in the temporary folder.

    Parameters
    ----------
    name : str
    source : str
        The C translation unit.
    flags, args : sequence of str
        Compiler flags before the source; arguments after it (include folders, libraries).
    key : str
        Extra text for the hash.
    cache_dir : path, optional
    progress : str, optional
        A line printed on stderr before a build (none when the library is cached).

    Returns
    -------
    pathlib.Path
        The library. Raises :class:`~workbench.errors.WorkbenchError` (one line: the compiler's
        first error) when there is no compiler, no cache folder, or the build fails.
    """
    cc = _compiler()
    root = cache_root(cache_dir) / "compiled"
    h = hashlib.sha256(source.encode())
    h.update(" ".join((cc, *flags, "|", *args, "|", ca.__version__, key)).encode())
    final = root / f"{name}-{h.hexdigest()[:24]}"
    lib = final / f"lib{name}.so"
    if lib.exists():
        return lib
    work = _build_folder(root, name)
    try:
        src = work / f"{name}.c"
        src.write_text(source)
        if progress:
            import sys

            print(progress, file=sys.stderr)
        cmd = [cc, *flags, "-fPIC", "-shared", str(src), *args, "-o", str(work / lib.name), "-lm"]
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=work)
        if r.returncode != 0:
            msg = next((ln for ln in r.stderr.splitlines() if "error" in ln), None) or (r.stderr.strip().splitlines() or ["?"])[0]
            raise WorkbenchError(f"compiling {name} failed: {msg.strip()}")
        work = _publish(work, final, lib)
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    return lib


def _build_folder(root, name):
    """A fresh temporary build folder ``root/.<name>-*`` (one line on error)."""
    try:
        root.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f".{name}-", dir=root))
    except OSError as exc:
        raise WorkbenchError(f"cannot use cache folder {root}: {exc.strerror or exc}") from None


def _publish(work, final, lib):
    """Rename the build folder ``work`` to ``final``; None when it moved, else ``work`` (to be
    removed: another process published ``lib`` first). Raises when neither happened."""
    try:
        os.rename(work, final)
        return None
    except OSError:
        if not lib.exists():  # lost a race only if the other process succeeded
            raise
        return work


def _compiler():
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise WorkbenchError(f"C compiler {cc!r} not found (set $CC)")
    return cc


def _opt_level(opt):
    """``opt`` (``"-O1"``, ``"O1"``, ``1``), else ``$WORKBENCH_OPT``, else ``-O2``; checked."""
    source = "opt"
    if opt is None:
        opt = os.environ.get("WORKBENCH_OPT")
        source = "$WORKBENCH_OPT"
        if not opt:
            return DEFAULT_OPT
    text = str(opt).strip()
    if not text.startswith("-"):
        text = "-" + (text if text.upper().startswith("O") else "O" + text)
    text = "-O" + text[2:] if text[1:2] in ("o", "O") else text
    if text not in OPT_LEVELS:
        raise WorkbenchError(f"{source} must be one of {', '.join(OPT_LEVELS)}, got {opt!r}")
    return text


def _progress_thread(name, nbytes, opt, stream):
    """Start a thread printing ``compiling <name> (<size> C, <opt>) ... <s> s`` on ``stream``
    (updated in place with ``\\r`` on a terminal, once otherwise). Returns ``stop(ok)``."""
    import threading
    import time

    size = f"{nbytes / 1e6:.1f} MB" if nbytes >= 1e5 else f"{nbytes / 1e3:.0f} kB"
    head = f"compiling {name} ({size} C, gcc {opt}) ..."
    tty = hasattr(stream, "isatty") and stream.isatty()
    t0 = time.monotonic()
    done = threading.Event()

    def run():
        while not done.wait(1.0):
            if tty:
                stream.write(f"\r{head} {time.monotonic() - t0:.0f} s")
                stream.flush()

    if tty:
        stream.write(f"\r{head} 0 s")
    else:
        stream.write(head + "\n")
    stream.flush()
    th = threading.Thread(target=run, daemon=True)
    th.start()

    def stop(ok):
        done.set()
        th.join()
        if tty:
            tail = f"{time.monotonic() - t0:.0f} s" if ok else "interrupted"
            stream.write(f"\r{head} {tail}\n")
            stream.flush()

    return stop


def _run_compiler(cmd, name, nbytes, opt, progress):
    """Run gcc; on any interruption (KeyboardInterrupt included) kill it before re-raising."""
    import sys

    stop = _progress_thread(name, nbytes, opt, sys.stderr) if progress else None
    ok = False
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _, err = proc.communicate()
        ok = proc.returncode == 0
    except BaseException:
        proc.kill()
        proc.wait()
        raise
    finally:
        if stop is not None:
            stop(ok)
    if not ok:
        first = (err.strip().splitlines() or ["?"])[0]
        raise WorkbenchError(f"compiling {name} failed: {first}")


def compiled(fun, *, cache_dir=None, opt=None, jac_wrt=None, progress=True, jacobian=True):
    """``fun`` as a ``casadi.external`` from generated C compiled with gcc (``-O2`` by default).

    Without ``jac_wrt`` the shared library holds ``<name>`` and ``jac_<name>``
    (``fun.jacobian()``, every output w.r.t. every input), so derivatives requested by
    CasADi (CVODES's Newton iterations, Jacobians of expressions built on the result)
    use the generated exact Jacobian; finite differences stay disabled (CasADi's default
    ``enable_fd=False``).

    With ``jac_wrt="x"`` the library holds ``<name>`` and ``<name>_jac_x`` only: the
    sparse Jacobian of the first output w.r.t. that one input (for an ODE right-hand
    side, what CVODES needs, without the columns of ``t`` and ``p``), and the result is
    the pair ``(external, jacobian external)``; :func:`ode_function` wraps it into one
    Function for ``casadi.integrator``. The external alone then has no derivatives
    (asking for them raises CasADi's error, never zeros).

    Parameters
    ----------
    fun : casadi.Function
    cache_dir : path, optional
        Root of the cache (default :func:`cache_root`). The library lives in
        ``<root>/compiled/<name>-<hash>/`` where the hash covers the generated source,
        the compiler and its flags; an existing library is reused. An interrupted build
        (``KeyboardInterrupt``) kills gcc and leaves no temporary folder.
    opt : str or int, optional
        Optimisation level, one of :data:`OPT_LEVELS` (``"-O1"``, ``"O1"`` or ``1``);
        default ``$WORKBENCH_OPT``, else ``-O2``.
    jac_wrt : str, optional
        Name of the one input to differentiate w.r.t. (see above).
    progress : bool
        Print a one-line progress message on stderr while gcc runs.
    jacobian : bool
        ``False``: the library holds ``<name>`` only (no derivatives: asking CasADi for one
        raises its error, never zeros).

    Returns
    -------
    casadi.Function, or (casadi.Function, casadi.Function) with ``jac_wrt``
        Same name, inputs and outputs as ``fun``.
    """
    if not isinstance(fun, ca.Function):
        raise WorkbenchError(f"compiled() needs a casadi.Function, got {type(fun).__name__}")
    name = fun.name()
    cc = _compiler()
    level = _opt_level(opt)
    if jac_wrt is not None:
        jacobian_wrt(fun, jac_wrt)  # checks the input name before any work
    flags = (level,) + COMPILE_FLAGS
    root = cache_root(cache_dir) / "compiled"
    work = _build_folder(root, name)
    try:
        src = generate_sources({name: fun}, work, name=name, with_jacobians=jac_wrt is None and jacobian, jac_wrt=jac_wrt)
        h = hashlib.sha256(src.read_bytes())
        h.update(" ".join((cc,) + flags).encode())
        h.update(ca.__version__.encode())
        final = root / f"{name}-{h.hexdigest()[:24]}"
        lib = final / f"lib{name}.so"
        if not lib.exists():
            cmd = [cc, *flags, str(src), "-o", str(work / f"lib{name}.so"), "-lm"]
            _run_compiler(cmd, name, src.stat().st_size, level, progress)
            work = _publish(work, final, lib)
    finally:
        if work is not None:
            shutil.rmtree(work, ignore_errors=True)
    ext = ca.external(name, str(lib))
    if ext.name_in() != fun.name_in() or ext.name_out() != fun.name_out():
        raise WorkbenchError(f"compiled {name} does not match its source Function's inputs/outputs")
    if jac_wrt is None:
        return ext
    return ext, ca.external(f"{name}_jac_{jac_wrt}", str(lib))
