"""Section "Running the observers at a real rate" (:mod:`khan2015.deployment`): largest stable
periods, sampled-data runs, MuJoCo, and what they mean for (5.28)-(5.29) as printed."""
from __future__ import annotations

from workbench.report import Figure, Section, Table
from workbench.report.blocks import fmt_period, png_bytes

__all__ = ["rates_section"]


#: How the report names a sampled run's plant solver (``sampling.plant_solver``).
PLANT_SOLVERS = {"dopri5": "Dormand-Prince 5(4) in the compiled loop", "adams": "CVODES (Adams)", "bdf": "CVODES (BDF)",
                 "rk4": "fixed RK4 steps"}


def rates_section(quick=False):
    """The chapter 5 observers run at a real rate (:mod:`.deployment`): the largest stable period per
    step method, sampled-data runs with encoders and noise against the continuous run, and what that
    means for (5.28)-(5.29) as printed."""
    from workbench.analysis.rates import RK4_REAL_LIMIT, json_ready

    from .. import deployment as dp

    res = dp.study(quick)
    st, O = res["settings"], res["observers"]
    rates = st["rates"]
    khz = ", ".join(f"{r / 1000:g} kHz" for r in rates)
    s = Section(
        "rates",
        "Running the observers at a real rate",
        "A robot runs the observer and the controller at a fixed period from encoder readings "
        "(design.discretize: the observer's and controller's states stepped once per period, the torque held). "
        "For the CHGO (5.28)-(5.29) as printed, the TVHGO (5.28)-(5.29) with the gains (5.40) and the workbench's "
        "own position-only HGO, on their case-4 scenarios: the largest stable period of each step method "
        "(workbench.analysis.rates.rate_limits: spectral radius of the one-period map, worst over the reference's samples), "
        f"and sampled-data runs at {khz} ({st['method']} step; plant by "
        f"{PLANT_SOLVERS.get(st.get('plant_solver'), 'CVODES')} between samples, torque held) "
        f"over {st['horizon']:g} s against the continuous run over the same {st['horizon']:g} s.",
    )
    if quick:
        more = ", ".join(f"{r / 1000:g} kHz" for r in dp.RATES if r not in rates)
        s.intro += (f" This is a --quick build: {khz} only and {st['rate_limit_samples']} reference samples for the "
                    f"limits; `workbench report` adds {more} and uses the rates module's default samples.")
    rows, ids = [], []
    for key, e in O.items():
        ng = [e["noise_gain"].get(dp.rate_key(r)) for r in rates]
        rows.append([e["label"], e["scenario"]] + [fmt_period(e["observer"][m]) for m in ("euler", "rk4", "zoh")]
                    + [fmt_period(e["closed_loop"][m]) for m in ("euler", "rk4", "zoh")]
                    + ["-" if g is None else fmt_period(g) for g in ng])
        ids.append(f"rates-{key}")
    refused = [e["label"] for e in O.values() if any(n.startswith("zoh:") for n in e["notes"])]
    samples = sorted({e["samples"] for e in O.values()})
    s.blocks.append(Table(
        "rates-limits",
        ["observer", "scenario", "observer: euler (s)", "observer: rk4 (s)", "observer: zoh (s)",
         "closed loop: euler (s)", "closed loop: rk4 (s)", "closed loop: zoh (s)"]
        + [f"noise gain, {st['method']} at {r / 1000:g} kHz (1/s)" for r in rates],
        rows,
        "Largest stable period per step method of the observer's error dynamics and of the sampled-data loop "
        f"(plant exact with the torque held), the worst over {', '.join(map(str, samples))} reference samples of each "
        "scenario's horizon; inf: stable at every period. Noise gain: RMS velocity-estimate error per unit of "
        "position-noise std at that rate (inf: the discrete observer is unstable there)."
        + (f" zoh is refused as a step for {', '.join(refused)} (the state equation is not linear in its state): "
           "those zoh columns are the exact discretization of the frozen linearization." if refused else ""),
        "workbench design rate --scenario NAME --rate R --json", row_ids=ids))
    rows, cls, reasons = [], {}, {}
    for key, e in O.items():
        for r in e["runs"]:
            ok = r["status"] == "ok"
            run = "continuous (CVODES)" if r["rate"] is None else f"{r['rate'] / 1000:g} kHz, {r['sensor_label']}"

            def cell(v):
                return "-" if v is None else (v if isinstance(v, str) else f"{v:.3g}")

            rows.append([e["label"], run,
                         ", ".join(f"{v:.4g}" for v in r["rms_tracking_error"]) if ok else "-",
                         "" if r["rate"] is None else cell(r.get("max_abs_tracking_difference")),
                         cell(r["max_abs_position_estimation_error"]), cell(r["max_abs_velocity_estimation_error"]),
                         r["status"].split(":", 1)[0]])  # the reason goes into the caption (a narrow column)
            if not ok:
                cls[(len(rows) - 1, 6)] = "fails"
                if ":" in r["status"]:
                    reasons.setdefault(r["status"].split(":", 1)[1].strip(), None)
    s.blocks.append(Table(
        "rates-runs",
        ["observer", "run", "rms |qr - q| per joint (rad)", "max |e - e continuous| (rad)", "max |q - qhat| (rad)",
         "max |qd - qdhat| (rad/s)", "status"],
        rows,
        f"Sampled-data runs ({st['method']} step, no delay) against the continuous run, {st['horizon']:g} s of each "
        "case-4 scenario. A sampled run's estimates are those of the last sample, held, against the continuous "
        "plant (so they include up to one period of motion); e = qr - q. A diverged run shows its status"
        + (f" (diverged: {'; '.join(reasons)})." if reasons else "."),
        f"wb.simulate(design, horizon={st['horizon']:g}, sampling={{'rate': R, 'method': '{st['method']}'}}, sensor=...)",
        cell_classes=cls))
    fig = dp.hgo_figure(res)
    s.blocks.append(Figure("rates-hgo-sampled.png", png_bytes(fig),
                           f"The workbench HGO (ch5-hgo-case4) sampled at {khz} against the continuous run: tracking "
                           "errors, their difference from the continuous run, and the velocity-estimation errors.",
                           "workbench report (rates section: wb.simulate with sampling= and sensor=)"))
    s.blocks.append(_mujoco_paragraph(res["mujoco"]))
    s.data["rates-mujoco"] = json_ready(res["mujoco"])
    s.blocks.append(("heading", "rates-5.28-5.29", "What this means for (5.28)-(5.29) as printed"))
    for text in _rates_paragraphs(O, rates, RK4_REAL_LIMIT, st):
        s.blocks.append(text)
    s.data["observer-rates"] = json_ready({"settings": st, "observers": O})
    return s


