r"""Running the chapter-5 observers at a real rate (issue 19, part 4).

The observers of chapter 5 -- the CHGO (5.28)-(5.29) as printed, the TVHGO (5.28)-(5.29)
with the gains (5.40), and the workbench's own position-only HGO -- on the case-4 scenarios
(``ch5-chgo-case4``, ``ch5-tvhgo-case4``, ``ch5-hgo-case4``), as a robot would run them:

* the largest stable period per step method (``euler``, ``rk4``, ``zoh``) of the observer
  and of the sampled-data loop, and the noise gain at each rate
  (:func:`workbench.analysis.rates.rate_limits`, over the scenario's whole horizon);
* sampled-data runs (:func:`workbench.simulate` with ``sampling=``/``sensor=``) at
  :data:`RATES` with the step method :data:`METHOD`, with 17-bit encoders and with small
  seeded position noise, over :data:`HORIZON` s, against the continuous run over the same
  horizon.

:func:`study` returns the numbers (rounded to the digits the computations determine:
:data:`ERR_DIGITS` for errors of runs, the rates module's own digits for periods);
the report section is ``rates_section`` of ``sections/rates.py``.
"""
from __future__ import annotations

import math
import re
import warnings

import numpy as np

__all__ = ["OBSERVERS", "RATES", "QUICK_RATES", "SENSORS", "METHOD", "HORIZON", "QUICK_SAMPLES", "study", "design",
           "sensor_label", "round_sig", "rate_key", "hgo_figure", "mujoco_comparison"]

#: (key, scenario, label): the observers studied, each on its case-4 scenario.
OBSERVERS = (
    ("chgo", "ch5-chgo-case4", "CHGO (5.28)-(5.29) as printed"),
    ("tvhgo", "ch5-tvhgo-case4", "TVHGO (5.28)-(5.29) with (5.40)"),
    ("hgo", "ch5-hgo-case4", "workbench HGO (position only)"),
)
#: Sample rates of the runs (Hz); ``--quick``: the first only.
RATES = (1000.0, 10000.0)
QUICK_RATES = (1000.0,)
#: The step method of the sampled runs.
METHOD = "rk4"
#: Horizon of the continuous and sampled runs (s).
HORIZON = 2.0
#: The sensors of the sampled runs: 17-bit encoders, or exact positions plus seeded Gaussian noise.
SENSORS = (
    ("encoders", {"encoder_counts": 2 ** 17}),
    ("noise", {"noise_std": 1e-5, "seed": 19}),
)
#: Reference samples of rate_limits (None: the rates module's default); ``--quick``: fewer.
SAMPLES, QUICK_SAMPLES = None, 21
#: Significant digits of the errors of a run (CVODES tolerances and round-off decide the rest).
ERR_DIGITS = 4
#: Significant digits of the periods and noise gains reported (rate_limits gives 6; 4 are
#: far from any round-off of its eigenvalues and matrix exponentials).
PERIOD_DIGITS = 4
#: Estimation errors below this (rad, rad/s) are round-off: reported as "< FLOOR".
FLOOR = 1e-12

_CACHE = {}


def round_sig(x, digits=ERR_DIGITS):
    """``x`` to ``digits`` significant digits (None for NaN; inf kept)."""
    x = float(x)
    if math.isnan(x):
        return None
    if not math.isfinite(x) or x == 0:
        return x
    return float(f"{x:.{digits}g}")


def sensor_label(sensor):
    """'17-bit encoders' / 'position noise 1e-05 rad (seed 19)', from the settings themselves."""
    parts = []
    if sensor.get("encoder_counts"):
        n = int(sensor["encoder_counts"])
        bits = math.log2(n)
        parts.append(f"{int(bits)}-bit encoders" if bits == int(bits) else f"{n} counts/rev encoders")
    if sensor.get("noise_std"):
        parts.append(f"position noise {sensor['noise_std']:g} rad (seed {sensor.get('seed', 0)})")
    return ", ".join(parts) or "exact"


def design(scenario):
    """A fresh :class:`workbench.Design` of a khan2015 scenario."""
    from workbench.loop import scenarios as scn
    from workbench.loop.designs import design_from_scenario

    return design_from_scenario(scn.validate(scn.load_scenario(scenario)))


def _err(values):
    """The largest entry of a per-joint list, rounded; '< FLOOR' for round-off, None for NaN."""
    a = np.asarray(values, dtype=float)
    if a.size == 0 or not np.all(np.isfinite(a)):
        return None
    m = float(np.max(a))
    return f"< {FLOOR:g}" if m < FLOOR else round_sig(m, 3)


