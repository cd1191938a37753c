r"""Sample-rate limits, noise gain and linearization of a design's closed loop.

A robot runs the observer and the controller at a fixed period :math:`\Delta t`
(:mod:`workbench.discrete`). This module says which periods are stable and what the
continuous loop looks like to python-control.

**Reference state** :math:`x_r(t)` (:func:`reference_state`): the plant on the reference
(:math:`q = q_r(t),\ \dot q = \dot q_r(t)`), every observer state declared ``"q"``/``"qd"``
at the truth (estimates equal to the true state), every controller state at its true value
where the component declares one (``truth=``), else at the design's initial value.

**Observer limits** (``rate_limits()["observer"]``). The observer's error dynamics at
sample :math:`t_k` is the frozen matrix :math:`A_o = \partial \dot z_o / \partial z_o`
(the observer's own states, the measurement :math:`y` and the torque held, evaluated at
:math:`x_r(t_k)` with the controller's torque there). The one-period map of a method is
:math:`\Phi = R(\Delta t A_o)` with

* ``euler``: :math:`R(X) = I + X`;
* ``rk4``: :math:`R(X) = I + X + X^2/2 + X^3/6 + X^4/24` (``substeps`` N: :math:`R(X/N)^N`);
* ``zoh``: :math:`R(X) = e^{X}` (the exact discretization of the frozen error dynamics;
  stable for every period when :math:`A_o` is Hurwitz, reported ``inf``. Where
  :func:`workbench.discrete.discretize` refuses ``zoh`` because the state equation is not
  linear in ``z`` -- the CHGO, whose model term is nonlinear in :math:`\hat x_1` -- a note
  says so: the number is that of the frozen linearization, not of a step you can export).

Its spectral radius is :math:`\rho = \max_i |R(\Delta t\lambda_i)|` over the eigenvalues of
:math:`A_o` (the spectral mapping theorem: exact, no matrix powers of a stiff matrix).

**Closed-loop limits** (``rate_limits()["closed_loop"]``): the *sampled-data* loop as the
robot runs it, linearized about :math:`x_r(t_k)` and frozen: the plant exact and continuous
between samples with the torque held (zero-order hold),
:math:`\delta x_{p,k+1} = e^{A_p\Delta t}\delta x_{p,k} + \int_0^{\Delta t} e^{A_p s}ds\,B_p\,\delta\tau_k`,
and the observer and controller states stepped by the method with :math:`y_k = q_k`
(:math:`\dot y_k = \dot q_k`) and :math:`\tau_k` held,
:math:`\delta z_{k+1} = R(\Delta t F)\delta z_k + \Delta t\,S(\Delta t F)\,(G_y \delta y_k + G_\tau \delta\tau_k)`
(``euler``: :math:`S = I`; ``rk4``: :math:`S(X) = I + X/2 + X^2/6 + X^3/24`; ``zoh``:
:math:`R = e^X`, :math:`\Delta t\,S = \int_0^{\Delta t} e^{Fs}ds`), with
:math:`\delta\tau_k = T_z\delta z_k + T_y\delta y_k + T_{\dot y}\delta\dot y_k` the
linearized ``controller_step`` torque. With a delay of ``d`` samples (``delay=``) the state
carries the last ``d`` commanded torques :math:`b_j = \tau_{c,k-j}`: the plant takes
:math:`b_d`, :math:`b_1 \leftarrow \tau_{c,k}`, :math:`b_j \leftarrow b_{j-1}` (the observer
is fed the step's own torque, as :func:`workbench.discrete.discretize` does). Here :math:`A_p, B_p` are the plant's
Jacobians at a fixed torque (:math:`B_p = [0; M_\mathrm{true}(q)^{-1}]`), :math:`F, G` those
of :attr:`DiscreteController.f`. So ``closed_loop["zoh"]`` is finite in general: holding
the torque for a period destabilizes a loop at some period even when every update is exact.
(The plant is never integrated by the method: that would be a simulation, not a robot.)
Torque saturation is not in this map (the step has none; actuator limits belong to the
simulation).

**Largest stable period.** A sample's limit is the first :math:`\Delta t` at which
:math:`\rho(\Phi(\Delta t)) > 1 + 10^{-12}` (:data:`RHO_TOL`, a round-off margin): a
logarithmic scan (:data:`SCAN_PER_DECADE` points per decade from
:math:`10^{-6}/\max|\lambda|` up to :data:`DT_MAX` s) finds the first unstable point, then
bisection. Complex eigenvalues are handled by the moduli; a stable window narrower than one
scan step beyond the first crossing is not looked for (only the first crossing counts). The
limit is the minimum over the samples (``samples`` times evenly spread over the horizon,
default :data:`DEFAULT_SAMPLES`); it is rounded to :data:`DIGITS` significant digits, so it
does not depend on round-off. ``inf``: no crossing up to :data:`DT_MAX`.

*Neutral states* are taken out first: a state whose derivative does not depend (to first
order) on anything, or that nothing depends on, is an exact eigenvalue 1 of every map (an
adaptive law that is idle on the reference, for instance); it neither limits the period nor
is unstable. A sample at which the *continuous* linearization (what remains) is not
asymptotically stable (an eigenvalue with :math:`\mathrm{Re}\,\lambda > 10^{-9}\max|\lambda|`)
is left out of the minimum and counted in ``notes`` (there the discrete map is unstable at
every period for a reason that is not the sampling).

**Noise gain** (``rate_limits(rate=...)["noise_gain"]``, 1/s): the H2 (RMS) gain of the
discrete observer error map at :math:`\Delta t = 1/\mathrm{rate}` from white position noise
:math:`v_k` on :math:`y_k` (unit standard deviation per sample, independent per entry of
:math:`y`) to the velocity-estimate error :math:`\hat{\dot q}_k - \dot q_k`:
:math:`e_{k+1} = \Phi e_k + \Gamma v_k`, :math:`w_k = E_z e_k + E_y v_k`, with
:math:`\Gamma = \Delta t S(\Delta t A_o) \partial\dot z_o/\partial y` (the method's input
map), :math:`P = \Phi P \Phi^T + \Gamma\Gamma^T` (``scipy.linalg.solve_discrete_lyapunov``)
and :math:`\Sigma_w = E_z P E_z^T + E_y E_y^T`. The gain is
:math:`\max_{\text{joints}} \sqrt{\Sigma_{w,ii}}` (the worst joint's RMS velocity-estimate
error per unit of position-noise std), the maximum over the samples; ``inf`` where the map
is unstable at that rate. The torque is held known (the loop's own response to the noise
is not in it). ``None`` without an observer.

**Linearization** (:func:`linearize`): :math:`\dot{\delta x} = A\,\delta x + B\,d`,
:math:`A` = ``cl.jac`` at the state, :math:`d` a torque disturbance added to the plant's
torque (the observer does not see it: :math:`B = [0; M_\mathrm{true}^{-1}; 0]`), outputs the
configuration error :math:`q_r \ominus q` (nv, on the tangent space) and, with an observer,
the estimation errors :math:`q \ominus \hat q` and :math:`\dot q - \hat{\dot q}`; ``D = 0``.
"""
from __future__ import annotations

