r"""One closed-loop builder for any controller, observer, reference and disturbance.

:func:`build_closed_loop` composes :mod:`workbench.components` into one ODE

.. math::

    \dot x = f(t, x, p),\qquad x = (q, \dot q, z_\mathrm{obs}, z_\mathrm{ctrl}, z_\mathrm{ref}, z_\mathrm{dist})

with, in this order::

    qr, qrd, qrdd = reference(t)                          (joint coordinates; qr mapped onto the manifold)
    y, yd         = q, qd                                 (measurement: yd only if the observer measures it)
    qc, qdc       = observer estimate (qhat, qdhat)       (or the true q, qd when there is no observer)
    tau_c, zc_dot = controller(t, qc, qdc, qr, qrd, qrdd) (model: the NOMINAL robot)
    tau           = sat(tau_c)                            (only with saturation: |tau_i| <= u_max_i, u_max_i > 0)
    F             = disturbance(t, q, qd)                 (tip force/wrench in world axes, or joint torques)
    qdd           = M_true(q)^{-1} [tau + J(q)^T F - h_true(q, qd)]
    zo_dot        = observer(t, y, yd, tau)
    q_dot         = T(q) qd                               (T = identity block except continuous joints)

**True plant** (block ``plant``): ``theta`` (one entry per body) scales every body's ten
inertial parameters, ``pi_b -> (1 + theta_b) pi_b``; ``payload`` (kg) adds a point mass at the
tip frame's origin, over the plant's robot (``plant_robot``: the nominal robot by default, or
another robot of the same kinematic tree, its own inertias and drive terms,
:func:`workbench.model.trees.plant_robot_of`); the plant subtracts its robot's friction from the
applied torque (:mod:`workbench.loop.plant`). The controller and observer use the nominal model
``robot.symbolic()``. With an identified region as ``uncertainty``, ``dpi`` (ten per body) is
added to the plant's parameters, and the drive terms the region identifies are parameters
``armature``, ``viscous``, ``coulomb``, ``offset`` (one per joint each; :mod:`workbench.loop.plant`).

Parameters ``p`` are one flat vector of blocks ``controller, observer, disturbance, reference,
plant, saturation`` (:attr:`ClosedLoop.param_layout`, names ``"block.name"``), each parameter
flattened column-major in the component's declaration order.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..components.base import Context, Controller, Disturbance, Observer, ParamDict, Reference
from ..errors import WorkbenchError, check_vector
from .parameters import BLOCKS, ParameterVector, numeric_value
from ..model.trees import plant_robot_of
from .plant import (difference, difference_np, forward_dynamics, from_coordinates, plant_drive_of, plant_offsets_of, qdot_of,
                    true_model, true_pi)

__all__ = ["ClosedLoop", "ParameterVector", "true_model", "build_closed_loop", "difference", "BLOCKS",
           "true_pi", "forward_dynamics", "from_coordinates", "qdot_of", "difference_np"]


@dataclass
class ClosedLoop(ParameterVector):
    """A built closed loop (module docstring).

    Attributes
    ----------
    robot : workbench.Robot
    components : dict
        ``{role: ResolvedComponent}`` of the components present.
    rhs : casadi.Function
        ``"closed_loop_rhs"(t, x, p) -> xdot``.
    jac : casadi.Function
        ``"closed_loop_jac"(t, x, p) -> J``, ``J = d xdot / d x``.
    outputs : casadi.Function
        ``"closed_loop_outputs"(t, x, p) -> tau, tau_c, fext, qr, qrd, qrdd, qhat, qdhat, ...``
        (``...``: the signals recorded by the components).
    controller_fn, observer_fn : casadi.Function
        The controller ``(t, q, qd, qr, qrd, qrdd, [z,] p) -> tau[, z_dot, records]`` and the
        observer ``(t, y, [yd,] tau, z, p) -> z_dot, qhat, qdhat`` alone, as exported to C.
    disturbance_fn : casadi.Function or None
        ``"disturbance"(t, q, qd, p) -> tau_ext, fext[, records]``: the generalized force
        ``tau_ext`` (``J(q)^T F`` for a tip force/wrench ``F`` in world axes, or ``F`` itself for
        joint torques) and ``fext = F``, with ``p`` the ``disturbance`` block
        (:meth:`block_vector`); the Function :attr:`rhs` calls (None without a disturbance).
    plant_robot : workbench.Robot
        The true plant's robot (``robot`` unless another was given).
    state_layout, param_layout : list of (str, int)
    p0 : numpy.ndarray

    Notes
    -----
    What is built from a closed loop (compiled C, integrators, maps, rate limits) is cached on it
    with :meth:`cached` and dropped with :meth:`clear_cache`; the modules that build them name
    their keys (``"compiled"``, ``"sampled_steps"``, ...).
    """

    robot: object
    components: dict
    rhs: object
    jac: object
    outputs: object
    controller_fn: object
    observer_fn: object
    state_layout: list
    param_layout: list
    p0: np.ndarray
    n: int
    blocks: dict = field(default_factory=dict)
    saturation: bool = False
    disturbance_fn: object = None
    plant_robot: object = None
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def cached(self, key, build):
        """The value cached under ``key`` on this closed loop, built by ``build()`` on first use.

        Parameters
        ----------
        key : hashable
            The cache entry, e.g. ``"compiled"``; a module names its own keys.
        build : callable
            Called without arguments when ``key`` is not cached yet; its result is cached
            (``dict`` or ``set`` give a container that the caller fills per sub-key).

        Returns
        -------
        object
            The cached value (the same object on every call until :meth:`clear_cache`).

        Examples
        --------
        One value, ``cl.cached("compiled", lambda: rhs_backend(cl.rhs, cl.jac))``, or a container
        filled per sub-key: ``steps = cl.cached("sampled_steps", dict)``, then
        ``steps.setdefault((method, substeps), ...)``.
        """
        if key not in self._cache:
            self._cache[key] = build()
        return self._cache[key]

    def clear_cache(self, *keys):
        """Drop the cached values of ``keys`` (all of them without ``keys``); they are rebuilt on
        next use. Keys that are not cached are ignored.

        Parameters
        ----------
        *keys : hashable
            The entries to drop, as given to :meth:`cached`.
        """
        if not keys:
            self._cache.clear()
        for k in keys:
            self._cache.pop(k, None)

    def controller_on(self, model):
        """The controller alone, as :attr:`controller_fn`, with its law evaluated on ``model``
        instead of the nominal ``robot.symbolic()``: a view with bound parameter inputs
        (:class:`workbench.model.bound.BoundModel`, e.g. ``bind(robot.symbolic("constants"),
        kappa=kappa)``), whose inputs follow ``p``: ``(t, q, qd, qr, qrd, qrdd, [z,] p, kappa)``."""
        rc = self.components["controller"]
        return _controller_function(self.robot, rc.component, rc, self.blocks, model=model)

    @property
    def observer(self):
        """Name of the observer component, or None."""
        rc = self.components.get("observer")
        return rc.component.name if rc else None

    @property
    def nx(self):
        return sum(s for _, s in self.state_layout)

    def state_slices(self):
        return self._slices(self.state_layout)

    def split_state(self, x):
        """``{name: x[..., slice]}`` for a state vector or an array of states (rows)."""
        x = np.asarray(x)
        return {k: x[..., s] for k, s in self.state_slices().items()}

    def check_value(self, key, value):
        block, name = key.split(".", 1)
        rc = self.components.get(block)
        if rc is not None and name in rc.component.params:
            return rc.component.check_value(name, value)
        if key == "plant.theta" and np.any(np.asarray(value) <= -1):
            return f"plant.theta must be > -1 (a body's mass stays positive), got {value}"
        if key == "plant.payload" and np.any(np.asarray(value) < 0):
            return f"plant.payload must be >= 0 kg, got {value}"
        return None

    def breaks(self, p):
        """Times of the components' declared discontinuities for parameters ``p``."""
        vals = self.unpack_params(p)
        out = []
        for role, rc in self.components.items():
            comp = rc.component
            if callable(comp.breaks):
                out += [float(b) for b in comp.breaks(vals.get(role, {}))]
            else:
                out += [float(vals[role][b][0]) for b in comp.breaks]
        return sorted(set(out))

    def initial_state(self, q0, qd0, states=None, *, where="initial"):
        """The state vector: plant ``q0, qd0``; every component state at its default, or at
        ``states[name]``, or (observer states declared ``"q"``/``"qd"``) at the plant value
        plus ``states[name + "_offset"]``. All errors are reported at once."""
        n, nq = self.robot.nv, self.robot.nq
        errors = []
        states = dict(states or {})
        if np.ndim(q0) == 0 and nq == n and numeric_value(q0) is not None:  # a scalar (not a list) broadcasts
            q0 = np.full(nq, float(q0))
        if np.ndim(qd0) == 0 and numeric_value(qd0) is not None:
            qd0 = np.full(n, float(qd0))
        try:
            q0 = check_vector(f"{where} q", q0, nq)
        except WorkbenchError as exc:
            errors.append(str(exc))
            q0 = np.zeros(nq)
        try:
            qd0 = check_vector(f"{where} qd", qd0, n)
        except WorkbenchError as exc:
            errors.append(str(exc))
            qd0 = np.zeros(n)
        parts = [q0, qd0]
        used = set()
        for role in ("observer", "controller", "reference", "disturbance"):
            rc = self.components.get(role)
            if rc is None:
                continue
            for name, d in rc.state_defaults.items():
                size = rc.state_size(name)
                if isinstance(d, str):
                    val = (q0 if d == "q" else qd0).copy()
                    if name + "_offset" in states:
                        used.add(name + "_offset")
                        v = numeric_value(states[name + "_offset"])
                        if v is None or v.size not in (1, size):
                            errors.append(f"{where} {name}_offset must be numeric with {size} entries, got {states[name + '_offset']!r}")
                        else:
                            val = val + v if d == "qd" or nq == n else np.asarray(
                                ca.DM(from_coordinates(self.robot, ca.DM(difference_np(self.robot, val) + v)))).ravel()
                else:
                    val = np.array(d, dtype=float)
                if name in states:
                    used.add(name)
                    v = numeric_value(states[name])
                    if v is None or v.size not in (1, size):
                        errors.append(f"{where} {name} must be numeric with {size} entries, got {states[name]!r}")
                    else:
                        val = np.full(size, float(v[0])) if v.size == 1 else v.ravel()
                parts.append(np.asarray(val, dtype=float).ravel())
        unknown = set(states) - used
        if unknown:
            known = ["q", "qd"] + [k for k, _ in self.state_layout[2:]]
            known += [k + "_offset" for role in ("observer",) if role in self.components
                      for k, d in self.components[role].state_defaults.items() if isinstance(d, str)]
            errors.append(f"unknown {where} key(s) {', '.join(sorted(unknown))} (known: {', '.join(known)})")
        if errors:
            raise WorkbenchError("; ".join(errors))
        return np.concatenate(parts)


