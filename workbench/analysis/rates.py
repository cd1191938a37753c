r"""Sample-rate limits, noise gain and linearization of a design's closed loop.

A robot runs the observer and the controller at a fixed period :math:`\Delta t`
(:mod:`workbench.codegen.discrete`). This module says which periods are stable and what the
continuous loop looks like to python-control.

The limits are computed here (:func:`rate_limits`); the linearization is in
:mod:`~workbench.analysis.loop_linearization`, the one-period maps in
:mod:`~workbench.analysis.sampled_maps` and the table and JSON of ``workbench design rate`` in
:mod:`~workbench.analysis.rate_report`; their public names are importable from here too. The
worst case over an identified region's robots is :mod:`~workbench.analysis.rates_region`.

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
  :func:`workbench.codegen.discrete.discretize` refuses ``zoh`` because the state equation is not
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
is fed the step's own torque, as :func:`workbench.codegen.discrete.discretize` does). Here :math:`A_p, B_p` are the plant's
Jacobians at a fixed torque (:math:`B_p = [0; M_\mathrm{true}(q)^{-1}]`), :math:`F, G` those
of :attr:`DiscreteController.f`. So ``closed_loop["zoh"]`` is finite in general: holding
the torque for a period destabilizes a loop at some period even when every update is exact.
(The plant is never integrated by the method: that would be a simulation, not a robot.)
Torque saturation is not in this map (actuator limits belong to the simulation; a step's
safety layer, :mod:`workbench.codegen.limits`, is inactive about the reference, except
``gravity = "robot"``, which ``limits=`` puts in: the torque is then
:math:`\tau_\ell - g(\hat q) + g(y)`).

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

import numpy as np

from ..errors import WorkbenchError
from .loop_linearization import linearize, linearizer, reference_state
from .rate_report import format_table, json_ready
from .sampled_maps import (METHODS, RK4_REAL_LIMIT, check_substeps, io_maps, loop_keep, loop_phi, neutral_keep,
                           observer_map, sampled_loop_map, stability_polynomial)

__all__ = [
    "rate_limits", "linearize", "reference_state", "observer_map", "sampled_loop_map",
    "stability_polynomial", "RHO_TOL", "DIGITS", "SCAN_PER_DECADE", "DEFAULT_SAMPLES", "DT_MAX",
    "RK4_REAL_LIMIT", "METHODS", "CONT_TOL", "check_rate", "format_table", "json_ready",
]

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


def _round(v):
    v = float(v)
    return v if not math.isfinite(v) or v == 0 else float(f"{v:.{DIGITS}g}")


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
        keep = neutral_keep(A)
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
        keep = loop_keep(lz, m)
        keep_d = loop_keep(lz, m, delay)
        lam = np.linalg.eigvals(m["J"][np.ix_(keep, keep)])
        big, ok = _decaying(lam)
        if not ok:
            return (float(m["t"]), float(np.max(lam.real)))
        if big == 0:
            return {k: math.inf for k in METHODS}
        res = {}
        for meth in METHODS:
            def rho(dts, meth=meth):
                P = loop_phi(lz, m, dts, meth, substeps, delay)[:, keep_d][:, :, keep_d]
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
            keep = neutral_keep(A, rows=[Fy], cols=[Ez])
            Phi, Gam = io_maps(meth, A, dt, substeps)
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


def rate_limits(design, rate=None, *, samples=None, substeps=1, delay=0, limits=None, overrides=None):
    r"""The largest stable period per method, of the observer and of the sampled-data loop.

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
    limits : dict, optional
        The step's safety layer (:mod:`workbench.codegen.limits`). About the reference its
        saturation, rate limit, ramp and NaN guard are inactive and change nothing; with
        ``gravity = "robot"`` the loop's torque is the command plus the robot's own gravity
        compensation at the reading, :math:`\tau_\ell - g(\hat q) + g(y)`, which differs from
        the law's with an observer.
    overrides : dict, optional
        Parameter values over the design's (``{block: {name: value}}``, as
        :meth:`workbench.Design.parameter_values`): e.g. ``{"plant": {"dpi": ...}}``, the plant of
        one robot drawn from an identified region (:mod:`workbench.analysis.rates_region`).

    Returns
    -------
    dict
        ``{"observer": {"euler": s, "rk4": s, "zoh": s}, "closed_loop": {...}, "at": {...},
        "samples": K, "substeps": N, "delay": d, "notes": [...]}`` (+ ``"rate"``, ``"noise_gain"``,
        ``"warnings"`` with ``rate``); periods in seconds, ``inf`` where every period is
        stable. Definitions: the module docstring.
    """
    r = check_rate(rate)
    substeps = check_substeps(substeps)
    if isinstance(delay, bool) or not isinstance(delay, (int, np.integer, float)) or delay != int(delay) or delay < 0:
        raise WorkbenchError(f"delay must be a whole number of samples >= 0, got {delay!r}")
    delay = int(delay)
    ts = _sample_times(design, samples)
    gravity = "model"
    if limits:
        from ..codegen.limits import resolve_limits

        lim = resolve_limits(limits, design.robot.nv, where=f"design {design.name}: ")
        gravity = lim["gravity"] if lim is not None else "model"
    lz = linearizer(design, gravity)
    if overrides:
        lz.p = design.parameter_values(overrides)  # re-read by the next linearizer() call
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