def _run_record(res, rate, sensor_key, sensor):
    sm = res.summary
    status = sm.get("status", "ok")
    ok = status == "ok"
    rec = {"rate": rate, "sensor": sensor_key, "sensor_label": sensor_label(sensor) if sensor is not None else "exact",
           "status": status,
           "rms_tracking_error": [round_sig(v) for v in sm["rms_tracking_error"]] if ok else None,
           "max_abs_position_estimation_error": _err(sm["max_abs_position_estimation_error"]) if ok else None,
           "max_abs_velocity_estimation_error": _err(sm["max_abs_velocity_estimation_error"]) if ok else None}
    m = re.match(r"diverged at t = (\S+) s", status)
    rec["diverged_at"] = float(m.group(1)) if m else None
    return rec


def _difference(res, cont):
    """max over t and joints of |e_sampled - e_continuous| on the continuous run's grid (None: diverged)."""
    if res.summary.get("status", "ok") != "ok":
        return None
    e = np.column_stack([np.interp(cont.t, res.t, res.x["e"][:, j]) for j in range(cont.x["e"].shape[1])])
    return round_sig(float(np.max(np.abs(e - cont.x["e"]))), 3)


def _limits(d, rates, samples):
    """rate_limits of ``d`` (periods to :data:`PERIOD_DIGITS`) and the noise gain of the :data:`METHOD`
    step at each rate: ``{"observer", "closed_loop", "notes", "samples", "noise_gain": {rate: gain}}``.

    rate_limits is called at the first rate; at a further rate only when its period is within
    the observer's stable period for the method (beyond it the discrete observer is unstable and
    the noise gain is inf by definition: :mod:`workbench.analysis.rates`).
    """
    first = d.rate_limits(rate=rates[0], samples=samples)
    gains = {rates[0]: (first["noise_gain"] or {}).get(METHOD)}
    for r in rates[1:]:
        if 1.0 / r > first["observer"][METHOD]:
            gains[r] = math.inf
        else:
            gains[r] = (d.rate_limits(rate=r, samples=samples)["noise_gain"] or {}).get(METHOD)
    per = {part: {m: round_sig(v, PERIOD_DIGITS) for m, v in first[part].items()} for part in ("observer", "closed_loop")}
    return {**per, "notes": list(first["notes"]), "samples": first["samples"],
            "noise_gain": {rate_key(r): None if g is None else round_sig(g, PERIOD_DIGITS) for r, g in gains.items()}}


def rate_key(rate):
    """The key of a rate in the data: '1000' (Hz)."""
    return f"{rate:g}"


def study(quick=False):
    """The section's numbers (cached per ``quick``): ``{"settings": ..., "observers": {key: ...}}``,
    plus ``"_trajectories"`` (the HGO's runs, for the figure; not data)."""
    key = bool(quick)
    if key in _CACHE:
        return _CACHE[key]
    import workbench as wb
    from workbench.sim.sampled import SampledDataWarning

    rates = QUICK_RATES if quick else RATES
    samples = QUICK_SAMPLES if quick else SAMPLES
    from workbench.sim.sampled_settings import DEFAULTS

    out = {"settings": {"rates": list(rates), "method": METHOD, "plant_solver": DEFAULTS["plant_solver"], "horizon": HORIZON,
                        "sensors": {k: dict(v) for k, v in SENSORS}, "rate_limit_samples": samples},
           "observers": {}}
    traj = {}
    for okey, scenario, label in OBSERVERS:
        d = design(scenario)
        obs = d.closed_loop().block_values("observer", d.parameter_values())
        entry = {"scenario": scenario, "label": label,
                 "observer_parameters": {k: [float(x) for x in v] for k, v in obs.items()},
                 "horizon": float(d.horizon)}
        entry.update(_limits(d, rates, samples))
        cont = wb.simulate(d, horizon=HORIZON)
        runs = [_run_record(cont, None, "continuous", None)]
        traj[okey] = {"continuous": cont}
        for r in rates:
            for skey, sensor in SENSORS:
                with warnings.catch_warnings(record=True) as caught:
                    warnings.simplefilter("always", SampledDataWarning)
                    res = wb.simulate(d, horizon=HORIZON, sampling={"rate": r, "method": METHOD}, sensor=dict(sensor))
                rec = _run_record(res, r, skey, sensor)
                rec["max_abs_tracking_difference"] = _difference(res, cont)
                rec["warned"] = any(issubclass(w.category, SampledDataWarning) for w in caught)
                runs.append(rec)
                traj[okey][(r, skey)] = res
        entry["runs"] = runs
        out["observers"][okey] = entry
    out["mujoco"] = mujoco_comparison(design("ch5-hgo-case4"), traj["hgo"]["continuous"],
                                      traj["hgo"][(rates[0], SENSORS[0][0])], rates[0], SENSORS[0][1])
    out["_trajectories"] = traj
    _CACHE[key] = out
    return out


