r"""Discrete-time controller steps: what a robot runs at a fixed rate.

:func:`discretize` turns a design's controller and observer (continuous-time right-hand
sides) into one ``casadi.Function`` named ``controller_step``::

    controller_step(dt, t, y, yd, qr, qrd, qrdd, z, p) -> (tau, z_next)

with ``y`` the measured configuration (nq), ``yd`` the measured velocity (nv; an input
always, unused when nothing measures it), ``qr`` in configuration coordinates (nq, as the
bundle's ``controller``), ``z`` the observer's states then the controller's own states
(:attr:`DiscreteController.z_layout`) and ``p`` the controller's parameter block then the
observer's (:attr:`DiscreteController.p_layout`). One call

1. computes :math:`\tau_k` from the controller, fed by the estimates in :math:`z_k`
   (by :math:`y_k, \dot y_k` when there is no observer);
2. integrates :math:`\dot z = f(t, z, y_k, \tau_k)` (the observer's and the controller's
   state derivatives) over one period with :math:`y_k, \tau_k` and the reference samples held:

   * ``"euler"``: :math:`z_{k+1} = z_k + \Delta t\, f(t_k, z_k)`;
   * ``"rk4"``: ``substeps`` classic Runge-Kutta steps of :math:`\Delta t / N`, ``t``
     advancing through the stages;
   * ``"zoh"``: the exact solution of a state equation linear in ``z``,
     :math:`f = A z + b`, with :math:`A, b` taken at :math:`t_k`:
     :math:`z_{k+1} = e^{A \Delta t} z_k + \int_0^{\Delta t} e^{A s}\,ds\; b`
     (exact for time-invariant ``A, b``; a zero-order hold of their time dependence
     otherwise). The exponential of the augmented matrix
     :math:`\begin{bmatrix} A & b \\ 0 & 0 \end{bmatrix}\Delta t` is computed inside the
     Function by scaling and squaring in the form :math:`W = e^{X} - I`
     (:math:`W \leftarrow 2W + W^2`, no cancellation for small :math:`\|X\|`) with
     :data:`ZOH_SQUARINGS` squarings of a degree-:data:`ZOH_TAYLOR` Taylor polynomial,
     accurate for :math:`\|A\|\Delta t \lesssim 10^{10}`. A state equation that is not
     linear in ``z`` is refused.

The estimates of an observer must not depend on ``tau`` (they are read before the torque
is computed); an observer whose estimates do is refused.

With ``limits=`` (:mod:`workbench.codegen.limits`: saturation, rate limit, NaN guard, ramp-in,
``gravity = "robot"``; robot profiles in :mod:`workbench.codegen.targets`) the torque of step 1
passes through the safety layer, the observer is fed the limited torque, and the step has a
third output::

    controller_step(dt, t, y, yd, qr, qrd, qrdd, z, p) -> (tau, z_next, status)

(a rate limit appends ``safety.tau_prev`` to ``z``). Without limits the step is the one above,
unchanged.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = ["DiscreteController", "discretize", "rk4", "METHODS", "DEFAULT_METHOD", "STEP_INPUTS", "STEP_OUTPUTS", "STEP_OUTPUTS_LIMITED", "ZOH_SQUARINGS", "ZOH_TAYLOR"]

#: The discretization methods.
METHODS = ("euler", "rk4", "zoh")
#: The step method when none is asked for, the one default of :func:`discretize`, the bundles'
#: ``controller_step`` (``workbench codegen``), sampled-data runs (``sampling.method``) and the
#: sampled maps of :mod:`workbench.analysis.rates`. ``"euler"``, chosen on measurements
#: (``bench/bench_step_method.py``, ``bench/results/step_method.json``): Euler's sampled runs
#: track the continuous run more closely than RK4's in every case measured (3 designs x 3 rates,
#: by 2.8x to 39x: with ``y_k`` held over the period, RK4's accurate integration of the held
#: reading does not help), and its sampled-data loop is stable to a longer period on 2 of the 3
#: designs (and on the committed report's high-gain observer: 8.4 ms against 4.5 ms). RK4 has
#: the larger stability region for the observer alone (by 2.785/2), but the loop is what limits
#: the rate; and an Euler step costs a quarter of an RK4 step.
DEFAULT_METHOD = "euler"
#: ``controller_step`` inputs and outputs (the public C and Python contract).
STEP_INPUTS = ("dt", "t", "y", "yd", "qr", "qrd", "qrdd", "z", "p")
STEP_OUTPUTS = ("tau", "z_next")
#: The outputs of a step with limits (:mod:`workbench.codegen.limits`): ``status`` is the bitmask of
#: :data:`workbench.codegen.limits.STATUS_BITS` (an integer-valued double).
STEP_OUTPUTS_LIMITED = ("tau", "z_next", "status")
#: Scaling and squaring of the ``zoh`` matrix exponential: ``2**-ZOH_SQUARINGS`` scaling.
ZOH_SQUARINGS = 40
#: Degree of the Taylor polynomial of the scaled exponential.
ZOH_TAYLOR = 8


class DiscreteController:
    """A design's controller and observer as one fixed-rate step (module docstring).

    Attributes
    ----------
    function : casadi.Function
        ``controller_step(dt, t, y, yd, qr, qrd, qrdd, z, p) -> (tau, z_next)``.
    p0 : numpy.ndarray
        The design's default ``p`` (controller block, then observer block).
    z0 : numpy.ndarray
        ``z`` at the design's ``q0``/``qd0`` (and initial component states).
    z_layout : list of (str, int)
        Names and sizes of the entries of ``z``, in order (observer's, then controller's).
    p_layout : list of (str, int)
        Names (``"block.name"``) and sizes of the entries of ``p``.
    method : str
    substeps : int
    nq, nv, nz : int
    measures_qd : bool
        Whether ``yd`` is used.
    """

    def __init__(self, function, p0, z0, z_layout, p_layout, method, substeps, nq, nv, measures_qd, design=None,
                 f=None, estimates=None, limits=None, nz_law=None):
        self.function = function
        self.p0 = np.asarray(p0, dtype=float)
        self.z0 = np.asarray(z0, dtype=float)
        self.z_layout = list(z_layout)
        self.p_layout = list(p_layout)
        self.method = method
        self.substeps = int(substeps)
        self.nq, self.nv = int(nq), int(nv)
        self.nz = int(sum(s for _, s in self.z_layout))
        self.measures_qd = bool(measures_qd)
        self.design = design
        #: ``f(t, z, y, yd, tau, qr, qrd, qrdd, p) -> z_dot``: the continuous state equation.
        self.f = f
        #: ``estimates(t, z, y, yd, p) -> (q_c, qd_c)``: what feeds the controller.
        self.estimates = estimates
        #: The normalized limits table (:func:`workbench.codegen.limits.resolve_limits`), or None.
        self.limits = limits
        #: The entries of ``z`` that are the observer's and controller's states (``f`` and
        #: ``estimates`` take these, ``z[:nz_law]``; a rate limit appends ``safety.tau_prev``).
        self.nz_law = self.nz if nz_law is None else int(nz_law)
        #: The outputs of :attr:`function`.
        self.outputs = tuple(function.name_out())

    def __repr__(self):
        lim = "" if self.limits is None else f", limits={self.limits}"
        return (f"DiscreteController({self.method}{'' if self.substeps == 1 else f' x{self.substeps}'}, "
                f"nz={self.nz}, np={self.p0.size}, z_layout={self.z_layout}{lim})")

    def _repr_html_(self):
        from ..report.display import discrete_html

        return discrete_html(self)

    def _repr_latex_(self):
        from ..report.display import discrete_latex

        return discrete_latex(self)

    def step(self, dt, t, y, yd, qr, qrd, qrdd, z, p=None):
        """One call of :attr:`function` on numpy values: ``(tau, z_next)`` as 1-D arrays (with
        limits ``(tau, z_next, status)``, ``status`` an int)."""
        out = self.function(dt, t, y, yd, qr, qrd, qrdd, z, self.p0 if p is None else p)
        res = (np.asarray(out[0]).ravel(), np.asarray(out[1]).ravel())
        return res if len(out) == 2 else res + (int(float(out[2])),)


def _check_period(dt, what="dt"):
    try:
        v = float(dt)
    except (TypeError, ValueError):
        raise WorkbenchError(f"{what} must be a number, got {dt!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise WorkbenchError(f"{what} must be > 0 and finite, got {v:g}")
    return v


def _expm_minus_identity(X):
    """``exp(X) - I`` of a square SX matrix by scaling and squaring in the ``W`` form."""
    n = X.shape[0]
    Y = X / (2.0**ZOH_SQUARINGS)
    # W = Y + Y^2/2! + ... + Y^m/m!  (Horner: Y (I + Y/2 (I + Y/3 (...))))
    W = ca.SX.eye(n)
    for k in range(ZOH_TAYLOR, 1, -1):
        W = ca.SX.eye(n) + ca.mtimes(Y, W) / k
    W = ca.mtimes(Y, W)
    for _ in range(ZOH_SQUARINGS):
        W = 2 * W + ca.mtimes(W, W)
    return W


def rk4(f, t, x, h, steps, *args):
    r"""``steps`` classic Runge-Kutta steps of size ``h`` of :math:`\dot x = f(t, x, *args)` from ``(t, x)``.

    .. math::

        x \leftarrow x + \tfrac{h}{6}(k_1 + 2k_2 + 2k_3 + k_4),\quad
        k_1 = f(t, x),\ k_2 = f(t + \tfrac h2, x + \tfrac h2 k_1),\ k_3 = f(t + \tfrac h2, x + \tfrac h2 k_2),\
        k_4 = f(t + h, x + h k_3)

    (``args`` held); works on CasADi expressions and on numpy values alike.
    """
    s = t
    for _ in range(steps):
        k1 = f(s, x, *args)
        k2 = f(s + h / 2, x + h / 2 * k1, *args)
        k3 = f(s + h / 2, x + h / 2 * k2, *args)
        k4 = f(s + h, x + h * k3, *args)
        x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        s = s + h
    return x


def discretize(design, method=DEFAULT_METHOD, *, substeps=1, limits=None, target=None):
    """The design's controller (and observer) as a fixed-rate ``controller_step``.

    Parameters
    ----------
    design : workbench.Design
    method : {"euler", "rk4", "zoh"}
        See the module docstring; default :data:`DEFAULT_METHOD` (``"euler"``).
    substeps : int
        RK4 steps per period (``method="rk4"`` only; ``>= 1``).
    limits : dict, optional
        The safety layer (:mod:`workbench.codegen.limits`: ``torque``, ``torque_rate``,
        ``ramp``, ``nan_guard``, ``gravity``, ``target``). Exactly what is given: this function
        does not read ``design.limits`` (:meth:`workbench.Design.discretize` does). With
        limits the step has a third output ``status``; without (``None``, ``{}``) it is
        unchanged.
    target : {"franka", "ur", "generic"}, optional
        A robot profile (:mod:`workbench.codegen.targets`), as ``limits["target"]``.

    Returns
    -------
    DiscreteController

    Raises
    ------
    WorkbenchError
        An unknown method, ``substeps`` that is not a positive whole number (or given with
        another method than ``rk4``), ``zoh`` on a state equation not linear in ``z``, an
        observer whose estimates depend on ``tau``, or bad limits (an unknown key or target,
        a wrong length or sign).
    """
    if method not in METHODS:
        raise WorkbenchError(f"unknown step method {method!r}; known: {', '.join(METHODS)}")
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise WorkbenchError(f"substeps must be a whole number >= 1, got {substeps!r}")
    if substeps != 1 and method != "rk4":
        raise WorkbenchError(f"substeps is for method 'rk4', not {method!r}")
    cl = design.closed_loop()
    robot = cl.robot
    nq, nv = robot.nq, robot.nv
    from .limits import resolve_limits

    lim = resolve_limits(limits, nv, target=target, where=f"design {design.name}: ")
    cfn, ofn = cl.controller_fn, cl.observer_fn
    obs = cl.components.get("observer")
    ctrl = cl.components["controller"]
    zo_layout = list(obs.state_layout) if obs is not None else []
    zc_layout = list(ctrl.state_layout)
    nzo, nzc = sum(s for _, s in zo_layout), sum(s for _, s in zc_layout)
    pc_layout = [(f"controller.{k}", s) for k, s in cl.blocks["controller"]]
    po_layout = [(f"observer.{k}", s) for k, s in cl.blocks.get("observer", [])] if obs is not None else []
    npc, npo = sum(s for _, s in pc_layout), sum(s for _, s in po_layout)

    dt, t = ca.SX.sym("dt"), ca.SX.sym("t")
    y, yd = ca.SX.sym("y", nq), ca.SX.sym("yd", nv)
    qr, qrd, qrdd = ca.SX.sym("qr", nq), ca.SX.sym("qrd", nv), ca.SX.sym("qrdd", nv)
    z, p = ca.SX.sym("z", nzo + nzc), ca.SX.sym("p", npc + npo)
    tau_s = ca.SX.sym("tau", nv)
    pc, po = p[:npc], p[npc:]
    measures_qd = obs is None or "yd" in ofn.name_in()

    def estimates(s, zz, u):
        """(qc, qdc) from the state ``zz`` (and the torque ``u`` the observer Function takes)."""
        if obs is None:
            return y, yd
        zo = zz[:nzo]
        args = [s, y] + ([yd] if "yd" in ofn.name_in() else []) + [u, zo, po]
        out = ofn(*args)
        return out[1], out[2]

    def controller(s, zz):
        qc, qdc = estimates(s, zz, tau_s)
        args = [s, qc, qdc, qr, qrd, qrdd] + ([zz[nzo:]] if nzc else []) + [pc]
        out = cfn(*args)
        tau = out[0] if cfn.n_out() > 1 else out  # a one-output Function returns the SX itself
        zc_dot = out[1] if nzc else ca.SX(0, 1)
        return tau, zc_dot

    qc0, qdc0 = estimates(t, z, tau_s)
    if obs is not None and (ca.depends_on(qc0, tau_s) or ca.depends_on(qdc0, tau_s)):
        raise WorkbenchError(f"observer {design.observer.name!r}: its estimates depend on tau; a step reads them before "
                             "the torque is computed")
    tau_k, _ = controller(t, z)
    tau_k = ca.substitute(tau_k, tau_s, ca.SX.zeros(nv))  # no dependence (checked above)
    tau_fed = tau_k  # the torque the observer is fed, held over the period
    if lim is not None:  # the safety layer (workbench.codegen.limits)
        from .limits import apply_limits

        tprev = ca.SX.sym("tau_prev", nv) if lim["torque_rate"] is not None else None
        ghat = robot.symbolic().g(qc0) if lim["gravity"] == "robot" else None
        ghat = ca.substitute(ghat, tau_s, ca.SX.zeros(nv)) if ghat is not None else None
        tau_k, flags = apply_limits(lim, dt=dt, t=t, tau=tau_k, tau_prev=tprev, g_hat=ghat)
        tau_fed = tau_k + ghat if ghat is not None else tau_k

    def f(s, zz, u):
        parts = []
        if obs is not None:
            args = [s, y] + ([yd] if "yd" in ofn.name_in() else []) + [u, zz[:nzo], po]
            parts.append(ofn(*args)[0])
        if nzc:
            qc, qdc = estimates(s, zz, u)
            args = [s, qc, qdc, qr, qrd, qrdd, zz[nzo:], pc]
            parts.append(cfn(*args)[1])
        return ca.vertcat(*parts) if parts else ca.SX(0, 1)

    nz = nzo + nzc
    if nz == 0:
        z_next = ca.SX(0, 1)
    elif method == "euler":
        z_next = z + dt * f(t, z, tau_fed)
    elif method == "rk4":
        z_next = rk4(f, t, z, dt / substeps, substeps, tau_fed)
    else:  # zoh (with limits the torque is held: a symbol, substituted after)
        fz = f(t, z, tau_k if lim is None else tau_s)
        A = ca.jacobian(fz, z)
        if ca.depends_on(A, z):
            raise WorkbenchError(f"design {design.name}: step method 'zoh' needs a state equation linear in z; "
                                 "this one is not (use 'euler' or 'rk4')")
        b = ca.substitute(fz, z, ca.SX.zeros(nz))
        X = ca.vertcat(ca.horzcat(A, b), ca.SX.zeros(1, nz + 1)) * dt
        W = _expm_minus_identity(X)
        z_next = z + ca.mtimes(W[:nz, :nz], z) + W[:nz, nz]
        if lim is not None:
            z_next = ca.substitute(z_next, tau_s, tau_fed)
    if lim is None:
        fun = ca.Function("controller_step", [dt, t, y, yd, qr, qrd, qrdd, z, p], [tau_k, z_next],
                          list(STEP_INPUTS), list(STEP_OUTPUTS))
    else:
        fun = _limited_function(lim, flags, [dt, t, y, yd, qr, qrd, qrdd, z, p], tau_k, z, z_next, tprev)
    f_fun = ca.Function("z_dot", [t, z, y, yd, tau_s, qr, qrd, qrdd, p], [f(t, z, tau_s)],
                        ["t", "z", "y", "yd", "tau", "qr", "qrd", "qrdd", "p"], ["z_dot"])
    qe, qde = estimates(t, z, ca.SX.zeros(nv))
    est_fun = ca.Function("estimates", [t, z, y, yd, p], [qe, qde], ["t", "z", "y", "yd", "p"], ["qc", "qdc"])

    pfull = design.parameter_values()
    p0 = np.concatenate([cl.block_vector("controller", pfull)] + ([cl.block_vector("observer", pfull)] if obs else []))
    x0 = design.initial_state(p=pfull)
    sl = cl.state_slices()
    z0 = np.concatenate([np.asarray(x0[sl[k]], dtype=float) for k, _ in zo_layout + zc_layout]) if nz else np.zeros(0)
    z_layout = zo_layout + zc_layout
    if lim is not None and lim["torque_rate"] is not None:
        from .limits import TAU_PREV

        z0, z_layout = np.concatenate([z0, np.zeros(nv)]), z_layout + [(TAU_PREV, nv)]
    return DiscreteController(fun, p0, z0, z_layout, pc_layout + po_layout, method, substeps, nq, nv,
                              measures_qd, design=design, f=f_fun, estimates=est_fun, limits=lim, nz_law=nz)


def _limited_function(lim, flags, ins, tau, z, z_next, tprev):
    """``controller_step`` with the safety layer: ``(tau, z_next, status)``, ``z`` extended by
    ``safety.tau_prev`` when rate limited (:mod:`workbench.codegen.limits`)."""
    from .limits import STATUS_BITS, finite_expr

    ok_z = finite_expr(z_next) if lim["nan_guard"] else ca.SX(1)
    if lim["nan_guard"] and z.numel():
        z_next = ca.if_else(ok_z, z_next, z)  # a non-finite update keeps the states
    guarded = ca.logic_not(ca.logic_and(flags["guard_ok"], ok_z))
    status = (STATUS_BITS["saturated"] * flags["saturated"] + STATUS_BITS["rate_limited"] * flags["rate_limited"]
              + STATUS_BITS["non_finite_guarded"] * guarded + STATUS_BITS["ramping"] * flags["ramping"])
    z_in = z if tprev is None else ca.vertcat(z, tprev)
    zn = z_next if tprev is None else ca.vertcat(z_next, tau)
    ins = list(ins)
    ins[7] = z_in
    return ca.Function("controller_step", ins, [tau, zn, status], list(STEP_INPUTS), list(STEP_OUTPUTS_LIMITED))
