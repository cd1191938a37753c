"""A design: a robot with its controller, observer, reference, disturbance and uncertainty.

:class:`Design` is what :func:`workbench.simulate`, ``workbench codegen --design`` and
``workbench report --design`` take. A *design file* is a Python module with a function
``design()`` returning a :class:`Design` (and optionally ``claims()``). A scenario TOML file
(:mod:`workbench.loop.scenarios`) is read into the same :class:`Design` by
:func:`design_from_scenario`.
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..components import KINDS, ROLES, Controller, Disturbance, Observer, Reference, by_kind
from ..components.base import Component
from ..errors import WorkbenchError

__all__ = ["Design", "load_design", "design_from_scenario", "component_from_table", "COMPONENT_ROLES", "CLOSED_LOOP_FIELDS"]

COMPONENT_ROLES = ROLES  # the roles of a design (workbench.components.ROLES)
DEFAULT_SOLVER = {"abstol": 1e-9, "reltol": 1e-7, "max_num_steps": 500000}
#: The fields of a :class:`Design` its closed loop is built from (:meth:`Design.closed_loop`).
CLOSED_LOOP_FIELDS = ("robot", "controller", "observer", "reference", "disturbance", "saturation", "uncertainty", "payload",
                      "plant_robot")


@dataclass
class Design:
    """A closed-loop design (see the module docstring).

    Parameters
    ----------
    robot : workbench.Robot or str
        The nominal robot (a name or URDF path is loaded with :func:`workbench.load_robot`).
    controller : workbench.Controller
    observer : workbench.Observer, optional
        Without one the controller is fed by the true state.
    reference : workbench.Reference, optional
        Default: :func:`workbench.references.sinusoid`.
    disturbance : workbench.Disturbance, optional
    uncertainty : float or array_like, optional
        Relative error of the true plant's bodies (``plant.theta``, one per body; a scalar
        broadcasts). Default 0: the plant is the nominal robot.
    horizon : float
        Simulated time (s).
    q0, qd0 : array_like, optional
        Initial plant state (default: the reference at t = 0, at rest).
    saturation : float or array_like, optional
        ``|tau_i| <= u_max_i`` (``<= 0``: no limit on that joint).
    payload : float, optional
        A point mass (kg) at the tip of the true plant (``plant.payload``).
    initial : dict, optional
        Initial values of component states (``{"ahat": 0.02}``) or observer offsets
        (``{"qhat_offset": [...]}``).
    params : dict, optional
        ``{block: {name: value}}`` over the components' defaults.
    grid_step : float, optional
        Output grid (default ``horizon / 2000``).
    solver : dict, optional
        CVODES ``abstol``, ``reltol``, ``max_num_steps``.
    sampling, sensor, actuator : dict, optional
        Sampled-data settings (:mod:`workbench.sim.sampled`): with any of them, ``wb.simulate``
        runs the controller at a fixed rate on the continuous plant.
    plant : {None, "model", "mujoco"}, optional
        The plant of a sampled-data run: the workbench's own model (default) or MuJoCo's
        physics (:mod:`workbench.sim.mujoco_plant`), with the options ``mujoco`` (a dict).
    mujoco : dict, optional
    limits : dict, optional
        The safety layer of the design's ``controller_step`` (:mod:`workbench.codegen.limits`:
        ``torque``, ``torque_rate``, ``ramp``, ``nan_guard``, ``gravity``, ``target``): used by
        :meth:`discretize`, ``workbench codegen`` and sampled-data runs unless they are given
        their own. A scenario's ``[limits]`` table.
    plant_robot : workbench.Robot, str or path, optional
        The true plant's robot, if not ``robot``: another robot of the same kinematic tree (same
        joint names, types and order), with its own inertias and drive terms
        (:func:`workbench.model.trees.plant_robot_of`), on either plant. ``robot`` stays the
        model the controller and observer know.
    name, title : str
    """

    robot: object
    controller: Controller
    observer: Observer | None = None
    reference: Reference | None = None
    disturbance: Disturbance | None = None
    uncertainty: object = None
    horizon: float = 10.0
    q0: object = None
    qd0: object = None
    saturation: object = None
    payload: object = None
    initial: dict = field(default_factory=dict)
    params: dict = field(default_factory=dict)
    grid_step: float | None = None
    solver: dict = field(default_factory=dict)
    name: str = "design"
    title: str = ""
    source: str | None = None
    sampling: dict | None = None
    sensor: dict | None = None
    actuator: dict | None = None
    plant: str | None = None
    mujoco: dict | None = None
    limits: dict | None = None
    plant_robot: object = None

    def __post_init__(self):
        from ..model.robots import Robot, load_robot
        from ..model.trees import plant_robot_of

        if not isinstance(self.robot, Robot):
            self.robot = load_robot(self.robot)
        if self.plant_robot is not None:
            self.plant_robot = plant_robot_of(self.robot, self.plant_robot, f"design {self.name}: plant robot")
        for role, cls in COMPONENT_ROLES.items():
            v = getattr(self, role)
            if v is None and role != "controller":
                continue
            if not isinstance(v, cls):
                raise WorkbenchError(f"design {self.name}: {role} must be a workbench.{cls.__name__}, got {type(v).__name__}")
        h = _positive(self.horizon, f"design {self.name}: horizon")
        self.horizon = h
        if self.grid_step is not None:
            dt = _positive(self.grid_step, f"design {self.name}: grid_step")
            if dt > h:
                raise WorkbenchError(f"design {self.name}: grid_step must be <= horizon, got {dt}")
            if h / dt > 2_000_000:
                raise WorkbenchError(f"design {self.name}: output grid of {h / dt:.0f} points is too dense")
        bad = set(self.solver) - set(DEFAULT_SOLVER)
        if bad:
            raise WorkbenchError(f"design {self.name}: unknown solver key(s) {', '.join(sorted(bad))}")
        if self.sampling is not None or self.sensor is not None or self.actuator is not None:
            from ..sim.sampled_settings import table_errors

            errors = table_errors({"sampling": self.sampling, "sensor": self.sensor, "actuator": self.actuator}, self.robot.nv)
            if errors:
                raise WorkbenchError(f"design {self.name}: " + "; ".join(errors))
        if self.limits is not None:
            from ..codegen.limits import resolve_limits

            resolve_limits(self.limits, self.robot.nv, where=f"design {self.name}: ")  # one line on bad limits
        if self.plant is not None or self.mujoco is not None:
            from ..sim.mujoco_settings import plant_kind

            plant_kind(self, {})  # one line on a wrong kind or option
        self._cl = None
        self._cache = {}

    # ------------------------------------------------------------------
    @property
    def n(self):
        return self.robot.nv

    def closed_loop(self):
        """The :class:`workbench.loop.closed_loop.ClosedLoop` of this design (built once)."""
        if self._cl is None:
            from .closed_loop import build_closed_loop

            self._cl = build_closed_loop(
                self.robot, self.controller, observer=self.observer, reference=self.reference,
                disturbance=self.disturbance, saturation=self.saturation is not None, uncertainty=self.uncertainty,
                payload=self.payload is not None, plant_robot=self.plant_robot,
            )
        return self._cl

    def cached(self, key, build):
        """The value cached under ``key`` on this design, built by ``build()`` on first use.

        For what depends on the design's fields beyond its closed loop (what depends on the
        closed loop alone is cached on it: :meth:`workbench.loop.closed_loop.ClosedLoop.cached`).

        Parameters
        ----------
        key : hashable
            The cache entry; a module names its own keys (e.g. ``"rates_linearizer"``).
        build : callable
            Called without arguments when ``key`` is not cached yet; its result is cached.

        Returns
        -------
        object
            The cached value (the same object on every call until :meth:`clear_cache`).
        """
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]

    def clear_cache(self, *keys):
        """Forget what was built from this design.

        Parameters
        ----------
        *keys : hashable
            Drop only these values of :meth:`cached` (keys not cached are ignored). Without
            keys: every cached value and the closed loop, rebuilt by the next
            :meth:`closed_loop` (e.g. after a component was replaced in place).
        """
        if not keys:
            self._cl = None
            self._cache.clear()
        for k in keys:
            self._cache.pop(k, None)

    def parameter_values(self, overrides=None):
        """The design's parameter vector ``p`` (defaults, then ``params``, then ``overrides``)."""
        cl = self.closed_loop()
        base = {}
        if self.saturation is not None:
            base["saturation"] = {"u_max": self.saturation}
        if self.payload is not None:
            base["plant"] = {"payload": self.payload}
        p = cl.pack_params(base, where=f"design {self.name}")
        p = cl.pack_params(self.params, base=p, where=f"design {self.name}")
        return cl.pack_params(overrides or {}, base=p, where=f"design {self.name}")

    def initial_state(self, q0=None, qd0=None, initial=None, p=None):
        """The initial state vector (defaults: the reference at t = 0, at rest)."""
        cl = self.closed_loop()
        if q0 is None:
            q0 = self.q0
        if qd0 is None:
            qd0 = self.qd0
        if q0 is None or qd0 is None:
            qr0 = cl.outputs(0.0, np.zeros(cl.nx), self.parameter_values() if p is None else p)
            names = cl.outputs.name_out()
            if q0 is None:
                q0 = np.asarray(qr0[names.index("qr")]).ravel()
            if qd0 is None:
                qd0 = np.zeros(cl.n)
        states = dict(self.initial)
        states.update(initial or {})
        return cl.initial_state(q0, qd0, states, where=f"design {self.name}: initial")

    def with_changes(self, *, keep_closed_loop=False, **kw):
        """A copy with some fields replaced.

        Parameters
        ----------
        keep_closed_loop : bool
            Hand this design's closed loop (built now if it was not), with what is cached on
            it, to the copy instead of building another. Only for changes of fields the closed
            loop is not built from (``horizon``, ``grid_step``, ``q0``, ``params``, ``solver``,
            ...); a change of one of
            :data:`workbench.loop.designs.CLOSED_LOOP_FIELDS` is refused.
        **kw
            The fields to replace.

        Returns
        -------
        Design
            The copy (its own :meth:`cached` values start empty).
        """
        import dataclasses

        if keep_closed_loop:
            bad = sorted(set(kw) & set(CLOSED_LOOP_FIELDS))
            if bad:
                raise WorkbenchError(f"design {self.name}: with_changes(keep_closed_loop=True) cannot change "
                                     f"{', '.join(bad)} (the closed loop is built from them)")
        out = dataclasses.replace(self, **kw)
        if keep_closed_loop:
            out._cl = self.closed_loop()
        return out

    def discretize(self, method=None, *, substeps=1, limits=None, target=None):
        """The controller and observer as a fixed-rate ``controller_step``
        (:func:`workbench.codegen.discrete.discretize`; a :class:`workbench.DiscreteController`);
        ``method=None`` is :data:`workbench.codegen.discrete.DEFAULT_METHOD` (``"euler"``).
        ``limits=None`` (and no ``target``) takes the design's own :attr:`limits`; ``limits={}``
        asks for none (:mod:`workbench.codegen.limits`)."""
        from ..codegen.discrete import DEFAULT_METHOD, discretize

        if limits is None and target is None:
            limits = self.limits
        return discretize(self, DEFAULT_METHOD if method is None else method, substeps=substeps, limits=limits,
                          target=target)

    def rate_limits(self, rate=None, *, samples=None, substeps=1, delay=0, limits=None, over=None, draws=None, seed=0,
                    distribution="normal"):
        """The largest stable period per step method, of the observer and of the sampled-data
        loop (and the noise gain at ``rate``): :func:`workbench.analysis.rates.rate_limits`
        (``limits=None``: the design's own :attr:`limits`; ``samples``: reference samples over
        the horizon).

        ``over=region`` (an identification's region of this robot): the worst case over ``draws``
        robots drawn from it with ``seed`` and ``distribution``, the worst draw reported beside the
        design as given (:func:`workbench.analysis.rates_region.region_rate_limits`)."""
        lim = self.limits if limits is None else limits
        if over is not None:
            from ..analysis.rates_region import region_rate_limits

            return region_rate_limits(self, over, rate, draws=draws, seed=seed, distribution=distribution,
                                      samples=samples, substeps=substeps, delay=delay, limits=lim)
        if draws is not None:
            raise WorkbenchError("draws= is the number of robots drawn from a region: give over=region too")
        from ..analysis.rates import rate_limits

        return rate_limits(self, rate, samples=samples, substeps=substeps, delay=delay, limits=lim)

    def linearize(self, t=0.0, x=None):
        """The closed loop linearized about the reference at ``t`` (or about ``x``) as a
        ``control.StateSpace``: :func:`workbench.analysis.rates.linearize`."""
        from ..analysis.rates import linearize

        return linearize(self, t, x)

    def _repr_html_(self):
        from ..report.display import design_html

        return design_html(self)

    def solver_options(self):
        s = dict(DEFAULT_SOLVER)
        s.update(self.solver)
        return s

    def grid(self):
        dt = self.grid_step if self.grid_step is not None else self.horizon / 2000
        return np.linspace(0.0, self.horizon, int(round(self.horizon / dt)) + 1)


