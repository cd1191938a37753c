"""CVODES integration of a closed loop's ODE: options, segments between breaks, failures.

:func:`integrate` integrates ``xdot = rhs(t, x, p)`` with ``casadi.integrator(..., "cvodes", ...)``
(BDF, Newton with the exact Jacobian of the right-hand side), the whole horizon inside the
solver, one call per segment with the dense output grid; the components' breaks (e.g. a
disturbance's onset ``t_on``) cut the horizon into segments, so a discontinuity is a grid point
and never inside a step. :func:`rhs_backend` gives the right-hand side as compiled C when
:func:`workbench.codegen.compiled` is available (``"c"``), else the CasADi VM's (``"vm"``).
:class:`SparseJacobianRHS` wraps a right-hand side whose ``custom_jacobian`` is sparser than its
structural Jacobian, so that CVODES factorises the sparse pattern.
"""
from __future__ import annotations

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = ["DEFAULT_SOLVER", "FULL_JACOBIAN_MAX_OPS", "rhs_backend", "dae", "integrate", "cvodes_options",
           "integrate_segments", "locate_failure", "SparseJacobianRHS"]

DEFAULT_SOLVER = {"abstol": 1e-9, "reltol": 1e-7, "max_num_steps": 500000}


#: A right-hand side whose full Jacobian (w.r.t. t, x and p) has more operations than this is
#: compiled as two libraries (rhs at -O2, d xdot/d x alone at -O1/-O0) behind
#: :func:`workbench.codegen.ode_pair`; below, one library with the full generated Jacobian.
FULL_JACOBIAN_MAX_OPS = 20_000


def rhs_backend(fun, jac=None):
    """``(Function, backend)``: the compiled C version of ``fun`` if possible, else ``fun``.

    With ``jac`` (``d xdot / d x`` of ``fun``) and a large right-hand side, CVODES gets the pair
    of :func:`workbench.codegen.ode_pair` (only the state Jacobian is generated, and gcc time stays
    in seconds for 6-7 joints); backend ``"c"`` either way.
    """
    try:
        from ..codegen import compiled, ode_pair
    except ImportError:
        return fun, "vm"
    try:
        if jac is not None and fun.jacobian().n_instructions() > FULL_JACOBIAN_MAX_OPS:
            return ode_pair(fun, jac), "c"
        return compiled(fun), "c"
    except WorkbenchError as exc:  # e.g. no C compiler: the VM computes the same Function
        import warnings

        warnings.warn(f"compiled backend unavailable ({exc}); using the CasADi VM", stacklevel=2)
        return fun, "vm"


def dae(rhs, nx, npar):
    """The CasADi DAE dict ``{"t", "x", "p", "ode"}`` of ``xdot = rhs(t, x, p)`` on MX symbols
    (``x`` of size ``nx``, ``p`` of size ``npar``), as ``casadi.integrator`` takes it."""
    t = ca.MX.sym("t")
    x = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", npar)
    return {"t": t, "x": x, "p": p, "ode": rhs(t, x, p)}


