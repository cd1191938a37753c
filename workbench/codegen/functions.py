"""The Functions of the C bundle: the symbolic model's and a design's, with their layouts.

:data:`MODEL_FUNCTIONS` names the model Functions (``mass_matrix``, ``forward_dynamics``, ...);
:func:`bundle_functions` collects them (and a design's ``controller``, ``observer``,
``closed_loop_rhs``, ``closed_loop_jac``, :func:`design_functions`), and
:func:`parameter_layouts` / :func:`state_layouts` / :func:`describe_function` give what
``functions.json`` says about them.
"""
from __future__ import annotations

import os

import casadi as ca

from ..errors import WorkbenchError

__all__ = [
    "MODEL_FUNCTIONS",
    "FRICTION_FUNCTIONS",
    "INLINE_MAX_OPS",
    "renamed",
    "as_robot",
    "model_functions",
    "design_functions",
    "bundle_functions",
    "parameter_layouts",
    "state_layouts",
    "describe_function",
]

#: Bundle Function name -> attribute of :class:`~workbench.model.symbolic.SymbolicModel`.
MODEL_FUNCTIONS = {
    "mass_matrix": "M",
    "nonlinear_effects": "h",
    "gravity": "g",
    "coriolis_matrix": "C_analytic",  # the same C, O(n^2): half the analytic d tau / d v
    "jacobian": "J",
    "forward_dynamics": "aba",
    "inverse_mass_matrix": "Minv",
    "rnea_derivatives": "rnea_derivatives",
    "aba_derivatives": "aba_derivatives",
}
#: Model Functions in the bundle only of a robot with friction (:mod:`workbench.model.drive`).
FRICTION_FUNCTIONS = {"friction": "friction"}


def renamed(fun, name):
    """``fun`` under a new name, with the same named inputs and outputs.

    SX Functions are rebuilt from their own symbols (so the generated code is flat);
    MX Functions are wrapped in a call node.
    """
    if fun.name() == name:
        return fun
    ins = fun.sx_in() if fun.is_a("SXFunction") else fun.mx_in()
    return ca.Function(name, ins, fun.call(ins), fun.name_in(), fun.name_out())


def as_robot(robot):
    """``robot`` itself, or the robot loaded from a name or URDF path (:func:`workbench.load_robot`)."""
    if isinstance(robot, (str, os.PathLike)):
        from ..model.robots import load_robot

        return load_robot(robot)
    return robot


#: Above this many SX operations, ``aba_derivatives`` in the bundle is an MX Function
#: calling the bundle's own ``forward_dynamics``, ``inverse_mass_matrix`` and
#: ``rnea_derivatives`` (generated once, called, not inlined): the fused SX graph is
#: faster at run time, but gcc's time grows faster than linearly with a function's size.
INLINE_MAX_OPS = 40000


def model_functions(robot, *, inline_max_ops=None):
    r"""``{bundle name: casadi.Function}`` of the symbolic model (see :data:`MODEL_FUNCTIONS`).

    ``aba_derivatives`` is the fused SX graph of
    :attr:`~workbench.model.symbolic.SymbolicModel.aba_derivatives` up to ``inline_max_ops``
    operations (default :data:`INLINE_MAX_OPS`), else the composition

    .. math::

        \ddot q = \mathrm{FD}(q, v, \tau),\; M^{-1} = \mathrm{Minv}(q),\;
        (\partial_q \tau, \partial_v \tau) = \mathrm{RNEA}'(q, v, \ddot q),\;
        \partial \ddot q = (-M^{-1} \partial_q \tau,\, -M^{-1} \partial_v \tau,\, M^{-1})

    calling the bundle's other Functions. A robot with friction (``robot.drive``) adds
    ``friction(v) -> tau_f`` (:data:`FRICTION_FUNCTIONS`); the armature is in ``mass_matrix``,
    ``forward_dynamics`` and the rest, as in the model.
    """
    sym = as_robot(robot).symbolic()
    table = {**MODEL_FUNCTIONS, **(FRICTION_FUNCTIONS if sym.drive.has_friction else {})}
    funs = {name: renamed(getattr(sym, attr), name) for name, attr in table.items()}
    limit = INLINE_MAX_OPS if inline_max_ops is None else inline_max_ops
    if funs["aba_derivatives"].n_instructions() > limit:
        fused = funs["aba_derivatives"]
        q, v, tau = (ca.MX.sym(n, fused.sparsity_in(i)) for i, n in enumerate(fused.name_in()))
        qdd = funs["forward_dynamics"](q, v, tau)
        Mi = funs["inverse_mass_matrix"](q)
        dq, dv, _ = funs["rnea_derivatives"](q, v, qdd)
        funs["aba_derivatives"] = ca.Function(
            "aba_derivatives", [q, v, tau], [-ca.mtimes(Mi, dq), -ca.mtimes(Mi, dv), Mi],
            fused.name_in(), fused.name_out(),
        )
    return funs