def _positive(v, what):
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) or not np.isfinite(v):
        raise WorkbenchError(f"{what} must be a finite number, got {v!r}")
    if v <= 0:
        raise WorkbenchError(f"{what} must be > 0, got {v}")
    return float(v)


# ---------------------------------------------------------------------------
def load_design(path):
    """The :class:`Design` of a design file (a module with ``design()``)."""
    from ..io.files import load_module

    mod = load_module(path, what="design file")
    if not hasattr(mod, "design") or not callable(mod.design):
        raise WorkbenchError(f"design file {Path(path).name} has no function design()")
    try:
        d = mod.design()
    except WorkbenchError:
        raise
    except Exception as exc:
        msg = (str(exc).strip().splitlines() or [""])[-1][:200]
        raise WorkbenchError(f"design() of {Path(path).name} failed: {type(exc).__name__}: {msg}") from None
    if not isinstance(d, Design):
        raise WorkbenchError(f"design() of {Path(path).name} must return a workbench.Design, got {type(d).__name__}")
    if d.name == "design":
        d.name = Path(path).stem
    d.source = str(path)
    return d


def component_from_table(role, table, *, base=None, where=""):
    """A component and its parameter values from a scenario table.

    ``kind = "name"`` selects a standard component (:data:`workbench.components.KINDS`);
    ``function = "file.py:name"`` (relative to ``base``) a component object, a factory
    returning one, or a plain law (then the table's other entries are its parameters).
    Returns ``(component, {name: value})``.
    """
    from ..io.files import load_object

    cls = COMPONENT_ROLES[role]
    table = dict(table)
    kind, fun = table.pop("kind", None), table.pop("function", None)
    if kind is not None and fun is not None:
        raise WorkbenchError(f"{where}[{role}]: give kind or function, not both")
    if kind is None and fun is None:
        raise WorkbenchError(f"{where}[{role}]: missing kind = \"...\" (known: {', '.join(sorted(KINDS[role]))}) or function = \"file.py:name\"")
    if kind is not None:
        if not isinstance(kind, str):
            raise WorkbenchError(f"{where}[{role}]: kind must be a string")
        if kind not in KINDS[role]:
            by_kind(role, kind)  # the one-line error listing the known kinds
        return _call_factory(KINDS[role][kind], table, base, f"{where}[{role}] kind {kind!r}")
    obj = load_object(fun, base=base, what=role)
    if isinstance(obj, Component):
        comp = obj
    elif callable(obj):
        try:
            sig = inspect.signature(obj)
            required = [p for p in sig.parameters.values() if p.default is p.empty and p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD)]
        except (TypeError, ValueError):
            required = []
        if not required:
            comp, table = _call_factory(obj, table, base, f"{where}[{role}] {fun.rpartition(':')[2]}")
        else:  # a plain law: the table's entries are its parameters
            name = fun.rpartition(":")[2]
            comp = cls(name, obj, params={k: v for k, v in table.items()})
    else:
        raise WorkbenchError(f"{where}[{role}]: {fun} is not a component or function")
    if not isinstance(comp, cls):
        raise WorkbenchError(f"{where}[{role}]: {fun} gives a {type(comp).__name__}, not a workbench.{cls.__name__}")
    return comp, table