def _mujoco_paragraph(m):
    """The HGO's sampled run on MuJoCo's physics (workbench.sim.mujoco_plant), from the study's numbers."""
    if "refused" in m:
        return ("On MuJoCo's physics (plant = \"mujoco\", an independent plant for the same controller_step): not run "
                "for these scenarios. " + "; ".join(w.rstrip(".") for w in m["refused"]) + ".")
    d = m["max_abs_q_difference"]
    return (f"On MuJoCo's physics (plant = \"mujoco\", {m['plant']}), the workbench HGO's {m['rate'] / 1000:g} kHz run: "
            f"status {m['status']}; the largest joint difference from the same loop on the workbench's plant is "
            f"{d['sampled']:.3g} rad and from the continuous run {d['continuous']:.3g} rad; peak |tau| "
            + ", ".join(f"{v:.4g}" for v in m["peak_abs_tau"]["mujoco"]) + " N m on MuJoCo against "
            + ", ".join(f"{v:.4g}" for v in m["peak_abs_tau"]["sampled"]) + " N m on the workbench's plant.")


def _fmt_times(runs, rate):
    ts = sorted({r["diverged_at"] for r in runs if r["rate"] == rate and r["diverged_at"] is not None})
    return " and ".join(f"{t:g} s" for t in ts)


