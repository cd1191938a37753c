"""ODE right-hand sides for ``casadi.integrator`` evaluated by compiled C, with the compiled sparse
Jacobian w.r.t. the state: :func:`ode_function` (one library) and :func:`ode_pair` (the
right-hand side and its Jacobian compiled separately, each at its own optimisation level).
"""
from __future__ import annotations

import casadi as ca

from ..errors import WorkbenchError
from .cache import compiled

__all__ = ["JAC_O1_MAX_OPS", "ode_pair", "ode_function"]


class _ODEFunction(ca.Callback):
    """``f(t, x, p)`` evaluated by compiled C, whose derivatives w.r.t. ``wrt`` come from
    the compiled sparse Jacobian (see :func:`ode_function`)."""

    def __init__(self, fun, ext, jac, wrt, opts):
        ca.Callback.__init__(self)
        self.fun, self.ext, self.jac = fun, ext, jac
        self.k = fun.name_in().index(wrt)
        self._keep = []
        self.construct(fun.name(), {"enable_fd": False, **opts})

    def get_n_in(self):
        return self.fun.n_in()

    def get_n_out(self):
        return self.fun.n_out()

    def get_name_in(self, i):
        return self.fun.name_in(i)

    def get_name_out(self, i):
        return self.fun.name_out(i)

    def get_sparsity_in(self, i):
        return self.fun.sparsity_in(i)

    def get_sparsity_out(self, i):
        return self.fun.sparsity_out(i)

    def eval(self, arg):
        return list(self.ext.call(arg))

    def has_jac_sparsity(self, oind, iind):
        return True

    def get_jac_sparsity(self, oind, iind, symmetric):
        if oind == 0 and iind == self.k:
            return self.jac.sparsity_out(0)
        return self.fun.jac_sparsity(oind, iind)

    def has_forward(self, nfwd):
        return True

    def get_forward(self, nfwd, name, inames, onames, opts):
        fwd = _ODEForward(self, nfwd, name, inames, onames)
        self._keep.append(fwd)
        return fwd


class _ODEForward(ca.Callback):
    """Forward derivatives of :class:`_ODEFunction`: ``J_wrt seed_wrt`` by the compiled
    Jacobian, plus, only where the other seeds are non-zero, the exact forward
    derivative of the source Function in the CasADi VM (correct, never zero)."""

    def __init__(self, ode, nfwd, name, inames, onames):
        ca.Callback.__init__(self)
        self.ode, self.nfwd = ode, nfwd
        self.inames, self.onames = list(inames), list(onames)
        self.vm = ode.fun.forward(nfwd)
        self.calls = 0  # evaluations
        self.vm_calls = 0  # evaluations that needed the VM (seeds outside ``wrt``)
        self.construct(name, {"enable_fd": False})

    def get_n_in(self):
        return len(self.inames)

    def get_n_out(self):
        return len(self.onames)

    def get_name_in(self, i):
        return self.inames[i]

    def get_name_out(self, i):
        return self.onames[i]

    def get_sparsity_in(self, i):
        return self.vm.sparsity_in(i)

    def get_sparsity_out(self, i):
        return self.vm.sparsity_out(i)

    def eval(self, arg):
        f = self.ode.fun
        self.calls += 1
        nin, nout = f.n_in(), f.n_out()
        nominal, seeds = arg[:nin], arg[nin + nout :]
        k = self.ode.k
        J = self.ode.jac(*nominal)
        res = [ca.mtimes(J, ca.DM(seeds[k]))]  # column vectors: (r x n) (n x nfwd) + [ca.DM.zeros(f.sparsity_out(i).size1(), f.size2_out(i) * self.nfwd) for i in range(1, nout)]
        others = [i for i in range(nin) if i != k and not seeds[i].is_zero()]  # is_zero: no false "zero"
        if others or nout > 1:
            self.vm_calls += 1
            vm_seeds = [ca.DM(seeds[i]) if i in others else ca.DM.zeros(self.vm.sparsity_in(nin + nout + i).shape)
                        for i in range(nin)]
            extra = self.vm.call(list(nominal) + list(arg[nin : nin + nout]) + vm_seeds)
            res[0] = res[0] + ca.DM(extra[0])
            for i in range(1, nout):  # outputs other than the first: exact, from the VM
                full = self.vm.call(list(nominal) + list(arg[nin : nin + nout]) + [ca.DM(s) for s in seeds])
                res[i] = ca.DM(full[i])
        return res