import math

import casadi as ca
import numpy as np

from ..errors import WorkbenchError

__all__ = ["rate_limits", "linearize", "reference_state", "observer_map", "sampled_loop_map", "stability_polynomial",
           "RHO_TOL", "DIGITS", "SCAN_PER_DECADE", "DEFAULT_SAMPLES", "DT_MAX", "RK4_REAL_LIMIT", "METHODS"]

METHODS = ("euler", "rk4", "zoh")
#: Round-off margin of the spectral-radius test: stable while rho <= 1 + RHO_TOL.
RHO_TOL = 1e-12
#: Significant digits of a reported period.
DIGITS = 6
#: Points per decade of the logarithmic scan before bisection.
SCAN_PER_DECADE = 20
#: Reference samples over the horizon (endpoints included).
DEFAULT_SAMPLES = 61
#: Largest period looked at (s); no crossing below it is reported as inf.
DT_MAX = 1e4
#: Relative tolerance on Re(lambda) of "the continuous linearization is asymptotically stable".
CONT_TOL = 1e-9
#: The real-axis RK4 stability limit: ``|R(-x)| = 1`` at ``x = RK4_REAL_LIMIT``.
RK4_REAL_LIMIT = 2.785293563405282


def _round(v):
    v = float(v)
    return v if not math.isfinite(v) or v == 0 else float(f"{v:.{DIGITS}g}")


def _check_method(method):
    if method not in METHODS:
        raise WorkbenchError(f"unknown step method {method!r}; known: {', '.join(METHODS)}")


def _check_substeps(substeps):
    if isinstance(substeps, bool) or not isinstance(substeps, (int, np.integer)) or substeps < 1:
        raise WorkbenchError(f"substeps must be a whole number >= 1, got {substeps!r}")
    return int(substeps)


def stability_polynomial(method, X, substeps=1):
    """``R(X)`` of a method (module docstring) for a scalar, a vector of scalars or a square matrix."""
    _check_method(method)
    X = np.asarray(X)
    if X.ndim == 2 and X.shape[0] == X.shape[1] and X.shape[0] > 0:
        n = X.shape[0]
        eye = np.eye(n)
        if method == "euler":
            return eye + X
        if method == "zoh":
            import scipy.linalg as sla

            return sla.expm(X)
        H = X / substeps
        R = eye + H @ (eye + H @ (eye / 2 + H @ (eye / 6 + H / 24)))
        return np.linalg.matrix_power(R, substeps)
    if method == "euler":
        return 1 + X
    if method == "zoh":
        return np.exp(X)
    H = X / substeps
    return (1 + H * (1 + H * (0.5 + H * (1 / 6 + H / 24)))) ** substeps