def integrate(rhs, x0, p, grid, *, breaks=(), solver=None, progress=None, split_state=None, linear_solver=None):
    """Integrate ``xdot = rhs(t, x, p)`` over ``grid`` with CVODES (BDF, exact Jacobian).

    Parameters
    ----------
    rhs : casadi.Function
        ``(t, x, p) -> xdot``.
    x0, p : array_like
    grid : array_like
        Increasing output times; ``grid[0]`` is the initial time.
    breaks : sequence of float
        Times that start a new integrator call (discontinuities); each must be in ``grid``.
    solver : dict
        ``abstol``, ``reltol``, ``max_num_steps``.
    progress : callable, optional
        ``progress(t_reached)`` after every segment.
    split_state : callable, optional
        ``x -> {name: part}`` for the failure message.
    linear_solver : str, optional
        CVODES's linear solver (e.g. ``"csparse"`` for the sparse p-arm loop); CasADi's default otherwise.

    Returns
    -------
    X : numpy.ndarray (len(grid), nx)
    stats : dict
        Summed CVODES statistics of the segments and their count.
    """
    opts = dict(DEFAULT_SOLVER)
    opts.update(solver or {})
    grid = np.asarray(grid, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    p = np.asarray(p, dtype=float)
    iopts = cvodes_options(opts, linear_solver)
    problem = dae(rhs, x0.size, p.size)

    def integrator(a, b):
        return ca.integrator("closed_loop_sim", "cvodes", problem, float(grid[a]), [float(t) for t in grid[a + 1 : b + 1]], iopts)

    def failure(a, b, xa, exc):
        return locate_failure(rhs, xa, p, grid[a : b + 1], iopts, exc, split_state)

    return integrate_segments(integrator, x0, p, grid, breaks, failure=failure, progress=progress, split_state=split_state)


def cvodes_options(solver, linear_solver=None):
    """The CVODES options of a design's ``solver`` table (BDF, Newton with the exact Jacobian)."""
    iopts = {
        "abstol": float(solver["abstol"]),
        "reltol": float(solver["reltol"]),
        "max_num_steps": int(solver["max_num_steps"]),
        "linear_multistep_method": "bdf",
        "newton_scheme": "direct",
        "disable_internal_warnings": True,
    }
    if linear_solver:
        iopts["linear_solver"] = linear_solver
    return iopts


def integrate_segments(integrator, x0, p, grid, breaks=(), *, failure, progress=None, split_state=None, counters=None):
    """Integrate over ``grid`` in segments cut at ``breaks``; return ``(X, stats)``.

    ``integrator(a, b)`` gives the CVODES Function from ``grid[a]`` to the output times
    ``grid[a+1..b]``; ``failure(a, b, x_a, exc)`` the error to raise when CVODES fails.
    Each segment is evaluated through a ``FunctionBuffer`` that writes its states straight
    into the rows ``a+1..b`` of the C-ordered ``X`` (column-major ``nx x (b - a)`` block): no
    DM conversion on the way in or out.

    A reused integrator's ``n_call_*`` and ``t_wall_*`` statistics add up over its calls
    (CVODES's own counts start afresh): pass one ``counters`` dict per set of reused
    integrators and this run's share is reported.
    """
    x0 = np.ascontiguousarray(x0, dtype=float)
    p = np.ascontiguousarray(p, dtype=float).reshape(-1)
    nx = x0.size
    cuts = [0] + [int(np.searchsorted(grid, b)) for b in sorted(breaks) if grid[0] < b < grid[-1]] + [len(grid) - 1]
    X = np.empty((len(grid), nx))
    X[0] = x0
    stats = {"segments": 0}
    for a, b in zip(cuts[:-1], cuts[1:]):
        if b <= a:
            continue
        integ = integrator(a, b)
        xa = X[a].copy()
        buf, run = integ.buffer()
        buf.set_arg(integ.index_in("x0"), memoryview(xa))
        buf.set_arg(integ.index_in("p"), memoryview(p))
        buf.set_res(integ.index_out("xf"), memoryview(X[a + 1 : b + 1].reshape(-1)))
        try:
            run()
        except RuntimeError as exc:
            raise failure(a, b, xa, exc) from None
        Xs = X[a + 1 : b + 1]
        if not np.all(np.isfinite(Xs)):
            bad = int(np.argmax(~np.all(np.isfinite(Xs), axis=1)))
            raise WorkbenchError(
                f"simulation produced non-finite states at t={grid[a + 1 + bad]:.6g} s (last finite state at "
                f"t={grid[a + bad]:.6g} s: {_state_str(X[a + bad], split_state)})"
            )
        st = buf.stats()
        if counters is not None:
            seen = counters.setdefault(id(integ), {})
            for k in [k for k in st if k.startswith(("n_call_", "t_wall_"))]:
                st[k], seen[k] = st[k] - seen.get(k, 0), st[k]
        for k, v in st.items():
            if k in _STAT_KEYS:
                stats[k] = stats.get(k, 0) + v
        stats["segments"] += 1
        if progress:
            progress(float(grid[b]))
    return X, stats


_STAT_KEYS = ("nsteps", "nfevals", "nlinsetups", "netfails", "nniters", "nncfails", "n_call_jacF", "t_wall_daeF", "t_wall_jacF")


def _state_str(x, split_state):
    if split_state is None:
        return np.array2string(np.asarray(x), precision=4, max_line_width=10**6)
    parts = split_state(x)
    return ", ".join(f"{k}={np.array2string(np.atleast_1d(v), precision=4)}" for k, v in parts.items())


def locate_failure(rhs, x0, p, grid, iopts, exc, split_state):
    """The error of a CVODES failure ``exc`` on ``grid`` from ``x0``: re-integrates grid interval by
    interval to locate it (failure path only); a :class:`WorkbenchError` naming the last time reached,
    CVODES's flag and the state there (``split_state(x) -> {name: part}``, optional)."""
    problem = dae(rhs, x0.size, p.size)
    xk, tk = np.asarray(x0, dtype=float), float(grid[0])
    for t1 in grid[1:]:
        try:
            integ = ca.integrator("locate", "cvodes", problem, tk, [float(t1)], iopts)
            xn = np.array(integ(x0=xk, p=p)["xf"]).ravel()
            if not np.all(np.isfinite(xn)):
                raise RuntimeError("non-finite state")
        except RuntimeError:
            break
        xk, tk = xn, float(t1)
    import re

    m = re.search(r"(CV_[A-Z_]+)", str(exc))
    why = f"CVode returned {m.group(1)}" if m else (str(exc).strip().splitlines() or ["unknown error"])[-1][:160]
    return WorkbenchError(
        f"CVODES failed after t={tk:.6g} s ({why}); state there: {_state_str(xk, split_state)}"
    )


class SparseJacobianRHS(ca.Callback):
    """``xdot = f(t, x, p)`` whose Jacobian, and its sparsity, are those of ``jac`` (not CasADi's AD).

    An SX Function's Jacobian *sparsity* is structural: a coupling through aggregates (every
    state feeding every other) makes it dense even when ``custom_jacobian`` returns a sparse
    (e.g. block-diagonal) Jacobian, and CVODES's linear solver then factorises a dense pattern.
    This wrapper reports the sparsity of ``jac``'s outputs instead (a compiled C Function does
    the same through its generated ``jac_``). Keep a reference to it while it is in use.

    Parameters
    ----------
    f : casadi.Function
        ``(t, x, p) -> xdot``.
    jac : casadi.Function
        ``(t, x, p, out_xdot) -> (d xdot/dt, d xdot/dx, d xdot/dp)``, e.g. ``f.jacobian()``.
    name : str
        The callback's name.
    """

    def __init__(self, f, jac, name="rhs_sparse_jacobian"):
        ca.Callback.__init__(self)
        self.f, self.jacf = f, jac
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return 3

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ("t", "x", "p")[i]

    def get_name_out(self, i):
        return "xdot"

    def get_sparsity_in(self, i):
        return self.f.sparsity_in(i)

    def get_sparsity_out(self, i):
        return self.f.sparsity_out(0)

    def eval(self, arg):
        return [self.f(*arg)]

    def has_jacobian(self):
        return True

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        return self.jacf.sparsity_out(iind)

    def get_jacobian(self, name, inames, onames, opts):
        ins = [ca.MX.sym(nm, self.f.sparsity_in(i)) for i, nm in enumerate(("t", "x", "p"))]
        out = ca.MX.sym("out_xdot", self.f.sparsity_out(0))
        J = self.jacf(*ins, out)
        return ca.Function(name, ins + [out], list(J), inames, onames, opts)