PATH_ARGS = ("path", "file")


def _call_factory(factory, table, base, what):
    """Call a component factory with the table entries that are its arguments (and not
    parameters of the component it returns); return ``(component, remaining values)``.
    String arguments named ``path``/``file`` are relative to the scenario file."""
    try:
        names = set(inspect.signature(factory).parameters)
    except (TypeError, ValueError):
        names = set()
    probe = None
    try:
        probe = factory()
    except TypeError:
        probe = None  # a factory with required arguments (spline, csv): they must come from the table
    except WorkbenchError:
        probe = None
    params = set(probe.params) if isinstance(probe, Component) else set()
    kwargs = {k: table[k] for k in list(table) if k in names and k not in params}
    rest = {k: v for k, v in table.items() if k not in kwargs}
    for k in PATH_ARGS:
        if isinstance(kwargs.get(k), str) and base is not None and not Path(kwargs[k]).is_absolute():
            kwargs[k] = str(Path(base) / kwargs[k])
    if not kwargs and isinstance(probe, Component):
        return probe, rest
    try:
        comp = factory(**kwargs)
    except WorkbenchError as exc:
        raise WorkbenchError(f"{what}: {exc}") from None
    except Exception as exc:
        raise WorkbenchError(f"{what}: {type(exc).__name__}: {exc}") from None
    return comp, rest