def mujoco_comparison(d, cont, sampled, rate, sensor):
    """The sampled run ``sampled`` (at ``rate`` with ``sensor``) repeated on MuJoCo's physics
    (:mod:`workbench.sim.mujoco_plant`, default options), against it and the continuous run ``cont``:
    ``{"status", "max_abs_q_difference": {"sampled", "continuous"}, "peak_abs_tau": {...}}``, or
    ``{"refused": [messages]}`` when the run is refused (the refusal, then the robot's own
    :func:`workbench.mujoco_check` result or refusal)."""
    import workbench as wb
    from workbench.errors import WorkbenchError
    from workbench.sim.sampled import SampledDataWarning

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", SampledDataWarning)
            mj = wb.simulate(d, horizon=float(sampled.t[-1]), sampling={"rate": rate, "method": METHOD},
                             sensor=dict(sensor), plant="mujoco")
    except WorkbenchError as exc:
        why = [str(exc)]
        try:  # the robot on its own
            c = wb.mujoco_check(d.robot)
            why.append(f"MuJoCo's model of robot '{d.robot.name}' "
                       + ("passes" if c["passes"] else "fails") + f" the equivalence check (tolerance {c['tolerance']:g})")
        except WorkbenchError as exc2:
            if str(exc2) != str(exc):
                why.append(str(exc2))
        return {"robot": d.robot.name, "refused": why}
    out = {"robot": d.robot.name, "rate": rate, "status": mj.summary["status"], "plant": mj.parameters["plant"]["integrator"],
           "max_abs_q_difference": {}, "peak_abs_tau": {"mujoco": [round_sig(float(v)) for v in np.max(np.abs(mj.x["tau"]), axis=0)]}}
    for key, r in (("sampled", sampled), ("continuous", cont)):
        keep = r.t <= mj.t[-1] + 1e-12
        qm = np.column_stack([np.interp(r.t[keep], mj.t, mj.x["q"][:, j]) for j in range(mj.x["q"].shape[1])])
        out["max_abs_q_difference"][key] = round_sig(float(np.max(np.abs(r.x["q"][keep] - qm))))
        out["peak_abs_tau"][key] = [round_sig(float(v)) for v in np.max(np.abs(r.x["tau"][keep]), axis=0)]
    return out


def hgo_figure(res):
    """The HGO sampled against continuous: tracking errors, |sampled - continuous| and the
    velocity-estimation errors over time (a matplotlib Figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = res["_trajectories"]["hgo"]
    cont = tr["continuous"]
    t = cont.t
    nv = cont.x["e"].shape[1]
    fig, axes = plt.subplots(3, 1, figsize=(7, 7.5), sharex=True)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    styles = {"encoders": "--", "noise": ":"}
    for j in range(nv):
        axes[0].plot(t, cont.x["e"][:, j], color=colors[j], lw=1.6, label=f"joint {j + 1}, continuous")
        axes[2].plot(t, cont.x["eqd"][:, j], color=colors[j], lw=1.6, label=f"joint {j + 1}, continuous")
    rates = res["settings"]["rates"]
    for (r, skey), sr in ((k, v) for k, v in tr.items() if k != "continuous"):
        if sr.summary.get("status") != "ok":
            continue
        lab = f"{r / 1000:g} kHz, {sensor_label(dict(SENSORS)[skey])}"
        for j in range(nv):
            e = np.interp(t, sr.t, sr.x["e"][:, j])
            if r == rates[0]:
                axes[0].plot(t, e, styles[skey], color=colors[j], lw=1.0, label=f"joint {j + 1}, {lab}" if skey == "encoders" else None)
                axes[2].plot(t, np.interp(t, sr.t, sr.x["eqd"][:, j]), styles[skey], color=colors[j], lw=1.0,
                             label=f"joint {j + 1}, {lab}" if skey == "encoders" else None)
            d = np.abs(e - cont.x["e"][:, j])
            axes[1].semilogy(t, np.maximum(d, 1e-12), styles[skey], color=colors[(j + 2 * rates.index(r)) % len(colors)],
                             lw=1.0, label=f"joint {j + 1}, {lab}")
    axes[0].set_ylabel("qr - q (rad)")
    axes[1].set_ylabel("|e sampled - e continuous| (rad)")
    axes[1].set_ylim(bottom=1e-7)
    axes[2].set_ylabel("qd - qdhat (rad/s)")
    axes[2].set_xlabel("t (s)")
    axes[0].set_title(f"workbench HGO (ch5-hgo-case4), {METHOD} step: sampled against continuous")
    for ax in axes:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=6, ncol=2)
    fig.tight_layout()
    return fig