def design_functions(design):
    """``{name: casadi.Function}`` of a design: ``controller``, ``observer`` (if any),
    ``closed_loop_rhs`` and ``closed_loop_jac`` (see :mod:`workbench.loop.closed_loop`)."""
    cl = design.closed_loop()
    out = {"controller": renamed(cl.controller_fn, "controller")}
    if cl.observer_fn is not None:
        out["observer"] = renamed(cl.observer_fn, "observer")
    out["closed_loop_rhs"] = cl.rhs
    out["closed_loop_jac"] = cl.jac
    return out


def bundle_functions(robot, functions=None, design=None):
    """The Functions of the bundle, in order.

    Parameters
    ----------
    robot : workbench.Robot or str
    functions : None, or sequence of str / casadi.Function
        ``None``: every model Function (and the design's Functions). Otherwise names from
        :data:`MODEL_FUNCTIONS` / the design's Functions and/or extra ``casadi.Function``
        objects (kept under their own names).
    design : workbench.Design, optional

    Returns
    -------
    dict
        ``{name: casadi.Function}``.
    """
    robot = as_robot(robot)
    known = dict(model_functions(robot))
    if design is not None:
        known.update(design_functions(design))
    if functions is None:
        return known
    funs = {}
    for item in functions:
        if isinstance(item, ca.Function):
            funs[item.name()] = item
        elif item in known:
            funs[item] = known[item]
        else:
            raise WorkbenchError(f"unknown function {item!r}; known: {', '.join(known)}")
    if not funs:
        raise WorkbenchError("no functions to generate")
    return funs


def parameter_layouts(design, names):
    """Parameter-vector layouts ``{function: [[entry, size], ...]}`` of a design's Functions."""
    if design is None:
        return {}
    cl = design.closed_loop()
    out = {}
    for f, block in (("controller", "controller"), ("observer", "observer")):
        if f in names and block in cl.blocks:
            out[f] = [[n, int(s)] for n, s in cl.blocks[block]]
    for f in ("closed_loop_rhs", "closed_loop_jac"):
        if f in names:
            out[f] = [[n, int(s)] for n, s in cl.param_layout]
    return out


def state_layouts(design, names):
    """State-vector layouts ``{function: [[entry, size], ...]}`` of a design's Functions."""
    if design is None:
        return {}
    cl = design.closed_loop()
    out = {}
    for f, role in (("controller", "controller"), ("observer", "observer")):
        if f in names and role in cl.components:
            out[f] = [[n, int(s)] for n, s in cl.components[role].state_layout]
    for f in ("closed_loop_rhs", "closed_loop_jac"):
        if f in names:
            out[f] = [[n, int(s)] for n, s in cl.state_layout]
    return out


def describe_function(fun):
    """``{"name", "inputs", "outputs", "instructions", "class"}`` of ``fun`` (an entry of
    ``functions.json``'s ``"functions"``: each input and output with its shape and nonzeros)."""

    def io(n, names, sp):
        return [
            {"name": names[i], "shape": [int(sp(i).size1()), int(sp(i).size2())], "nnz": int(sp(i).nnz())}
            for i in range(n)
        ]

    return {
        "name": fun.name(),
        "inputs": io(fun.n_in(), fun.name_in(), fun.sparsity_in),
        "outputs": io(fun.n_out(), fun.name_out(), fun.sparsity_out),
        "instructions": int(fun.n_instructions()),
        "class": fun.class_name(),
    }