# ---------------------------------------------------------------------------
def _call(rc, ctx, p_parts, z_parts):
    """Evaluate a component's law in ``ctx``: a Python function or a casadi.Function."""
    comp = rc.component
    if isinstance(comp.law, ca.Function):
        f = comp.law
        args = []
        for nm in f.name_in():
            if nm == "p":
                args.append(ca.vertcat(*p_parts.values()) if p_parts else ca.DM(0, 1))
            elif nm == "z":
                args.append(ca.vertcat(*z_parts.values()) if z_parts else ca.DM(0, 1))
            elif nm in p_parts:
                args.append(p_parts[nm])
            else:
                args.append(getattr(ctx, nm))
        try:
            out = f(*args)
        except RuntimeError as exc:
            raise WorkbenchError(f"{comp.role} {comp.name!r}: calling its casadi.Function failed: "
                                 f"{str(exc).strip().splitlines()[-1][:200]}") from None
        out = list(out) if isinstance(out, (tuple, list)) else [out]
        if comp.role == "controller":
            return (out[0], out[1]) if z_parts else out[0]
        if comp.role == "reference" and len(out) >= 3:
            return tuple(out[:3])
        return out[0]
    try:
        return comp.law(ctx)
    except WorkbenchError:
        raise
    except (TypeError, ValueError, IndexError, KeyError, AttributeError, RuntimeError, NotImplementedError) as exc:
        msg = str(exc).strip().splitlines()
        raise WorkbenchError(f"{comp.role} {comp.name!r}: its law failed: {type(exc).__name__}: {(msg or [''])[-1][:200]}") from None


