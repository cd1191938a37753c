"""Components of a closed loop: controller, observer, reference and disturbance.

A component declares once its named **parameters** (defaults, optional bounds) and its own
**states** (initial values), and gives its law either as a plain Python function of a
context ``c`` returning CasADi expressions, or as a ``casadi.Function`` whose inputs are
named after the context's fields. :func:`workbench.loop.closed_loop.build` composes any of them.

Laws, by role (``c`` is a :class:`Context`; every field is ``casadi.SX``)::

    Controller  law(c) -> tau            or (tau, state_dot)
                c: t, q, qd, qr, qrd, qrdd, e, ed, p, z, model, robot
    Observer    law(c) -> state_dot      c: t, y, yd (measured velocity, if measured), tau, p, z, model
                estimate(c) -> (qhat, qdhat)   (default: the states declared "q" and "qd")
    Reference   law(c) -> qr             or (qr, qrd, qrdd); c: t, p, n (qr in joint coordinates;
                                          missing derivatives are taken symbolically in t)
    Disturbance law(c) -> F              c: t, q, qd, p; F is a tip force (3), a tip wrench (6,
                                          linear rows first, world axes) or joint torques (target="joint")

``e = difference(q, qr)`` is the configuration error on the manifold (``qr - q`` for
revolute and prismatic joints), ``ed = qrd - qd``. ``state_dot`` is a vector (states
stacked in declaration order) or a dict by state name. ``c.record(name, expr)`` adds a
named output signal to the simulation results.

Parameter defaults are numbers, lists or callables ``f(robot)``; a default's size is the
parameter's size, a scalar default of a parameter declared with ``size="n"`` broadcasts to
the number of joints. State defaults are the same, or ``"q"`` / ``"qd"`` for an observer
state that starts at the plant's initial position / velocity.
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = [
    "Param",
    "Component",
    "Controller",
    "Observer",
    "Reference",
    "Disturbance",
    "Context",
    "ResolvedComponent",
]

ROLES = ("controller", "observer", "reference", "disturbance")


@dataclass
class Param:
    """A named parameter: default value, optional bounds and size.

    Parameters
    ----------
    default : float, array_like or callable
        The default value; a callable is called with the robot.
    lo, hi : float, optional
        Bounds checked on every value given (``lo <= value <= hi``).
    size : int or "n" or "nq", optional
        Size when the default is a scalar to broadcast (``"n"``: number of joints ``nv``).
    doc : str
    """

    default: object = 0.0
    lo: float | None = None
    hi: float | None = None
    size: object = None
    doc: str = ""
    strict: bool = False  # lo < value (not <=)


def _as_param(v):
    return v if isinstance(v, Param) else Param(default=v)


def _size_of(spec, robot):
    if spec is None:
        return None
    if spec == "n":
        return robot.nv
    if spec == "nq":
        return robot.nq
    return int(spec)


def _value(default, robot, size=None, what="value"):
    v = default(robot) if callable(default) else default
    if isinstance(v, str):
        raise WorkbenchError(f"{what} must be numeric, got {v!r}")
    try:
        a = np.atleast_1d(np.asarray(v, dtype=float)).ravel(order="F")
    except (TypeError, ValueError):
        raise WorkbenchError(f"{what} must be numeric, got {v!r}") from None
    if size is not None and a.size == 1 and size != 1:
        a = np.full(size, float(a[0]))
    return a


class Component:
    """Base of the four component roles (see the module docstring).

    Parameters
    ----------
    name : str
        Name of the component (used in generated code and reports).
    law : callable or casadi.Function
        ``law(c)``; a ``casadi.Function`` is called with the context fields named by its
        inputs (``p`` is the parameters stacked in declaration order, each flattened
        column-major; ``z`` the states stacked).
    params : dict, optional
        ``{name: default or Param}``, in declaration order.
    states : dict, optional
        ``{name: initial value}`` (number, list, callable ``f(robot)``, or for an observer
        ``"q"``/``"qd"``).
    bounds : dict, optional
        ``{name: (lo, hi)}`` bounds of parameters (``None`` for an open side).
    breaks : sequence of str, optional
        Names of scalar parameters that are times of a discontinuity (the simulation
        starts a new integrator segment there).
    doc : str, optional
        One-line description (defaults to the law's docstring's first line).
    truth : callable, optional
        ``truth(robot, plant) -> {state name: true value}`` for states that estimate a plant
        quantity (``plant`` is the resolved ``plant`` parameter block); shown beside the
        estimate in figures and summaries.
    """

    role = None

    def __init__(self, name, law, params=None, states=None, *, bounds=None, breaks=(), doc=None, truth=None):
        if not isinstance(name, str) or not name.isidentifier():
            raise WorkbenchError(f"{self.role} name must be an identifier, got {name!r}")
        if not (callable(law) or isinstance(law, ca.Function)):
            raise WorkbenchError(f"{self.role} {name!r}: law must be a function of the context or a casadi.Function")
        self.name = name
        self.law = law
        self.params = {k: _as_param(v) for k, v in dict(params or {}).items()}
        for k, (lo, hi) in dict(bounds or {}).items():
            if k not in self.params:
                raise WorkbenchError(f"{self.role} {name!r}: bounds for unknown parameter {k!r}")
            self.params[k].lo, self.params[k].hi = lo, hi
        self.states = dict(states or {})
        self.truth = truth  # optional truth(robot, plant_values) -> {state: true value} (for plots)
        self.breaks = breaks if callable(breaks) else tuple(breaks)
        for b in () if callable(self.breaks) else self.breaks:
            if b not in self.params:
                raise WorkbenchError(f"{self.role} {name!r}: break {b!r} is not a parameter")
        if isinstance(law, ca.Function):
            self._check_function_inputs(law)
        self.doc = doc if doc is not None else ((inspect.getdoc(law) or "").strip().splitlines() or [""])[0]

    # ------------------------------------------------------------------
    FIELDS = ()

    def _check_function_inputs(self, f):
        allowed = set(self.FIELDS) | {"p", "z"} | set(self.params)
        bad = [n for n in f.name_in() if n not in allowed]
        if bad:
            raise WorkbenchError(
                f"{self.role} {self.name!r}: casadi.Function input(s) {', '.join(bad)} are not context fields; "
                f"known: {', '.join(sorted(allowed))}"
            )

    def __repr__(self):
        return f"{type(self).__name__}({self.name!r}, params={list(self.params)}, states={list(self.states)})"

    def with_defaults(self, **defaults):
        """A copy with other parameter defaults (same law)."""
        import copy

        new = copy.copy(self)
        new.params = {k: Param(**vars(v)) for k, v in self.params.items()}
        for k, v in defaults.items():
            if k not in new.params:
                raise WorkbenchError(f"{self.role} {self.name!r} has no parameter {k!r}; known: {', '.join(self.params)}")
            new.params[k].default = v
        return new

    def resolve(self, robot):
        """Sizes and default values on ``robot``: a :class:`ResolvedComponent`."""
        pdef = {}
        for k, prm in self.params.items():
            pdef[k] = _value(prm.default, robot, _size_of(prm.size, robot), f"{self.role}.{k} default")
        sdef = {}
        for k, v in self.states.items():
            if isinstance(v, str):
                if v not in ("q", "qd"):
                    raise WorkbenchError(f"{self.role} {self.name!r}: state {k!r} default must be numeric, 'q' or 'qd'")
                sdef[k] = v
            else:
                sdef[k] = _value(v, robot, None, f"{self.role}.{k} initial value")
        return ResolvedComponent(self, robot, pdef, sdef)

    def check_value(self, key, value):
        """Check ``value`` (array) against the bounds of parameter ``key``; return an error string or None."""
        prm = self.params[key]
        v = np.asarray(value, dtype=float)
        if not np.all(np.isfinite(v)):
            return f"{self.role}.{key} must be finite, got {_fmt(v)}"
        if prm.lo is not None:
            bad = v <= prm.lo if prm.strict else v < prm.lo
            if np.any(bad):
                return f"{self.role}.{key} must be {'>' if prm.strict else '>='} {prm.lo:g}, got {_fmt(v)}"
        if prm.hi is not None and np.any(v > prm.hi):
            return f"{self.role}.{key} must be <= {prm.hi:g}, got {_fmt(v)}"
        return None


def _fmt(v):
    v = np.atleast_1d(v)
    return f"{v[0]:g}" if v.size == 1 else "[" + ", ".join(f"{x:g}" for x in v) + "]"


class Controller(Component):
    """A controller: ``law(c) -> tau`` or ``(tau, state_dot)`` (module docstring).

    Examples
    --------
    >>> import workbench as wb
    >>> pd = wb.Controller("pd_gravity", lambda c: c.model.g(c.q) + c.p["Kp"] * c.e + c.p["Kd"] * c.ed,
    ...                    params={"Kp": wb.Param(30.0, lo=0, size="n"), "Kd": wb.Param(5.0, lo=0, size="n")})
    """

    role = "controller"
    FIELDS = ("t", "q", "qd", "qr", "qrd", "qrdd", "e", "ed")


class Observer(Component):
    """A state observer: ``law(c) -> state_dot`` and ``estimate(c) -> (qhat, qdhat)``.

    Parameters
    ----------
    measures : tuple of str
        What is measured: ``("q",)`` (position only, default) or ``("q", "qd")``; the context
        has ``y`` (and ``yd``).
    estimate : callable, optional
        ``estimate(c) -> (qhat, qdhat)``; default: the states declared ``"q"`` and ``"qd"``.
    """

    role = "observer"
    FIELDS = ("t", "y", "yd", "tau")

    def __init__(self, name, law, params=None, states=None, *, measures=("q",), estimate=None, **kw):
        super().__init__(name, law, params, states, **kw)
        measures = tuple(measures)
        if measures not in (("q",), ("q", "qd")):
            raise WorkbenchError(f"observer {name!r}: measures must be ('q',) or ('q', 'qd'), got {measures}")
        self.measures = measures
        if estimate is None:
            pos = [k for k, v in self.states.items() if isinstance(v, str) and v == "q"]
            vel = [k for k, v in self.states.items() if isinstance(v, str) and v == "qd"]
            if len(pos) != 1 or len(vel) != 1:
                raise WorkbenchError(
                    f"observer {name!r}: give estimate=, or declare one state 'q' and one 'qd' (e.g. states={{'x1hat': 'q', 'x2hat': 'qd'}})"
                )
            self._est = (pos[0], vel[0])
        else:
            self._est = None
        self.estimate = estimate

    def estimates(self, c):
        """``(qhat, qdhat)`` in the context ``c``."""
        if self.estimate is None:
            return c.z[self._est[0]], c.z[self._est[1]]
        out = self.estimate(c)
        if not (isinstance(out, (tuple, list)) and len(out) == 2):
            raise WorkbenchError(f"observer {self.name!r}: estimate(c) must return (qhat, qdhat)")
        return out


class Reference(Component):
    """A reference trajectory: ``law(c) -> qr`` or ``(qr, qrd, qrdd)`` in joint coordinates."""

    role = "reference"
    FIELDS = ("t",)


class Disturbance(Component):
    """An external disturbance: ``law(c) -> F``.

    Parameters
    ----------
    target : {"tip", "joint"}
        ``"tip"``: ``F`` is a force (3) or wrench (6, linear rows first) at the tip in world
        axes, applied through ``J(q)^T``; ``"joint"``: joint torques (nv).
    """

    role = "disturbance"
    FIELDS = ("t", "q", "qd")

    def __init__(self, name, law, params=None, states=None, *, target="tip", **kw):
        super().__init__(name, law, params, states, **kw)
        if target not in ("tip", "joint"):
            raise WorkbenchError(f"disturbance {name!r}: target must be 'tip' or 'joint', got {target!r}")
        self.target = target


@dataclass
class ResolvedComponent:
    """A component on a robot: parameter and state sizes and defaults."""

    component: Component
    robot: object
    param_defaults: dict
    state_defaults: dict

    @property
    def param_layout(self):
        return [(k, int(v.size)) for k, v in self.param_defaults.items()]

    def state_size(self, k):
        v = self.state_defaults[k]
        if isinstance(v, str):
            return self.robot.nq if v == "q" else self.robot.nv
        return int(v.size)

    @property
    def state_layout(self):
        return [(k, self.state_size(k)) for k in self.state_defaults]


class Context:
    """What a law sees (module docstring). Attributes are set by the closed-loop builder."""

    def __init__(self, **fields):
        self._records = {}
        self.__dict__.update(fields)

    def record(self, name, expr):
        """Add the named output signal ``name`` (a column vector) to the results."""
        if not isinstance(name, str) or not name.isidentifier():
            raise WorkbenchError(f"record(): signal name must be an identifier, got {name!r}")
        self._records[name] = expr if isinstance(expr, (ca.SX, ca.MX)) else ca.DM(expr)

    @property
    def records(self):
        """The signals added by :meth:`record`: ``{name: expression}``, in the order recorded (a copy)."""
        return dict(self._records)

    def __getattr__(self, name):  # only called for missing attributes
        if name.startswith("_"):
            raise AttributeError(name)
        raise WorkbenchError(f"the context has no field {name!r}; fields: {', '.join(k for k in self.__dict__ if not k.startswith('_'))}")


class ParamDict(dict):
    """``c.p``: parameter name -> SX; an unknown name is a one-line error naming the known ones."""

    def __init__(self, owner, *a, **kw):
        super().__init__(*a, **kw)
        self._owner = owner

    def __missing__(self, key):
        raise WorkbenchError(f"{self._owner} uses unknown parameter {key!r}; declared: {', '.join(self) or '(none)'}")