# ---------------------------------------------------------------------------
class _Linearizer:
    """The casadi Jacobian Functions of one design (built once per design object)."""

    def __init__(self, design):
        from ..closed_loop import true_model

        self.design = design
        cl = self.cl = design.closed_loop()
        dc = self.dc = design.discretize("euler")
        self.p = design.parameter_values()
        self.pz = dc.p0
        robot = cl.robot
        self.nq, self.nv, self.nz = robot.nq, robot.nv, dc.nz
        self.nzo = sum(s for k, s in dc.z_layout[: len(cl.components["observer"].state_layout)]) \
            if "observer" in cl.components else 0
        lay = [k for k, _ in cl.state_layout]
        want = ["q", "qd"] + [k for k, _ in dc.z_layout]
        if lay != want:
            raise WorkbenchError(f"design {design.name}: rate limits need the closed-loop state (q, qd, observer, "
                                 f"controller states); this one also has {', '.join(k for k in lay if k not in want)}")
        self.npl = self.nq + self.nv
        names = cl.outputs.name_out()
        self.ix = {k: names.index(k) for k in ("tau", "qr", "qrd", "qrdd", "qhat", "qdhat")}
        # the design's Jacobians
        f = dc.f
        t, z = ca.SX.sym("t"), ca.SX.sym("z", self.nz)
        y, yd, tau = ca.SX.sym("y", self.nq), ca.SX.sym("yd", self.nv), ca.SX.sym("tau", self.nv)
        qr, qrd, qrdd = ca.SX.sym("qr", self.nq), ca.SX.sym("qrd", self.nv), ca.SX.sym("qrdd", self.nv)
        pz = ca.SX.sym("p", dc.p0.size)
        zd = f(t, z, y, yd, tau, qr, qrd, qrdd, pz)
        self.f_jac = ca.Function("f_jac", [t, z, y, yd, tau, qr, qrd, qrdd, pz],
                                 [ca.jacobian(zd, v) for v in (z, y, yd, tau)])
        tk = dc.function(0.0, t, y, yd, qr, qrd, qrdd, z, pz)[0]
        self.tau_jac = ca.Function("tau_jac", [t, y, yd, qr, qrd, qrdd, z, pz],
                                   [ca.jacobian(tk, v) for v in (z, y, yd)])
        qc, qdc = dc.estimates(t, z, y, yd, pz)
        self.est_jac = ca.Function("est_jac", [t, z, y, yd, pz], [ca.jacobian(qdc, z), ca.jacobian(qdc, y)])
        X, P = ca.SX.sym("x", cl.nx), ca.SX.sym("p", cl.np)
        tau_cl = cl.outputs(t, X, P)[self.ix["tau"]]
        self.tau_x = ca.Function("tau_x", [t, X, P], [ca.jacobian(tau_cl, X)])
        sl = cl.param_slices()
        q = ca.SX.sym("q", self.nq)
        theta = P[sl["plant.theta"]]
        payload = P[sl["plant.payload"]] if "plant.payload" in sl else None
        M, _ = true_model(robot, theta, payload)
        self.M_true = ca.Function("M_true", [q, P], [M(q)])
        # the estimation and configuration errors as functions of x (linearize)
        from ..closed_loop import difference

        o = cl.outputs(t, X, P)
        xs = {k: X[s] for k, s in cl.state_slices().items()}
        err = [difference(robot, xs["q"], o[self.ix["qr"]])]
        if "observer" in cl.components:
            err += [difference(robot, o[self.ix["qhat"]], xs["q"]), xs["qd"] - o[self.ix["qdhat"]]]
        self.err_jac = ca.Function("err_jac", [t, X, P], [ca.jacobian(ca.vertcat(*err), X)])

    # ------------------------------------------------------------------
    def reference(self, t):
        o = self.cl.outputs(t, np.zeros(self.cl.nx), self.p)
        return tuple(np.asarray(o[self.ix[k]], dtype=float).ravel() for k in ("qr", "qrd", "qrdd"))

    def reference_state(self, t):
        cl, d = self.cl, self.design
        qr, qrd, _ = self.reference(t)
        states = {k: v for k, v in d.initial.items() if not k.endswith("_offset")}
        vals = cl.unpack_params(self.p)
        rc = cl.components["controller"]
        if rc.component.truth is not None:
            states.update({k: v for k, v in rc.component.truth(d.robot, vals["plant"]).items()
                           if k in dict(rc.state_layout)})
        return cl.initial_state(qr, qrd, states, where=f"design {d.name}: reference state")

    def at(self, t, x=None):
        """Every matrix of the frozen linearization at sample ``t`` (about ``x``, default x_r(t))."""
        x = self.reference_state(t) if x is None else np.asarray(x, dtype=float)
        qr, qrd, qrdd = self.reference(t)
        npl = self.npl
        q, qd, z = x[: self.nq], x[self.nq : npl], x[npl:]
        J = np.asarray(self.cl.jac(t, x, self.p))
        Tx = np.asarray(self.tau_x(t, x, self.p))
        tau = np.asarray(self.cl.outputs(t, x, self.p)[self.ix["tau"]]).ravel()
        Minv = np.linalg.inv(np.asarray(self.M_true(q, self.p)))
        Bp = np.vstack([np.zeros((self.nq, self.nv)), Minv])
        Ap = J[:npl, :npl] - Bp @ Tx[:, :npl]
        Fz, Fy, Fyd, Ft = (np.asarray(m) for m in self.f_jac(t, z, q, qd, tau, qr, qrd, qrdd, self.pz))
        Tz, Ty, Tyd = (np.asarray(m) for m in self.tau_jac(t, q, qd, qr, qrd, qrdd, z, self.pz))
        Ez, Ey = (np.asarray(m) for m in self.est_jac(t, z, q, qd, self.pz))
        return dict(t=t, x=x, J=J, Ap=Ap, Bp=Bp, Fz=Fz, Fy=Fy, Fyd=Fyd, Ft=Ft, Tz=Tz, Ty=Ty, Tyd=Tyd, Ez=Ez, Ey=Ey)