def _column(comp, what, expr, size):
    try:
        e = expr if isinstance(expr, (ca.SX, ca.MX)) else ca.DM(expr)
    except (NotImplementedError, TypeError, RuntimeError):
        raise WorkbenchError(f"{comp.role} {comp.name!r}: {what} must be a CasADi expression, got {type(expr).__name__}") from None
    if e.shape == (1, size) and size > 1:
        e = e.T
    if e.shape != (size, 1):
        raise WorkbenchError(f"{comp.role} {comp.name!r}: {what} must have shape ({size}, 1), got {e.shape}")
    return e


def _state_dot(comp, rc, out, z_parts):
    """Stack a law's state derivative (vector or dict by state name) in layout order."""
    lay = rc.state_layout
    total = sum(s for _, s in lay)
    if isinstance(out, dict):
        missing = [k for k, _ in lay if k not in out]
        extra = [k for k in out if k not in dict(lay)]
        if missing or extra:
            raise WorkbenchError(f"{comp.role} {comp.name!r}: state_dot keys must be {', '.join(k for k, _ in lay)}"
                                 f" (missing: {', '.join(missing) or '-'}; unknown: {', '.join(extra) or '-'})")
        return ca.vertcat(*[_column(comp, f"state_dot[{k!r}]", out[k], s) for k, s in lay])
    return _column(comp, "state_dot", out, total)


