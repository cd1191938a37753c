r"""A view of a parameterized symbolic model with its parameter inputs bound.

A component's law reads its model through ``c.model.M(c.q)``, ``c.model.h(c.q, c.qd)``,
... (the nominal :class:`~workbench.model.symbolic.SymbolicModel`, whose Functions have no
parameter inputs). :class:`BoundModel` gives the same calls on a *parameterized* model,
with the parameters bound to given SX expressions:

.. math:: \mathrm{view}.M(q) = \mathrm{sym}.M(q, \kappa),\quad
          \mathrm{view}.h(q, v) = \mathrm{sym}.h(q, v, \kappa),\ \dots

so that a design's own law can be evaluated on ``robot.symbolic("constants")`` with
``kappa`` a claim's domain variable (:meth:`workbench.loop.closed_loop.ClosedLoop.controller_on`).
"""
from __future__ import annotations

import casadi as ca

from ..errors import WorkbenchError
from .symbolic import DYNAMICS_FUNCTION_NAMES, FUNCTION_NAMES

__all__ = ["BoundModel", "bind"]


class BoundModel:
    """``view.F(*args) = model.F(*args, *values)`` for every Function ``F`` of ``model``.

    Parameters
    ----------
    model : workbench.model.symbolic.SymbolicModel
        A parameterized model (``robot.symbolic("constants")``, ``"inertial"``, ...).
    values : dict, optional
        ``{input name: SX}`` for each parameter input (``model.parameter_names``); a missing
        one gets a fresh SX symbol of its name and size.

    Attributes
    ----------
    bound_inputs : list of (str, casadi.SX)
        The parameter inputs and what they are bound to: a Function built from a law that
        used the view takes them as extra inputs (they must be purely symbolic).
    nq, nv, nbodies : int
        As the model's.
    """

    def __init__(self, model, values=None):
        values = dict(values or {})
        unknown = set(values) - set(model.parameter_names)
        if unknown:
            raise WorkbenchError(f"bind: the model has no parameter input {', '.join(sorted(unknown))}; "
                                 f"inputs: {', '.join(model.parameter_names) or '(none)'}")
        bound = []
        for name, size in zip(model.parameter_names, model.parameter_sizes):
            v = values.get(name)
            v = ca.SX.sym(name, size) if v is None else ca.SX(v)
            if v.numel() != size:
                raise WorkbenchError(f"bind: parameter input '{name}' must have {size} entries, got shape {v.shape}")
            bound.append((name, ca.vec(v)))
        self.model = model
        self.bound_inputs = bound
        self.nq, self.nv, self.nbodies = model.nq, model.nv, model.nbodies

    def __getattr__(self, name):  # only called for missing attributes
        if name.startswith("_"):
            raise AttributeError(name)
        if name in FUNCTION_NAMES or name in DYNAMICS_FUNCTION_NAMES:
            f = getattr(self.model, name)
            extra = [v for _, v in self.bound_inputs]

            def call(*args, **kwargs):
                if kwargs:  # by name, as a casadi.Function: a dict of outputs
                    return f(*args, **kwargs, **{nm: v for nm, v in self.bound_inputs})
                return f(*args, *extra)

            call.__name__ = name
            call.__doc__ = f"``{name}({', '.join(f.name_in()[: f.n_in() - len(extra)])})`` with the parameters bound."
            return call
        raise WorkbenchError(f"the bound model view has no {name!r}: it offers the Functions "
                             f"{', '.join(FUNCTION_NAMES + DYNAMICS_FUNCTION_NAMES)} (the nominal model's other "
                             "attributes, e.g. base parameters, are not those of the parameterized model)")


def bind(model, **values):
    """``BoundModel(model, values)``: e.g. ``bind(robot.symbolic("constants"), kappa=kappa)``."""
    return BoundModel(model, values)