def _rates_paragraphs(O, rates, rk4_limit, st):
    """The paragraphs on (5.28)-(5.29) as printed: every number from the results."""
    import math

    out = []
    ch = O["chgo"]
    L4 = ch["observer_parameters"]["L4"][0]
    eu, rk = ch["observer"]["euler"], ch["observer"]["rk4"]
    lam = 2.0 / eu
    sampled = [r for r in ch["runs"] if r["rate"] is not None]
    div = [r for r in sampled if r["status"] != "ok"]
    where = "; ".join(f"at {r / 1000:g} kHz at t = {_fmt_times(ch['runs'], r)}" for r in rates if _fmt_times(ch["runs"], r))
    out.append(
        f"(5.28)-(5.29) as printed, with L4 = {L4:.10g} in (5.29), have an observer-error eigenvalue of modulus "
        f"2/dt_euler = {lam:.4g} 1/s (|lambda| / L4 = {lam / L4:.4f}: the L4 (x2 - x2hat) term alone sets it). An "
        f"explicit update is stable only for dt < {eu:.4g} s ({1e-6 / eu:.4g} MHz) with Euler and dt < {rk:.4g} s "
        f"({1e-6 / rk:.4g} MHz) with "
        f"RK4 ({rk * lam:.4g}/|lambda|, the RK4 real-axis limit): a {rates[0] / 1000:g} kHz period is "
        f"{1 / (rates[0] * eu):.3g} times too long. "
        + ("The exact (zoh) update of the frozen error dynamics would be stable at every period, but (5.29) is not "
           "linear in the observer's state (M0^-1(x1hat)), so no such step can be exported (design.discretize "
           "refuses zoh); " if any(n.startswith("zoh:") for n in ch["notes"]) else "")
        + f"with the torque held for a period the exact update's loop is stable only for dt < "
        f"{ch['closed_loop']['zoh']:.4g} s. "
        f"{len(div)} of {len(sampled)} sampled CHGO runs diverge" + (f" ({where})" if where else "")
        + (": the observer as printed cannot run at any real loop rate." if div and len(div) == len(sampled) else ".")
    )
    tv = O["tvhgo"]
    p = {k: v[0] for k, v in tv["observer_parameters"].items()}
    items = []
    for r in rates:
        ts = sorted({x["diverged_at"] for x in tv["runs"] if x["rate"] == r and x["diverged_at"] is not None})
        for t in ts:
            l1 = p["lambda_max"] * (1 - math.exp(-p["varsigma"] * t))
            L4t = 1 + l1 ** 4
            items.append(f"at {r / 1000:g} kHz it diverges at t = {t:g} s, where L4(t) = 1 + lambda1(t)^4 = "
                         f"{L4t:.4g} and L4(t) dt = {L4t / r:.3g}")
    out.append(
        "The TVHGO is the same (5.28)-(5.29) with L4(t) = 1 + lambda1(t)^4 and lambda1(t) = "
        f"{p['lambda_max']:g} (1 - exp(-{p['varsigma']:g} t)) (5.40): it starts with small gains and runs until "
        f"the gain outgrows the period ({'; '.join(items) or 'no run diverges'}), past the RK4 limit {rk4_limit:.4g}. "
        f"Over the horizon its largest stable period is {tv['observer']['euler']:.4g} s (Euler) and "
        f"{tv['observer']['rk4']:.4g} s (RK4)"
        + (", the CHGO's: the time-varying gain postpones the problem, it does not remove it."
           if (tv["observer"]["euler"], tv["observer"]["rk4"]) == (eu, rk) else ".")
    )
    h = O["hgo"]
    ok = [x for x in h["runs"] if x["rate"] is not None and x["status"] == "ok"]
    diffs = "; ".join(f"{r / 1000:g} kHz: " + ", ".join(f"{x['max_abs_tracking_difference']:.3g} rad ({x['sensor']})"
                                                      for x in ok if x["rate"] == r) for r in rates)
    same = all(len({(x["max_abs_tracking_difference"], x["max_abs_velocity_estimation_error"]) for x in ok
                    if x["rate"] == r}) == 1 for r in rates)
    counts = st["sensors"]["encoders"]["encoder_counts"]
    ng = h["noise_gain"]
    sd = st["sensors"]["noise"]["noise_std"]
    noise = ", ".join(f"{ng[dp_key]:.4g} 1/s at {float(dp_key) / 1000:g} kHz (so {sd:g} rad of noise gives about "
                      f"{ng[dp_key] * sd:.2g} rad/s RMS on qdhat)" for dp_key in ng if ng[dp_key] not in (None, math.inf))
    out.append(
        "An observer that can run at a real rate needs its fastest error eigenvalue below about 2/dt (Euler) or "
        f"{rk4_limit:.4g}/dt (RK4): at {rates[0] / 1000:g} kHz, |lambda| below {2 * rates[0]:.4g} or "
        f"{rk4_limit * rates[0]:.4g} 1/s, against "
        f"{lam:.4g} for (5.28)-(5.29) as printed. The workbench's position-only HGO (poles at -1/eps, eps = "
        f"{h['observer_parameters']['eps'][0]:g}) is such an observer: observer stable for dt < "
        f"{h['observer']['euler']:.4g} s (Euler) and {h['observer']['rk4']:.4g} s (RK4), the sampled loop for dt < "
        f"{h['closed_loop']['rk4']:.4g} s (RK4). Its sampled runs all finish ({len(ok)} of "
        f"{len([x for x in h['runs'] if x['rate'] is not None])}) and stay within max |e - e continuous| = {diffs}"
        + (f"; encoders (step 2 pi/{counts} = {2 * math.pi / counts:.3g} rad) and noise give the same errors to the "
           "digits shown: at these rates the sampling, not the sensor, sets them. " if same else ". ")
        + f"Its noise gain is {noise}."
    )
    return out