def _lin(design):
    """The design's :class:`_Linearizer` (rebuilt when its closed loop changed; parameters
    always re-read, so a changed ``design.params`` is seen)."""
    lz = getattr(design, "_rates_linearizer", None)
    if lz is None or lz.cl is not design.closed_loop():
        lz = _Linearizer(design)
        design._rates_linearizer = lz
    else:
        lz.p = design.parameter_values()
        lz.pz = np.concatenate([lz.cl.block_vector("controller", lz.p)]
                               + ([lz.cl.block_vector("observer", lz.p)] if "observer" in lz.cl.components else []))
    return lz


def reference_state(design, t):
    """The closed-loop state ``x_r(t)`` about which the loop is linearized (module docstring)."""
    return _lin(design).reference_state(float(t))


# ---------------------------------------------------------------------------
def _neutral_keep(S, rows=(), cols=()):
    """Indices of the ``n`` states of ``S`` (n x n) left once neutral states are removed.

    State ``i`` is neutral when its row of ``S`` (over the states kept) and of every ``rows``
    matrix (n x m, its other inputs) is zero -- it does not move -- or when its column of ``S``
    and of every ``cols`` matrix (k x n, what else reads it) is zero -- nothing reads it. Such a
    state is an exact eigenvalue 1 of every one-period map (block-triangular deflation);
    removal is repeated until none is left."""
    n = S.shape[0]
    keep = list(range(n))
    mats = [S] + [np.asarray(m) for m in rows] + [np.asarray(m) for m in cols]
    scale = max([0.0] + [float(np.max(np.abs(m))) for m in mats if m.size])
    tol = 1e-14 * scale
    changed = True
    while changed:
        changed = False
        for i in list(keep):
            row0 = np.all(np.abs(S[i, keep]) <= tol) and all(np.all(np.abs(m[i, :]) <= tol) for m in rows)
            col0 = np.all(np.abs(S[keep, i]) <= tol) and all(np.all(np.abs(m[:, i]) <= tol) for m in cols)
            if row0 or col0:
                keep.remove(i)
                changed = True
    return keep


def _expm(X):
    """``exp`` of a stack of square matrices ``(K, n, n)``: scaling and squaring of a degree-16
    Taylor polynomial after scaling to a norm <= 1/2 (relative truncation error < 1e-19), all
    the stack at once (scipy's expm loops over a stack in Python)."""
    X = np.asarray(X, dtype=float)
    K, n = X.shape[0], X.shape[-1]
    if n == 0:
        return X.copy()
    nrm = np.max(np.sum(np.abs(X), axis=1), axis=1)  # 1-norm of each
    s = np.where(nrm > 0.5, np.ceil(np.log2(np.maximum(nrm, 1e-300) / 0.5)), 0).astype(int)
    s = np.minimum(s, 1100)
    Y = X / (2.0 ** s)[:, None, None]
    eye = np.eye(n)
    E = eye + Y / 16
    for k in range(15, 0, -1):
        E = eye + (Y @ E) / k
    with np.errstate(over="ignore", invalid="ignore"):
        for j in range(int(s.max()) if K else 0):
            sq = (s > j)
            E[sq] = E[sq] @ E[sq]
    return E


def _io_maps(method, F, dts, substeps):
    """``(Phi, Gamma)`` of ``z' = F z + u`` (``u`` held) over each period of ``dts`` by the
    method, stacked ``(K, n, n)``."""
    dts = np.atleast_1d(np.asarray(dts, dtype=float))
    n, K = F.shape[0], dts.size
    eye = np.eye(n)
    if method == "euler":
        return eye + dts[:, None, None] * F, dts[:, None, None] * eye
    if method == "zoh":
        aug = np.block([[F, eye], [np.zeros((n, 2 * n))]])
        W = _expm(dts[:, None, None] * aug)
        return W[:, :n, :n], W[:, :n, n:]
    h = dts[:, None, None] / substeps
    H = h * F
    S = h * (eye + H @ (eye / 2 + H @ (eye / 6 + H / 24)))
    R = eye + H @ (eye + H @ (eye / 2 + H @ (eye / 6 + H / 24)))
    Phi, Gam = np.broadcast_to(eye, (K, n, n)).copy(), np.zeros((K, n, n))
    for _ in range(substeps):
        Gam = R @ Gam + S
        Phi = R @ Phi
    return Phi, Gam