def design_from_scenario(sc):
    """A :class:`Design` from a loaded, validated scenario dict (:mod:`workbench.loop.scenarios`)."""
    from ..model.robots import load_robot

    name = sc.get("name", "scenario")
    where = f"scenario {name}: "
    base = Path(sc["path"]).parent if sc.get("path") else None
    errors = []
    comps, values = {}, {}
    for role in COMPONENT_ROLES:
        tab = sc.get(role)
        if tab is None:
            continue
        try:
            comp, vals = component_from_table(role, tab, base=base, where=where)
            comps[role], values[role] = comp, vals
        except WorkbenchError as exc:
            errors.append(str(exc).replace(where, ""))
    if "controller" not in comps and not any("[controller]" in e for e in errors):
        errors.append("missing [controller] table")
    plant = dict(sc.get("plant", {}))
    try:
        robot = _scenario_robot(sc)
        robot = apply_nominal(robot, sc.get("nominal", {}))
        plant_robot = _scenario_plant_robot(robot, plant.pop("robot", None), plant.pop("drive", None))
    except WorkbenchError as exc:
        errors.append(str(exc))
        robot = plant_robot = None
    if errors:
        raise WorkbenchError(where + "; ".join(errors))
    kind = plant.pop("kind", None)
    sat = sc.get("saturation", {})
    ini = dict(sc.get("initial", {}))
    q0, qd0 = ini.pop("q", None), ini.pop("qd", None)
    d = Design(
        robot, comps["controller"], observer=comps.get("observer"), reference=comps.get("reference"),
        disturbance=comps.get("disturbance"), uncertainty=None, horizon=sc["horizon"], q0=None, qd0=None,
        saturation=sat.get("u_max") if sat else None, payload=plant.get("payload"), initial={},
        params={}, grid_step=sc.get("grid_step"), solver=dict(sc.get("solver", {})), name=name,
        title=sc.get("title", ""), source=sc.get("path"),
        sampling=sc.get("sampling"), sensor=sc.get("sensor"), actuator=sc.get("actuator"),
        plant=kind, mujoco=sc.get("mujoco"), limits=sc.get("limits"), plant_robot=plant_robot,
    )
    # every wrong key, size and value of the file in one message
    cl = d.closed_loop()
    params = {role: vals for role, vals in values.items() if vals}
    pl = {k: v for k, v in plant.items() if k != "payload"}
    if pl:
        params["plant"] = pl
    try:
        p = d.parameter_values(params)
    except WorkbenchError as exc:
        errors.append(str(exc).replace(f"design {name}: ", ""))
        p = None
    d.params = params
    try:
        d.q0 = _vec(q0, "initial q") if q0 is not None else None
        d.qd0 = _vec(qd0, "initial qd") if qd0 is not None else None
        d.initial = ini
        d.initial_state(p=p if p is not None else cl.p0)
    except WorkbenchError as exc:
        errors.append(str(exc).replace(f"design {name}: ", ""))
    if errors:
        raise WorkbenchError(where + "; ".join(errors))
    return d