def _reference_terms(rc, robot, t, p_parts, z_parts):
    comp = rc.component
    n = robot.nv
    ctx = Context(t=t, p=ParamDict(f"reference {comp.name!r}", p_parts), z=z_parts, n=n, robot=robot)
    out = _call(rc, ctx, p_parts, z_parts)
    if isinstance(out, (tuple, list)):
        if len(out) != 3:
            raise WorkbenchError(f"reference {comp.name!r}: law must return qr or (qr, qrd, qrdd), got {len(out)} items")
        qr, qrd, qrdd = (_column(comp, nm, o, n) for nm, o in zip(("qr", "qrd", "qrdd"), out))
    else:
        qr = _column(comp, "qr", out, n)
        qrd = ca.jacobian(qr, t)
        qrdd = ca.jacobian(qrd, t)
    return qr, qrd, qrdd, ctx.records


def build_closed_loop(robot, controller, *, observer=None, reference=None, disturbance=None, saturation=False,
                      uncertainty=None, payload=False, params=None, symbolic="auto", plant_robot=None):
    """Compose the closed loop (module docstring) as CasADi Functions.

    Parameters
    ----------
    robot : workbench.Robot
        The nominal robot (the controller's and observer's model).
    controller : workbench.Controller
    observer : workbench.Observer, optional
        Without one the controller is fed by the true state.
    reference : workbench.Reference, optional
        Default: :func:`workbench.references.sinusoid` with its defaults.
    disturbance : workbench.Disturbance, optional
    saturation : bool
        Add the block ``saturation.u_max`` (nv; ``<= 0``: no limit on that joint).
    uncertainty : float, array_like or workbench.ident.estimate.Region, optional
        Default of ``plant.theta`` (relative error of every body; scalar broadcasts). A region
        (or :class:`workbench.loop.plant.PlantOffsets`) adds ``plant.dpi``, by default the
        region's identified robot (:mod:`workbench.loop.plant`).
    payload : bool
        Add the parameter ``plant.payload`` (kg at the tip).
    params : dict, optional
        ``{block: {name: value}}`` values over the defaults.
    symbolic : {"auto", "sx", "mx"}
        ``"sx"``: one flat SX graph (every model function inlined: fastest to evaluate, but the
        generated C of the Jacobian grows quickly with the joints); ``"mx"``: an MX graph whose
        model functions (``M``, ``h``, ``aba``, ...) and components' casadi.Functions are *called*,
        so each is generated once (but CasADi then also generates the called functions'
        derivatives, which for 6-7 joints makes more C than the flat SX graph);
        ``"auto"``: SX (measured: UR5 rhs + d xdot/dx 0.94 MB of C as SX, 2.2 MB as MX).
    plant_robot : workbench.Robot, str or path, optional
        The true plant's robot (default ``robot``): same joints (names, types, order), its own
        inertias and drive terms (:func:`workbench.model.trees.plant_robot_of`).

    Returns
    -------
    ClosedLoop
    """
    from ..components import references as refs

    if not isinstance(controller, Controller):
        raise WorkbenchError(f"controller must be a workbench.Controller, got {type(controller).__name__}")
    if observer is not None and not isinstance(observer, Observer):
        raise WorkbenchError(f"observer must be a workbench.Observer, got {type(observer).__name__}")
    if reference is None:
        reference = refs.sinusoid()
    if not isinstance(reference, Reference):
        raise WorkbenchError(f"reference must be a workbench.Reference, got {type(reference).__name__}")
    if disturbance is not None and not isinstance(disturbance, Disturbance):
        raise WorkbenchError(f"disturbance must be a workbench.Disturbance, got {type(disturbance).__name__}")
    n, nq = robot.nv, robot.nq
    nb = robot.model.njoints - 1
    probot = plant_robot_of(robot, plant_robot)
    comps = {"controller": controller.resolve(robot)}
    if observer is not None:
        comps["observer"] = observer.resolve(robot)
    if disturbance is not None:
        comps["disturbance"] = disturbance.resolve(robot)
    comps["reference"] = reference.resolve(robot)
    dpi0 = plant_offsets_of(probot, uncertainty)
    if dpi0 is not None and dpi0.size != 10 * nb:
        raise WorkbenchError(f"plant offsets have {dpi0.size} entries, robot '{robot.name}' has {nb} bodies (10 each)")
    drive0 = plant_drive_of(uncertainty) if dpi0 is not None else {}  # the region's drive terms (workbench.loop.plant)
    play = [("theta", nb)] + ([("payload", 1)] if payload else []) + ([("dpi", 10 * nb)] if dpi0 is not None else [])
    play += [(name, n) for name in drive0]
    blocks = {role: comps[role].param_layout for role in ("controller", "observer", "disturbance", "reference") if role in comps}
    blocks["plant"] = play
    if saturation:
        blocks["saturation"] = [("u_max", n)]
    param_layout = [(f"{b}.{name}", s) for b, lay in blocks.items() for name, s in lay]
    npar = sum(s for _, s in param_layout)

    # state layout: plant, observer, controller, reference, disturbance; names unique
    state_layout = [("q", nq), ("qd", n)]
    for role in ("observer", "controller", "reference", "disturbance"):
        if role in comps:
            for k, s in comps[role].state_layout:
                if k in dict(state_layout):
                    raise WorkbenchError(f"state name {k!r} of the {role} is already used; rename the state")
                state_layout.append((k, s))
    nx = sum(s for _, s in state_layout)

    if symbolic not in ("auto", "sx", "mx"):
        raise WorkbenchError(f"symbolic must be 'auto', 'sx' or 'mx', got {symbolic!r}")
    T = ca.MX if symbolic == "mx" else ca.SX
    t = T.sym("t")
    x = T.sym("x", nx)
    p = T.sym("p", npar)
    xs, k = {}, 0
    for name, s in state_layout:
        xs[name] = x[k : k + s]
        k += s
    ps, k = {}, 0
    for name, s in param_layout:
        ps[name] = p[k : k + s]
        k += s

    def pparts(role):
        return {nm: ps[f"{role}.{nm}"] for nm, _ in blocks.get(role, [])}

    def zparts(role):
        return {nm: xs[nm] for nm, _ in comps[role].state_layout} if role in comps else {}

    sym = robot.symbolic()
    q, qd = xs["q"], xs["qd"]
    records = {}

    # reference
    qr_c, qrd, qrdd, rec = _reference_terms(comps["reference"], robot, t, pparts("reference"), zparts("reference"))
    records.update(rec)
    qr = from_coordinates(robot, qr_c)
    zr_dot = T(0, 1)

    # observer estimate
    if "observer" in comps:
        oc = comps["observer"]
        octx = Context(t=t, y=q, yd=qd if "qd" in observer.measures else None, p=ParamDict(f"observer {observer.name!r}", pparts("observer")),
                       z=zparts("observer"), model=sym, robot=robot, n=n,
                       difference=lambda a, b: difference(robot, a, b), qdot=lambda a, b: qdot_of(robot, a, b))
        qc, qdc = observer.estimates(octx)
        qc, qdc = _column(observer, "qhat", qc, nq), _column(observer, "qdhat", qdc, n)
    else:
        qc, qdc = q, qd

    # controller
    cc = comps["controller"]
    zc = zparts("controller")
    cctx = Context(t=t, q=qc, qd=qdc, qr=qr, qrd=qrd, qrdd=qrdd, e=difference(robot, qc, qr), ed=qrd - qdc,
                   p=ParamDict(f"controller {controller.name!r}", pparts("controller")), z=zc, model=sym, robot=robot, n=n,
                   difference=lambda a, b: difference(robot, a, b))
    out = _call(cc, cctx, pparts("controller"), zc)
    if zc:
        if not (isinstance(out, (tuple, list)) and len(out) == 2):
            raise WorkbenchError(f"controller {controller.name!r} has states: its law must return (tau, state_dot)")
        tau_c = _column(controller, "tau", out[0], n)
        zc_dot = _state_dot(controller, cc, out[1], zc)
    else:
        if isinstance(out, (tuple, list)):
            raise WorkbenchError(f"controller {controller.name!r} has no states: its law must return tau only")
        tau_c = _column(controller, "tau", out, n)
        zc_dot = T(0, 1)
    records.update(cctx.records)

    if saturation:
        umax = ps["saturation.u_max"]
        tau = ca.if_else(umax > 0, ca.fmin(ca.fmax(tau_c, -umax), umax), tau_c)
    else:
        tau = tau_c
    if "observer" in comps:
        octx.tau = tau

    # disturbance: its Function (also exported alone, ClosedLoop.disturbance_fn), called here
    if "disturbance" in comps:
        if comps["disturbance"].state_layout:
            raise WorkbenchError(f"disturbance {disturbance.name!r}: disturbance states are not supported")
        dist_fn, dnames = _disturbance_function(robot, disturbance, comps["disturbance"], blocks, T)
        pd = ca.vertcat(*pparts("disturbance").values()) if blocks["disturbance"] else T(0, 1)
        dout = dist_fn(t, q, qd, pd)
        tau_ext, fext = dout[0], dout[1]
        records.update(zip(dnames, dout[2:]))
    else:
        fext = T.zeros(3, 1)
        tau_ext = dist_fn = None

    pi_true = true_pi(probot, ps["plant.theta"], ps.get("plant.payload"))
    if dpi0 is not None:
        pi_true = pi_true + ps["plant.dpi"]
    qdd = forward_dynamics(probot, q, qd, tau if tau_ext is None else tau + tau_ext, pi_true,
                           {name: ps[f"plant.{name}"] for name in drive0})

    if "observer" in comps:
        zo_dot = _state_dot(observer, oc, _call(oc, octx, pparts("observer"), zparts("observer")), zparts("observer"))
        records.update(octx.records)
    else:
        zo_dot = T(0, 1)

    xdot = ca.vertcat(qdot_of(robot, q, qd), qdd, zo_dot, zc_dot, zr_dot)
    if xdot.shape[0] != nx:
        raise WorkbenchError(f"internal: state derivative has {xdot.shape[0]} entries, the state {nx}")
    rhs = ca.Function("closed_loop_rhs", [t, x, p], [xdot], ["t", "x", "p"], ["xdot"])
    jac = ca.Function("closed_loop_jac", [t, x, p], [ca.jacobian(xdot, x)], ["t", "x", "p"], ["J"])
    rec_names = [r for r in records if r not in ("tau", "tau_c", "fext", "qr", "qrd", "qrdd", "qhat", "qdhat")]
    outputs = ca.Function(
        "closed_loop_outputs",
        [t, x, p],
        [tau, tau_c, fext, qr, qrd, qrdd, qc, qdc] + [records[r] for r in rec_names],
        ["t", "x", "p"],
        ["tau", "tau_c", "fext", "qr", "qrd", "qrdd", "qhat", "qdhat"] + rec_names,
    )
    controller_fn = _controller_function(robot, controller, cc, blocks)
    observer_fn = _observer_function(robot, observer, comps.get("observer"), blocks) if observer is not None else None
    cl = ClosedLoop(robot=robot, components=comps, rhs=rhs, jac=jac, outputs=outputs, controller_fn=controller_fn,
                    observer_fn=observer_fn, state_layout=state_layout, param_layout=param_layout,
                    p0=np.zeros(npar), n=n, blocks=blocks, saturation=bool(saturation), disturbance_fn=dist_fn,
                    plant_robot=probot)
    base = np.zeros(npar)
    sl = cl.param_slices()
    for role, rc in comps.items():
        for nm, v in rc.param_defaults.items():
            base[sl[f"{role}.{nm}"]] = v
    th = np.atleast_1d(np.asarray(0.0 if (uncertainty is None or dpi0 is not None) else uncertainty, dtype=float))
    if th.size not in (1, nb):
        raise WorkbenchError(f"uncertainty must be a scalar or have {nb} entries (one per body), got {th.size}")
    base[sl["plant.theta"]] = th if th.size > 1 else float(th[0])
    if dpi0 is not None:
        base[sl["plant.dpi"]] = dpi0
    for name, v in drive0.items():
        base[sl[f"plant.{name}"]] = v
    bad = [cl.check_value(k, base[s]) for k, s in sl.items()]
    bad = [b for b in bad if b]
    if bad:  # defaults given to a component factory are checked like any other value
        raise WorkbenchError("; ".join(bad))
    cl.p0 = base
    cl.p0 = cl.pack_params(params or {})
    return cl