def observer_map(design, t, dt, method="euler", *, substeps=1):
    """The frozen one-period observer error map at sample ``t``: ``(Phi, Gamma, E_z, E_y)``.

    ``e_{k+1} = Phi e_k + Gamma v_k`` (``v`` position noise on ``y``), velocity-estimate error
    ``w_k = E_z e_k + E_y v_k`` (module docstring). Raises without an observer."""
    _check_method(method)
    lz = _lin(design)
    if lz.nzo == 0:
        raise WorkbenchError(f"design {design.name} has no observer")
    m = lz.at(float(t))
    no = lz.nzo
    Phi, Gam = _io_maps(method, m["Fz"][:no, :no], float(dt), _check_substeps(substeps))
    return Phi[0], Gam[0] @ m["Fy"][:no, :], m["Ez"][:, :no], m["Ey"]


def sampled_loop_map(design, t, dt, method="euler", *, substeps=1, delay=0):
    """The frozen one-period map of the sampled-data loop at sample ``t`` over ``(q, qd, z)``,
    then with ``delay = d`` the last ``d`` commanded torques, newest first (module docstring)."""
    _check_method(method)
    lz = _lin(design)
    return _loop_phi(lz, lz.at(float(t)), float(dt), method, _check_substeps(substeps), int(delay))[0]


def _loop_phi(lz, m, dts, method, substeps, delay=0):
    """The sampled-data one-period maps for the periods ``dts``, stacked ``(K, ns, ns)``; with
    ``delay = d`` the state carries the last ``d`` commanded torques (module docstring)."""
    dts = np.atleast_1d(np.asarray(dts, dtype=float))
    npl, nz = lz.npl, lz.nz
    Ap, Bp = m["Ap"], m["Bp"]
    nv = Bp.shape[1]
    cache = m.setdefault("_plant_zoh", {})  # the plant's map does not depend on the method
    miss = [d for d in dict.fromkeys(dts.tolist()) if d not in cache]
    if miss:
        aug = np.block([[Ap, Bp], [np.zeros((nv, npl + nv))]])
        W = _expm(np.asarray(miss)[:, None, None] * aug)
        for d, w in zip(miss, W):
            cache[d] = w
    W = np.stack([cache[d] for d in dts.tolist()])
    Ad, Bd = W[:, :npl, :npl], W[:, :npl, npl:]
    Mt = np.hstack([m["Ty"], m["Tyd"], m["Tz"]])  # delta tau over (q, qd, z)
    K, nb = dts.size, nv * delay
    if delay:  # the plant takes the torque commanded d samples ago (the last buffer block)
        top = np.concatenate([Ad, np.zeros((K, npl, nz + nb - nv)), Bd], axis=2)
    else:
        top = np.concatenate([Ad, np.zeros((K, npl, nz))], axis=2) + Bd @ Mt
    rows = [top]
    if nz:
        Phiz, Gam = _io_maps(method, m["Fz"], dts, substeps)
        U = np.hstack([m["Fy"], m["Fyd"], np.zeros((nz, nz))]) + m["Ft"] @ Mt  # the step's own torque
        bot = Gam @ U + np.concatenate([np.zeros((K, nz, npl)), Phiz], axis=2)
        rows.append(np.concatenate([bot, np.zeros((K, nz, nb))], axis=2))
    if delay:  # buffer: b_1' = tau_c,k = Mt (q, qd, z); b_j' = b_{j-1}
        shift = np.zeros((nb, npl + nz + nb))
        shift[:nv, : npl + nz] = Mt
        for j in range(1, delay):
            shift[j * nv : (j + 1) * nv, npl + nz + (j - 1) * nv : npl + nz + j * nv] = np.eye(nv)
        rows.append(np.broadcast_to(shift, (K, nb, npl + nz + nb)))
    return np.concatenate(rows, axis=1) if len(rows) > 1 else top


def _loop_keep(lz, m, delay=0):
    """Loop states left after neutral controller/observer states are removed (plant states and the
    delay buffer stay)."""
    nz, npl = lz.nz, lz.npl
    buf = list(range(npl + nz, npl + nz + delay * lz.nv))
    if nz == 0:
        return list(range(npl)) + buf
    keep_z = _neutral_keep(m["Fz"], rows=[m["Fy"], m["Fyd"], m["Ft"]], cols=[m["Tz"]])
    return list(range(npl)) + [npl + i for i in keep_z] + buf