def _scenario_robot(sc):
    """The design's robot of a scenario: ``robot = "name or URDF"`` with an optional ``[drive]``
    table, or a ``[robot]`` table (``name`` or ``urdf``) with ``[robot.drive]``."""
    from ..model.robots import load_robot

    spec, drive = sc["robot"], sc.get("drive")
    if isinstance(spec, dict):
        bad = sorted(set(spec) - {"name", "urdf", "drive"})
        if bad or ("name" in spec) == ("urdf" in spec):
            raise WorkbenchError(f"[robot] takes 'name' or 'urdf' (one of them) and a [robot.drive] table"
                                 + (f"; unknown key(s) {', '.join(bad)}" if bad else ""))
        if drive is not None and "drive" in spec:
            raise WorkbenchError("give the drive terms once: [drive] or [robot.drive]")
        drive = spec.get("drive", drive)
        spec = spec.get("name", spec.get("urdf"))
    return load_robot(spec, drive=drive)


def _scenario_plant_robot(robot, source, drive):
    """``[plant] robot`` (another robot of the same tree) and ``[plant] drive`` (its drive terms,
    over that robot's), or None when neither is given."""
    from ..model.trees import plant_robot_of

    if source is None and drive is None:
        return None
    probot = plant_robot_of(robot, source, "[plant] robot") if source is not None else robot
    if drive is not None:
        probot = probot.with_drive(drive, name=probot.name)
    return probot