def ode_pair(rhs_fun, jac_fun, *, wrt="x", rhs_opt="-O2", jac_opt=None, **compile_kw):
    """Like :func:`ode_function` from two Functions compiled separately: ``rhs_fun`` (small,
    at ``rhs_opt``) and its Jacobian ``jac_fun`` w.r.t. ``wrt`` (large; ``jac_opt`` default:
    ``-O1`` up to :data:`JAC_O1_MAX_OPS` operations, ``-O0`` above, where gcc's time grows
    fastest and CVODES calls the Jacobian rarely)."""
    level = jac_opt or ("-O1" if jac_fun.n_instructions() <= JAC_O1_MAX_OPS else "-O0")
    ext = compiled(rhs_fun, opt=rhs_opt, jacobian=False, **compile_kw)
    jac = compiled(jac_fun, opt=level, jacobian=False, **compile_kw)
    return _ODEFunction(rhs_fun, ext, jac, wrt, {})


#: Above this many operations a closed-loop Jacobian is compiled at -O0 (see :func:`ode_pair`).
JAC_O1_MAX_OPS = 10_000


def ode_function(rhs_fun, wrt="x", **compile_kw):
    """An ODE right-hand side for ``casadi.integrator`` evaluated by compiled C, whose
    Jacobian w.r.t. ``wrt`` (the state) is the compiled sparse ``d f / d x`` only.

    CVODES needs ``d xdot / d x`` for its Newton iterations; :func:`compiled` without
    ``jac_wrt`` also generates the ``t`` and ``p`` columns (for a closed loop, 225k
    operations against 74k for ``x``). This Function's forward derivatives are
    ``J_x seed_x`` (compiled), and for seeds in other inputs (e.g. parameter
    sensitivities) the exact forward derivative of ``rhs_fun`` in the CasADi VM: slower,
    but never zero.

    .. math:: \\dot x = f(t, x, p),\\qquad J_x = \\frac{\\partial f}{\\partial x}

    Usage: ``F = ode_function(loop.rhs)``;
    ``casadi.integrator("sim", "cvodes", {"t": t, "x": x, "p": p, "ode": F(t, x, p)}, ...)``.

    Parameters
    ----------
    rhs_fun : casadi.Function
        ``(t, x, p) -> xdot`` (any inputs; one of them named ``wrt``).
    wrt : str
        The input the Jacobian is compiled for.
    **compile_kw
        ``cache_dir``, ``opt``, ``progress`` of :func:`compiled`.

    Returns
    -------
    casadi.Function
        Same name, inputs and outputs as ``rhs_fun`` (a ``casadi.Callback``; keep a
        reference while it is in use).
    """
    if not isinstance(rhs_fun, ca.Function):
        raise WorkbenchError(f"ode_function() needs a casadi.Function, got {type(rhs_fun).__name__}")
    names = rhs_fun.name_in()
    if wrt not in names:
        raise WorkbenchError(f"{rhs_fun.name()} has no input {wrt!r}; inputs: {', '.join(names)}")
    if rhs_fun.size2_in(names.index(wrt)) != 1 or rhs_fun.size2_out(0) != 1:
        raise WorkbenchError(
            f"ode_function: input {wrt!r} and output {rhs_fun.name_out(0)!r} of {rhs_fun.name()} must be column "
            f"vectors, got {rhs_fun.size_in(names.index(wrt))} and {rhs_fun.size_out(0)}"
        )
    ext, jac = compiled(rhs_fun, jac_wrt=wrt, **compile_kw)
    return _ODEFunction(rhs_fun, ext, jac, wrt, {})