# ---------------------------------------------------------------------------
def _first_crossing(rho, lo, hi, best=math.inf):
    """First period in ``[lo, hi]`` with ``rho > 1 + RHO_TOL`` (``rho`` maps an array of
    periods to their spectral radii): a logarithmic scan, then bisection to a relative
    1e-10. ``inf`` when there is none; ``0.0`` when ``lo`` is already unstable. The bisection
    stops early once the crossing is known to lie above ``best`` (it cannot lower a minimum)."""
    n = int(math.ceil(SCAN_PER_DECADE * math.log10(hi / lo))) if hi > lo else 0
    grid = lo * 10.0 ** (np.arange(0, n + 1) / SCAN_PER_DECADE)
    j = None
    for k0 in range(0, grid.size, SCAN_PER_DECADE):  # a decade at a time: stop at the first unstable point
        with np.errstate(all="ignore"):
            bad = np.nonzero(~(rho(grid[k0 : k0 + SCAN_PER_DECADE]) <= 1 + RHO_TOL))[0]  # nan counts as unstable
        if bad.size:
            j = k0 + int(bad[0])
            break
    if j is None:
        return math.inf
    if j == 0:
        return 0.0
    a, b = grid[j - 1], grid[j]
    for _ in range(200):
        if b - a <= 1e-10 * b or a >= best:
            break
        c = 0.5 * (a + b)
        with np.errstate(all="ignore"):
            unstable = not rho(np.array([c]))[0] <= 1 + RHO_TOL
        if unstable:
            b = c
        else:
            a = c
    return 0.5 * (a + b)


def _decaying(lam):
    """``(max |lambda|, True)`` when every eigenvalue decays (within CONT_TOL), else ``(., False)``."""
    big = float(np.max(np.abs(lam))) if lam.size else 0.0
    return big, bool(lam.size == 0 or np.max(lam.real) <= CONT_TOL * big)


def _min_over_samples(per_sample, mats, what, notes):
    """``(limits, times)`` from ``per_sample(m, cap) -> {method: dt}`` (None: sample left out)."""
    out = {k: math.inf for k in METHODS}
    at = {k: None for k in METHODS}
    skipped = []
    for m in mats:
        res = per_sample(m, out)
        if isinstance(res, tuple):  # (t, max Re lambda): not asymptotically stable in continuous time
            skipped.append(res)
            continue
        for meth, dt in res.items():
            if dt < out[meth]:
                out[meth], at[meth] = dt, float(m["t"])
    if skipped:
        tw, rw = max(skipped, key=lambda s: s[1])
        notes.append(f"{what}: the continuous linearization is not asymptotically stable at {len(skipped)} of "
                     f"{len(mats)} samples (max Re lambda = {rw:.4g} 1/s at t = {tw:.4g} s); those samples are left out")
    return {k: _round(v) for k, v in out.items()}, at


def _cap(out, meth):
    return min(DT_MAX, 1.5 * out[meth]) if math.isfinite(out[meth]) else DT_MAX


def _observer_limits(lz, mats, substeps, notes):
    if lz.nzo == 0:
        notes.append("no observer: nothing to limit (inf)")
        return {k: math.inf for k in METHODS}, {k: None for k in METHODS}
    no = lz.nzo

    def per_sample(m, out):
        A = m["Fz"][:no, :no]
        keep = _neutral_keep(A)
        lam = np.linalg.eigvals(A[np.ix_(keep, keep)]) if keep else np.zeros(0, complex)
        big, ok = _decaying(lam)
        if not ok:
            return (float(m["t"]), float(np.max(lam.real)))
        res = {"zoh": math.inf}  # |exp(dt lambda)| = exp(dt Re lambda) <= 1 for every dt
        for meth in ("euler", "rk4"):
            if big == 0:
                res[meth] = math.inf
                continue

            def rho(dts, meth=meth):
                return np.max(np.abs(stability_polynomial(meth, np.outer(dts, lam), substeps)), axis=1)

            res[meth] = _first_crossing(rho, 1e-6 / big, _cap(out, meth), out[meth])
        return res

    return _min_over_samples(per_sample, mats, "observer", notes)


def _loop_limits(lz, mats, substeps, notes, delay=0):
    def per_sample(m, out):
        keep = _loop_keep(lz, m)
        keep_d = _loop_keep(lz, m, delay)
        lam = np.linalg.eigvals(m["J"][np.ix_(keep, keep)])
        big, ok = _decaying(lam)
        if not ok:
            return (float(m["t"]), float(np.max(lam.real)))
        if big == 0:
            return {k: math.inf for k in METHODS}
        res = {}
        for meth in METHODS:
            def rho(dts, meth=meth):
                P = _loop_phi(lz, m, dts, meth, substeps, delay)[:, keep_d][:, :, keep_d]
                fin = np.all(np.isfinite(P), axis=(1, 2))
                r = np.full(dts.size, np.inf)
                if np.any(fin):
                    r[fin] = np.max(np.abs(np.linalg.eigvals(P[fin])), axis=1)
                return r

            res[meth] = _first_crossing(rho, 1e-6 / big, _cap(out, meth), out[meth])
        return res

    return _min_over_samples(per_sample, mats, "closed loop", notes)