def _vec(v, what):
    from .parameters import numeric_value

    a = numeric_value(v)
    if a is None:
        raise WorkbenchError(f"{what} must be numeric, got {v!r}")
    return float(v) if np.ndim(v) == 0 else a.ravel()  # a scalar stays a scalar: it broadcasts


def apply_nominal(robot, nominal):
    """The robot with nominal overrides: ``masses`` (one per body, kg; inertias scaled along)
    and ``payload`` (kg point mass at the tip frame, fixed to the last body)."""
    if not nominal:
        return robot
    import pinocchio as pin

    from ..model.robots import Robot

    bad = set(nominal) - {"masses", "payload"}
    if bad:
        raise WorkbenchError(f"unknown [nominal] key(s) {', '.join(sorted(bad))} (known: masses, payload)")
    model = robot.model.copy()
    nb = model.njoints - 1
    if "masses" in nominal:
        m = np.atleast_1d(np.asarray(nominal["masses"], dtype=float))
        if m.size == 1:
            m = np.full(nb, m[0])
        if m.size != nb:
            raise WorkbenchError(f"[nominal] masses must have {nb} entries (one per body), got {m.size}")
        if np.any(m <= 0):
            raise WorkbenchError(f"[nominal] masses must be > 0, got {m.tolist()}")
        for b in range(nb):
            I = model.inertias[b + 1]
            if I.mass <= 0:
                raise WorkbenchError(f"[nominal] body {b + 1} has no mass to scale")
            model.inertias[b + 1] = pin.Inertia(float(m[b]), I.lever, I.inertia * (m[b] / I.mass))
    if "payload" in nominal:
        mp = float(nominal["payload"])
        if mp < 0:
            raise WorkbenchError(f"[nominal] payload must be >= 0 kg, got {mp}")
        fr = model.frames[robot.tip_id]
        j = fr.parentJoint
        model.inertias[j] = model.inertias[j] + pin.Inertia(mp, np.asarray(fr.placement.translation), np.zeros((3, 3)))
    r = Robot(robot.name + "*", robot.urdf, model, robot.tip_id, note="nominal parameters overridden", drive=robot.drive)
    return r