def _stacked(name, layout):
    """One SX vector ``name`` for a layout and ``{entry: slice of it}``."""
    v = ca.SX.sym(name, sum(s for _, s in layout))
    parts, k = {}, 0
    for nm, s in layout:
        parts[nm] = v[k : k + s]
        k += s
    return v, parts


def _controller_function(robot, controller, cc, blocks, model=None):
    """``controller(t, q, qd, qr, qrd, qrdd, [z,] p) -> tau[, z_dot][, records]`` alone
    (on ``model``, default the nominal ``robot.symbolic()``; a bound view's inputs are appended)."""
    n, nq = robot.nv, robot.nq
    t = ca.SX.sym("t")
    q, qd, qr = ca.SX.sym("q", nq), ca.SX.sym("qd", n), ca.SX.sym("qr", nq)
    qrd, qrdd = ca.SX.sym("qrd", n), ca.SX.sym("qrdd", n)
    p, pp = _stacked("p", blocks["controller"])
    zl = cc.state_layout
    z, zz = _stacked("z", zl)
    ctx = Context(t=t, q=q, qd=qd, qr=qr, qrd=qrd, qrdd=qrdd, e=difference(robot, q, qr), ed=qrd - qd,
                  p=ParamDict(f"controller {controller.name!r}", pp), z=zz, model=robot.symbolic() if model is None else model,
                  robot=robot, n=n, difference=lambda a, b: difference(robot, a, b))
    out = _call(cc, ctx, pp, zz)
    ins, names = [t, q, qd, qr, qrd, qrdd], ["t", "q", "qd", "qr", "qrd", "qrdd"]
    if zl:
        tau, zdot = _column(controller, "tau", out[0], n), _state_dot(controller, cc, out[1], zz)
        ins, names, outs, onames = ins + [z, p], names + ["z", "p"], [tau, zdot], ["tau", "z_dot"]
    else:
        tau = _column(controller, "tau", out, n)
        ins, names, outs, onames = ins + [p], names + ["p"], [tau], ["tau"]
    for nm, v in getattr(model, "bound_inputs", []):
        ins, names = ins + [v], names + [nm]
    for r, e in ctx.records.items():
        outs.append(e)
        onames.append(r)
    return ca.Function("controller", ins, outs, names, onames)