def _noise_gain(lz, mats, dt, substeps):
    import scipy.linalg as sla

    if lz.nzo == 0:
        return None
    no = lz.nzo
    out = {}
    for meth in METHODS:
        worst = 0.0
        for m in mats:
            A, Fy, Ez = m["Fz"][:no, :no], m["Fy"][:no, :], m["Ez"][:, :no]
            keep = _neutral_keep(A, rows=[Fy], cols=[Ez])
            Phi, Gam = _io_maps(meth, A, dt, substeps)
            Phi, G = Phi[0][np.ix_(keep, keep)], (Gam[0] @ Fy)[keep, :]
            if keep and float(np.max(np.abs(np.linalg.eigvals(Phi)))) > 1 + RHO_TOL:
                worst = math.inf
                break
            P = sla.solve_discrete_lyapunov(Phi, G @ G.T) if keep else np.zeros((0, 0))
            E = Ez[:, keep]
            S = E @ P @ E.T + m["Ey"] @ m["Ey"].T
            worst = max(worst, float(np.sqrt(np.max(np.diag(S)))))
        out[meth] = _round(worst)
    return out


def _sample_times(design, samples):
    if samples is None:
        samples = DEFAULT_SAMPLES
    if isinstance(samples, (int, np.integer)) and not isinstance(samples, bool):
        if samples < 1:
            raise WorkbenchError(f"samples must be >= 1, got {samples}")
        return np.linspace(0.0, float(design.horizon), int(samples)) if samples > 1 else np.zeros(1)
    ts = np.atleast_1d(np.asarray(samples, dtype=float))
    if ts.size == 0 or not np.all(np.isfinite(ts)):
        raise WorkbenchError("samples must be a count or finite times")
    return ts


def check_rate(rate):
    """A sample rate (Hz) as a float, or a WorkbenchError (<= 0, NaN, inf, not a number)."""
    if rate is None:
        return None
    try:
        r = float(rate)
    except (TypeError, ValueError):
        raise WorkbenchError(f"rate must be a number (Hz), got {rate!r}") from None
    if isinstance(rate, bool) or not (math.isfinite(r) and r > 0):
        raise WorkbenchError(f"rate must be > 0 and finite (Hz), got {rate!r}")
    return r


def rate_limits(design, rate=None, *, samples=None, substeps=1, delay=0):
    """The largest stable period per method, of the observer and of the sampled-data loop.

    Parameters
    ----------
    design : workbench.Design
    rate : float, optional
        A sample rate (Hz): adds ``"noise_gain"`` (and ``"warnings"`` for the methods
        unstable at it).
    samples : int or array_like, optional
        Reference samples: a count over ``[0, horizon]`` (default :data:`DEFAULT_SAMPLES`) or times.
    substeps : int
        RK4 steps per period (``rk4`` only).
    delay : int
        Computation delay in whole samples (the torque computed at :math:`t_k` applied from
        :math:`t_{k+d}`, as ``sampling.delay``): the closed-loop map carries the last ``d``
        commanded torques. The observer's limits do not depend on it.

    Returns
    -------
    dict
        ``{"observer": {"euler": s, "rk4": s, "zoh": s}, "closed_loop": {...}, "at": {...},
        "samples": K, "substeps": N, "delay": d, "notes": [...]}`` (+ ``"rate"``, ``"noise_gain"``,
        ``"warnings"`` with ``rate``); periods in seconds, ``inf`` where every period is
        stable. Definitions: the module docstring.
    """
    r = check_rate(rate)
    substeps = _check_substeps(substeps)
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer, float)) or delay != int(delay) or delay < 0:
        raise WorkbenchError(f"delay must be a whole number of samples >= 0, got {delay!r}")
    delay = int(delay)
    ts = _sample_times(design, samples)
    lz = _lin(design)
    mats = [lz.at(float(t)) for t in ts]
    notes = []
    if lz.nz:
        from ..codegen.discrete import discretize

        try:
            discretize(design, "zoh")
        except WorkbenchError:
            notes.append("zoh: the step method 'zoh' is refused for this design (its state equation is not linear "
                         "in z); the zoh columns are those of the exact discretization of the frozen linearization")
    obs, at_o = _observer_limits(lz, mats, substeps, notes)
    loop, at_l = _loop_limits(lz, mats, substeps, notes, delay)
    out = {"observer": obs, "closed_loop": loop, "at": {"observer": at_o, "closed_loop": at_l},
           "samples": int(ts.size), "substeps": substeps, "delay": delay, "notes": notes}
    if r is not None:
        dt = 1.0 / r
        out["rate"] = r
        out["noise_gain"] = _noise_gain(lz, mats, dt, substeps)
        warn = []
        for part, vals in (("observer", obs), ("closed loop", loop)):
            for meth, lim in vals.items():
                if dt > lim:
                    warn.append(f"at {r:g} Hz (dt = {dt:.6g} s) the {meth} {part} is unstable: "
                                f"the largest stable period is {lim:.6g} s ({1 / lim:.6g} Hz)" if lim > 0 else
                                f"at {r:g} Hz the {meth} {part} is unstable at every period")
        out["warnings"] = warn
    return out


