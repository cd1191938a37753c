"""Peaking of the high-gain observer (4.42)-(4.44): closed-loop runs over ``eps`` and ``u_max``.

:func:`peaking_sweep` simulates the loop per ``(u_max, eps)`` and fits the peaks' exponents in
``eps`` (:func:`workbench.analysis.hinf.fit_exponent`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import WorkbenchError
from .hinf import fit_exponent
from .observer_linearisation import default_controller, reference_component, reference_point
from .stability import routh_hurwitz

__all__ = ["peaking_sweep"]


def _nv(robot):
    from ..model.robots import Robot, load_robot

    return (robot if isinstance(robot, Robot) else load_robot(robot)).nv


def _peaking_run(robot, controller, gains, u_max, horizon, dt, initial):
    """One run of :func:`peaking_sweep` without a scenario: ``controller`` + high-gain observer."""
    from ..components import observers as obs_lib
    from ..loop.designs import Design
    from ..sim.simulation import simulate

    g = {k: v for k, v in gains.items() if k != "kind"}
    d = Design(robot, controller or default_controller(), observer=obs_lib.high_gain(**g), reference=reference_component(),
               saturation=float(u_max), horizon=float(horizon), grid_step=dt, initial=initial, name="peaking")
    return simulate(d, backend="vm")


def peaking_sweep(robot, eps_values=(0.02, 0.01, 0.005), *, alpha=(2.0, 1.0), u_max_values=(0.0, 60.0),
                  horizon=0.5, x1hat_offset=0.05, scenario=None, controller=None):
    """Peaking of the HGO (4.42)-(4.44): peaks of the estimation error and of the torque versus eps.

    Each run is a closed loop (the scenario ``scenario`` if given, else ``controller`` -- default
    the library's computed torque -- on ``robot`` tracking the reference of
    :func:`reference_point` from its value at t = 0; no external force) with the
    workbench HGO ``[alpha1, alpha2, eps, u_max]``, the observer started with a position error
    ``x1hat(0) = q(0) + x1hat_offset`` (so ``eta1(0) = x1tilde(0)/eps`` is ``O(1/eps)``), over
    ``horizon`` seconds, on a grid of ``min(eps)/20``. A baseline run without the observer error
    gives the torque peak that is not due to peaking. Fitted exponents ``peak ~ eps^(-k)``; the
    theory predicts ``k = 1`` for ``x2 - x2hat`` (and, unsaturated, for the torque excess).

    Parameters
    ----------
    robot : str, pathlib.Path or Robot
        The robot (a known name, a URDF path or a loaded :class:`~workbench.Robot`); required.
    eps_values : sequence of float
        At least two ``eps > 0``.

    Returns
    -------
    dict
        ``rows`` (one per ``u_max`` and ``eps``) and ``fits`` per ``u_max``.
    """
    from ..sim.simulation import run_scenario

    eps_values = [float(e) for e in eps_values]
    if len(eps_values) < 2 or any(not math.isfinite(e) or e <= 0 for e in eps_values):
        raise WorkbenchError(f"peaking needs at least two eps values > 0, got {eps_values}")
    rname = robot if isinstance(robot, (str, Path)) else robot.name
    rh = routh_hurwitz(alpha)
    if not rh["hurwitz"]:
        raise WorkbenchError(f"alpha = {list(alpha)} fails the Hurwitz condition (need alpha1 > 0, alpha2 > 0)")
    dt = min(eps_values) / 20
    rows = []
    for um in u_max_values:
        for e in eps_values:
            gains = {"kind": "high_gain", "alpha1": float(alpha[0]), "alpha2": float(alpha[1]), "eps": e}
            kw = dict(backend="vm", robot=str(rname), horizon=float(horizon), grid_step=dt, observer=gains,
                      saturation={"u_max": float(um)}, disturbance={"amplitude": [0.0, 0.0, 0.0]})
            try:
                n_ = len(reference_point(1 if rname is None else _nv(rname), 0.0)[0])
                off = {"qhat_offset": [float(x1hat_offset)] * n_, "qdhat_offset": [0.0] * n_}
                zero = {"qhat_offset": [0.0] * n_, "qdhat_offset": [0.0] * n_}
                if scenario is not None:
                    r = run_scenario(scenario, initial=off, **kw)
                    b = run_scenario(scenario, initial=zero, **kw)
                else:
                    r, b = (_peaking_run(robot, controller, gains, um, horizon, dt, ini) for ini in (off, zero))
            except WorkbenchError as exc:
                raise WorkbenchError(f"peaking run eps={e:g}, u_max={um:g}: {exc}") from None
            x, xb = r.x, b.x
            rows.append({
                "u_max": float(um),
                "eps": e,
                "peak_velocity_estimation_error": float(np.abs(x["eqd"]).max()),
                "peak_position_estimation_error": float(np.abs(x["eq"]).max()),
                "peak_tau": float(np.abs(x["tau"]).max()),
                "peak_tau_commanded": float(np.abs(x["tau_c"]).max()),
                "peak_tau_baseline": float(np.abs(xb["tau"]).max()),
                "peak_tau_excess": float(np.abs(x["tau"] - xb["tau"]).max()),
                "peak_tracking_error": float(np.abs(x["e"]).max()),
                "saturated_fraction": float(r.summary["saturated_fraction"]),
                "t_of_peak_velocity_error": float(r.t[np.argmax(np.abs(x["eqd"]).max(axis=1))]),
            })
    fits = {}
    for um in u_max_values:
        sub = [r for r in rows if r["u_max"] == float(um)]
        es = [r["eps"] for r in sub]
        f = {}
        for key in ("peak_velocity_estimation_error", "peak_tau_commanded", "peak_tau_excess", "peak_tau"):
            vals = [r[key] for r in sub]
            if all(v > 0 for v in vals):
                f[key] = fit_exponent(es, vals)
        if um > 0:
            f["tau_within_u_max"] = bool(all(r["peak_tau"] <= um * (1 + 1e-12) for r in sub))
        fits[f"u_max={um:g}"] = f
    return {
        "scenario": scenario,
        "robot": str(rname),
        "alpha": [float(a) for a in alpha],
        "horizon": float(horizon),
        "grid_step": dt,
        "x1hat_offset": float(x1hat_offset),
        "theory": "(4.42)-(4.44): eta1(0) = x1tilde(0)/eps, the transient (1/eps) exp(-a t/eps) peaks x2tilde to O(1/eps), k = 1",
        "rows": rows,
        "fits": fits,
    }