def _disturbance_function(robot, disturbance, dc, blocks, T=ca.SX):
    """``(Function, record names)``: ``disturbance(t, q, qd, p) -> tau_ext, fext, records...``
    (:attr:`ClosedLoop.disturbance_fn`), in ``T`` (SX or MX, the closed loop's)."""
    n, nq = robot.nv, robot.nq
    t, q, qd = T.sym("t"), T.sym("q", nq), T.sym("qd", n)
    lay = blocks.get("disturbance", [])
    p = T.sym("p", sum(s for _, s in lay))
    pp, k = {}, 0
    for nm, s in lay:
        pp[nm] = p[k : k + s]
        k += s
    ctx = Context(t=t, q=q, qd=qd, p=ParamDict(f"disturbance {disturbance.name!r}", pp), z={}, robot=robot, n=n)
    F = _call(dc, ctx, pp, {})
    F = F if isinstance(F, (ca.SX, ca.MX)) else ca.DM(F)
    if F.shape[0] == 1 and F.shape[1] > 1:
        F = F.T
    if disturbance.target == "joint":
        F = tau_ext = _column(disturbance, "joint torque", F, n)
    else:
        if F.shape not in ((3, 1), (6, 1)):
            raise WorkbenchError(f"disturbance {disturbance.name!r}: a tip force has shape (3, 1) or a wrench (6, 1), got {F.shape}")
        tau_ext = ca.mtimes(robot.symbolic().J(q)[0 : F.shape[0], :].T, F)
    names = list(ctx.records)
    outs = [T(tau_ext), T(F)] + [T(ctx.records[r]) for r in names]
    fn = ca.Function("disturbance", [t, q, qd, p], outs, ["t", "q", "qd", "p"],
                     ["tau_ext", "fext"] + [f"record_{i}" for i in range(len(names))])
    return fn, names