# ---------------------------------------------------------------------------
def _names(base, size):
    return [base] if size == 1 else [f"{base}[{i}]" for i in range(size)]


def linearize(design, t=0.0, x=None):
    """The continuous closed loop linearized about ``x`` (default the reference state
    ``x_r(t)``) as a ``control.StateSpace`` (module docstring).

    Inputs ``tau_d[i]`` (a torque disturbance, nv), outputs ``e_q[i]`` (``qr (-) q``) and, with
    an observer, ``e_qhat[i]`` (``q (-) qhat``) and ``e_qdhat[i]`` (``qd - qdhat``); states
    named after the closed loop's state layout.
    """
    import control

    try:
        t = float(t)
    except (TypeError, ValueError):
        raise WorkbenchError(f"t must be a number, got {t!r}") from None
    if not math.isfinite(t):
        raise WorkbenchError(f"t must be finite, got {t}")
    lz = _lin(design)
    cl = lz.cl
    if x is None:
        x = lz.reference_state(t)
    else:
        x = np.asarray(x, dtype=float).ravel()
        if x.size != cl.nx or not np.all(np.isfinite(x)):
            raise WorkbenchError(f"x must be {cl.nx} finite numbers (the closed-loop state), got {x.size}")
    A = np.asarray(cl.jac(t, x, lz.p))
    nv, nq = lz.nv, lz.nq
    Minv = np.linalg.inv(np.asarray(lz.M_true(x[:nq], lz.p)))
    B = np.zeros((cl.nx, nv))
    B[nq : nq + nv, :] = Minv
    C = np.asarray(lz.err_jac(t, x, lz.p))
    D = np.zeros((C.shape[0], nv))
    outs = _names("e_q", nv)
    if "observer" in cl.components:
        outs += _names("e_qhat", nv) + _names("e_qdhat", nv)
    states = [s for k, n in cl.state_layout for s in _names(k, n)]
    return control.ss(A, B, C, D, inputs=_names("tau_d", nv), outputs=outs, states=states,
                      name=f"{design.name}_linearized")


# ---------------------------------------------------------------------------
def design_of(design_file=None, scenario=None):
    """The :class:`~workbench.Design` of ``--design FILE`` or ``--scenario NAME`` (exactly one)."""
    if bool(design_file) == bool(scenario):
        raise WorkbenchError("give one of --design FILE or --scenario NAME")
    if design_file:
        from ..designs import load_design

        return load_design(design_file)
    from .. import scenarios as scn
    from ..designs import design_from_scenario

    if scn.runner_of(scenario) is not None:
        raise WorkbenchError(f"scenario {scenario}: it has its own runner (not one closed-loop design); "
                             "rate limits are for closed-loop designs")
    return design_from_scenario(scn.validate(scn.load_scenario(scenario)))


def _fmt_dt(v):
    if v is None:
        return "-"
    if not math.isfinite(v):
        return "inf (every period)"
    if v == 0:
        return "0 (no period)"
    return f"{v:.6g} s ({1 / v:.4g} Hz)"


def format_table(design, res):
    """The text table of :func:`rate_limits`'s result."""
    lines = [f"largest stable period of design {design.name} ({res['samples']} reference samples over "
             f"0..{design.horizon:g} s; rk4 with {res['substeps']} step(s) per period"
             + (f"; closed loop with a delay of {res['delay']} sample(s)" if res.get("delay") else "") + ")"]
    w = max(len(_fmt_dt(v)) for part in ("observer", "closed_loop") for v in res[part].values())
    w = max(w, 6)
    lines.append(f"  {'':<12}" + "".join(f"  {m:<{w}}" for m in METHODS))
    for part, label in (("observer", "observer"), ("closed_loop", "closed loop")):
        lines.append(f"  {label:<12}" + "".join(f"  {_fmt_dt(res[part][m]):<{w}}" for m in METHODS))
    if "rate" in res:
        ng = res.get("noise_gain")
        if ng is None:
            lines.append(f"noise gain at {res['rate']:g} Hz: none (no observer)")
        else:
            lines.append(f"noise gain at {res['rate']:g} Hz (RMS velocity-estimate error per unit position-noise std, 1/s): "
                         + ", ".join(f"{m} {ng[m]:.6g}" for m in METHODS))
        for wline in res.get("warnings", []):
            lines.append("warning: " + wline)
    for n in res.get("notes", []):
        lines.append("note: " + n)
    return "\n".join(lines)


def json_ready(res):
    """The result with inf/nan as strings (strict JSON)."""
    if isinstance(res, float) and not math.isfinite(res):
        return "inf" if res > 0 else ("-inf" if res < 0 else "nan")
    if isinstance(res, dict):
        return {k: json_ready(v) for k, v in res.items()}
    if isinstance(res, (list, tuple)):
        return [json_ready(v) for v in res]
    return res