def _observer_function(robot, observer, oc, blocks):
    """``observer(t, y, [yd,] tau, z, p) -> z_dot, qhat, qdhat`` alone."""
    n, nq = robot.nv, robot.nq
    t, y, yd, tau = ca.SX.sym("t"), ca.SX.sym("y", nq), ca.SX.sym("yd", n), ca.SX.sym("tau", n)
    p, pp = _stacked("p", blocks["observer"])
    zl = oc.state_layout
    z, zz = _stacked("z", zl)
    has_yd = "qd" in observer.measures
    ctx = Context(t=t, y=y, yd=yd if has_yd else None, tau=tau, p=ParamDict(f"observer {observer.name!r}", pp), z=zz,
                  model=robot.symbolic(), robot=robot, n=n, difference=lambda a, b: difference(robot, a, b),
                  qdot=lambda a, b: qdot_of(robot, a, b))
    zdot = _state_dot(observer, oc, _call(oc, ctx, pp, zz), zz)
    qh, qdh = observer.estimates(ctx)
    ins = [t, y] + ([yd] if has_yd else []) + [tau, z, p]
    names = ["t", "y"] + (["yd"] if has_yd else []) + ["tau", "z", "p"]
    return ca.Function("observer", ins, [zdot, qh, qdh], names, ["z_dot", "qhat", "qdhat"])
