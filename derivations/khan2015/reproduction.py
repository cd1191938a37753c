"""Thesis reproduction search: which of the quantities the thesis leaves open reproduce its figures?

Section 5.6 of the thesis prints the plant, the gains and the reference, but not

* the external force ``Fext = [F1, F2]`` (waveform and amplitude; the figures' axes reach about
  1.5 N in case 3 and 4 N in case 4; onset 5 s as in the figures);
* what "initial error" means (cases 2 and 4): the plant's offset from the reference
  (``q(0) = [0.5, 0]`` against ``qr(0) = [0, 0.5]``), the observer's offset from the plant
  (``qhat(0) = [0.5, 0]``, plant on the reference), or both, in position and in velocity;
* ``gamma_eta`` (5.10) and ``etahat(0)``;
* the TVHGO ramp ``varsigma`` of (5.40);
* the reading of (5.5) (``Sr = qdd_r + Lambda edot`` or, as printed, the plant's ``qdd``).

:func:`search` draws ``n`` choices of these quantities (seeded; the **same** draw ``k`` is used in
every case, so a draw is one consistent reading of the thesis), runs every case of both observers
with :func:`workbench.sim.sweep.sweep`, refines the closest draw of every case no draw reproduces with
a bounded Nelder-Mead on the continuous quantities, and compares with the values read off the figures
(:data:`TARGETS`, from ``EQUATIONS.md``): the peak applied torque of every case within
:data:`TORQUE_TOL` (relative) and TVHGO's velocity estimation error ``max |qd - qdhat|`` between
1 and 6 rad/s (CHGO's of order 1e-7 / 1e-6: within a factor 10). The result says which draws
reproduce which figure, or that none in the searched box does, with the closest run.

The printed reading of (5.5) (the plant's ``qdd`` in ``Sr``) makes the control law an algebraic
loop, so it is not one more draw of this search: :mod:`.printed_reading` simulates its two
implementable readings (the acceleration measured, as a DAE with IDAS; or estimated by the
observer, whose loop is singular) case by case, and the report shows both next to this search.

Run: ``python derivations/khan2015/reproduction.py [--n N] [--seed S] [--out DIR]``
(default ``n = 128`` draws, 1024 simulations, then at most 40 refinement simulations per case not
reproduced: under a minute to a few minutes on two shared cores).
"""
from __future__ import annotations

import json
import math
import sys
import time
from pathlib import Path

import numpy as np

__all__ = ["TARGETS", "TORQUE_TOL", "BOX", "CASES", "search", "draw_choices", "write", "main"]

HERE = Path(__file__).resolve().parent

#: Peak applied torque (N m) read off the figures, and the velocity estimation error's range (rad/s).
TARGETS = {
    "ch5-chgo-case1": {"peak_tau": 25.0, "vel_err": (1e-8, 1e-6)},    # order 1e-7
    "ch5-chgo-case2": {"peak_tau": 40.0, "vel_err": None},
    "ch5-chgo-case3": {"peak_tau": 35.0, "vel_err": (1e-8, 1e-6)},    # order 1e-7
    "ch5-chgo-case4": {"peak_tau": 40.0, "vel_err": (1e-7, 1e-5)},    # order 1e-6
    "ch5-tvhgo-case1": {"peak_tau": 25.0, "vel_err": (1.0, 6.0)},
    "ch5-tvhgo-case2": {"peak_tau": 90.0, "vel_err": (1.0, 6.0)},
    "ch5-tvhgo-case3": {"peak_tau": 30.0, "vel_err": (1.0, 6.0)},
    "ch5-tvhgo-case4": {"peak_tau": 80.0, "vel_err": (1.0, 6.0)},
}
#: The refinement's grid in its unit-box coordinates (its xatol) and the digits its distances are
#: compared at: far above the runs' round-off (about 1e-8 relative between BLAS kernels).
REFINE_GRID = 1e-3
REFINE_DIGITS = 4
#: Relative tolerance on a figure's peak torque (the figures are read to about +-15 %).
TORQUE_TOL = 0.15
CASES = list(TARGETS)

#: The searched box (drawn uniformly; ``log`` entries uniformly in log10).
BOX = {
    "gamma_eta": {"range": (1e-3, 1.0), "log": True, "doc": "(5.10) adaptation gain, not given"},
    "etahat0": {"range": (0.0, 1.0), "log": False, "doc": "etahat(0), not given"},
    "varsigma": {"range": (0.1, 10.0), "log": True, "doc": "TVHGO ramp (5.40), thesis value 1"},
    "force_fraction_F1": {"range": (0.25, 1.0), "log": False, "doc": "F1 amplitude / figure axis (1.5 N case 3, 4 N case 4)"},
    "force_fraction_F2": {"range": (0.25, 1.0), "log": False, "doc": "F2 amplitude / figure axis"},
    "omega": {"range": (0.5, 4.0), "log": False, "doc": "Fext angular frequency (rad/s)"},
    "waveform": {"choices": ["F1 sin, F2 cos", "F1 sin, F2 sin", "F1 cos, F2 cos"], "doc": "Fext phases"},
    "initial_error": {"choices": ["plant", "observer", "plant and observer"],
                      "doc": "plant: q(0)=[0.5,0], observer on the plant; observer: plant on qr(0), qhat(0)=[0.5,0]; "
                             "both: q(0)=[0.5,0], qhat(0)=qr(0)"},
    "velocity_error": {"choices": ["none", "observer"],
                       "doc": "none: qdhat(0)=qd(0)=0; observer: qdhat(0)=qrd(0)=[0.5,0] (the plant at rest)"},
}
AXIS = {3: 1.5, 4: 4.0}
PHASES = {"F1 sin, F2 cos": (0.0, math.pi / 2), "F1 sin, F2 sin": (0.0, 0.0), "F1 cos, F2 cos": (math.pi / 2, math.pi / 2)}
Q_PRINTED, QR0, QRD0 = np.array([0.5, 0.0]), np.array([0.0, 0.5]), np.array([0.5, 0.0])


def draw_choices(n, seed=0):
    """``n`` seeded draws of the open quantities (a list of dicts)."""
    rng = np.random.default_rng(seed)
    out = [dict() for _ in range(n)]
    for key, spec in BOX.items():
        if "choices" in spec:
            idx = rng.integers(0, len(spec["choices"]), size=n)
            vals = [spec["choices"][i] for i in idx]
        else:
            lo, hi = spec["range"]
            vals = 10 ** rng.uniform(math.log10(lo), math.log10(hi), size=n) if spec["log"] else rng.uniform(lo, hi, size=n)
            vals = [float(v) for v in vals]
        for d, v in zip(out, vals):
            d[key] = v
    return out


def _samples(case, choices):
    """The sweep's sample arrays for one case from the draws."""
    k = int(case[-1])
    tv = "tvhgo" in case
    n = len(choices)
    s = {"controller.gamma_eta": np.array([[c["gamma_eta"]] for c in choices]),
         "initial.etahat": np.array([[c["etahat0"]] for c in choices])}
    if tv:
        s["observer.varsigma"] = np.array([[c["varsigma"]] for c in choices])
    if k in (3, 4):
        A = AXIS[k]
        s["disturbance.amplitude"] = np.array([[c["force_fraction_F1"] * A, 0.0, c["force_fraction_F2"] * A] for c in choices])
        s["disturbance.phase"] = np.array([[PHASES[c["waveform"]][0], 0.0, PHASES[c["waveform"]][1]] for c in choices])
        s["disturbance.omega"] = np.array([[c["omega"]] for c in choices])
    if k in (2, 4):
        q0, off = [], []
        for c in choices:
            m = c["initial_error"]
            if m == "plant":
                q0.append(Q_PRINTED), off.append(np.zeros(2))
            elif m == "observer":
                q0.append(QR0), off.append(Q_PRINTED - QR0)
            else:
                q0.append(Q_PRINTED), off.append(QR0 - Q_PRINTED)
        s["initial.q"] = np.array(q0)
        s["initial.qhat_offset"] = np.array(off)
        s["initial.qdhat_offset"] = np.array([QRD0 if c["velocity_error"] == "observer" else np.zeros(2) for c in choices])
    assert all(len(v) == n for v in s.values())
    return s


def _peak(row):
    return max(row["peak_abs_tau[0]"], row["peak_abs_tau[1]"])


def _vel(row):
    return max(abs(row["max_abs_velocity_estimation_error[0]"]), abs(row["max_abs_velocity_estimation_error[1]"]))


def _relevant(case, c):
    """The draw's entries that matter in ``case`` (the others are not used by it)."""
    k = int(case[-1])
    keys = ["gamma_eta", "etahat0"] + (["varsigma"] if "tvhgo" in case else [])
    if k in (3, 4):
        keys += ["force_fraction_F1", "force_fraction_F2", "omega", "waveform"]
    if k in (2, 4):
        keys += ["initial_error", "velocity_error"]
    return {key: c[key] for key in keys}


def _distance(case, row):
    """How far a run is from the case's figure: 0 inside the tolerances (relative torque excess over
    the tolerance, plus decades outside the velocity-error range)."""
    tgt = TARGETS[case]
    d = max(0.0, abs(_peak(row) - tgt["peak_tau"]) / tgt["peak_tau"] - TORQUE_TOL)
    if tgt["vel_err"] is not None:
        lo, hi = tgt["vel_err"]
        v = max(_vel(row), 1e-300)
        d += max(0.0, math.log10(lo / v), math.log10(v / hi))
    return d


def _refine(case, design, start, budget):
    """Nelder-Mead (bounded, in the box's own coordinates: log10 for log entries) on the continuous
    open quantities of ``case`` from ``start`` (a draw), the discrete choices kept; minimises
    :func:`_distance`. Returns the best ``(distance, choices, row)``."""
    import workbench as wb
    from scipy.optimize import minimize

    keys = [k for k in _relevant(case, start) if "range" in BOX[k]]
    if not keys:
        return None

    def to_u(c):
        return np.array([(math.log10(c[k]) - math.log10(BOX[k]["range"][0])) / (math.log10(BOX[k]["range"][1]) - math.log10(BOX[k]["range"][0]))
                         if BOX[k]["log"] else (c[k] - BOX[k]["range"][0]) / (BOX[k]["range"][1] - BOX[k]["range"][0]) for k in keys])

    def from_u(u):
        c = dict(start)
        for k, x in zip(keys, np.clip(u, 0, 1)):
            lo, hi = BOX[k]["range"]
            c[k] = float(10 ** (math.log10(lo) + x * (math.log10(hi) - math.log10(lo))) if BOX[k]["log"] else lo + x * (hi - lo))
        return c

    best = [math.inf, None, None]

    def obj(u):
        # the search's path must not depend on round-off (another BLAS kernel changes the runs'
        # last digits): the point is snapped to the xatol grid and the distance compared at
        # REFINE_DIGITS significant digits, so the simplex moves, and the run reported, are the same
        u = np.round(np.clip(np.asarray(u, dtype=float), 0, 1) / REFINE_GRID) * REFINE_GRID
        c = from_u(u)
        r = wb.sweep(design, samples=_samples(case, [c]), workers=1, worst=0, progress=False).table.iloc[0].to_dict()
        if r["status"] != "ok":
            return 1e3
        d = _distance(case, r)
        d = float(f"{d:.{REFINE_DIGITS}g}")
        if d < best[0]:
            best[:] = [d, c, r]
        return d

    u0 = to_u(start)
    simplex = [u0] + [np.clip(u0 + (0.25 if u0[i] <= 0.5 else -0.25) * np.eye(len(u0))[i], 0, 1) for i in range(len(u0))]
    minimize(obj, u0, method="Nelder-Mead", bounds=[(0, 1)] * len(u0),
             options={"maxfev": budget, "initial_simplex": np.array(simplex), "xatol": 1e-3, "fatol": 1e-4})
    return best


def search(n=128, seed=0, *, cases=None, workers=None, progress=False, refine=40):
    """Run the search (module docstring); returns a JSON-ready dict."""
    import workbench as wb

    t0 = time.perf_counter()
    choices = draw_choices(n, seed)
    cases = list(cases or CASES)
    per_case, match = {}, np.zeros((len(cases), n), dtype=bool)
    from workbench.sim.sweep_plan import as_design as _as_design

    for ci, case in enumerate(cases):
        design = _as_design(HERE / "scenarios" / f"{case}.toml")
        res = wb.sweep(design, samples=_samples(case, choices), workers=workers, worst=0, progress=progress)
        tgt = TARGETS[case]
        rows = res.table.to_dict("records")
        runs = []
        for k, r in enumerate(rows):
            if r["status"] != "ok":
                runs.append({"draw": k, "status": r["status"]})
                continue
            pk, ve = _peak(r), _vel(r)
            ok_tau = abs(pk - tgt["peak_tau"]) <= TORQUE_TOL * tgt["peak_tau"]
            ok_vel = tgt["vel_err"] is None or (tgt["vel_err"][0] <= ve <= tgt["vel_err"][1])
            runs.append({"draw": k, "status": "ok", "peak_tau": pk, "vel_err": ve, "torque_ok": bool(ok_tau),
                         "vel_ok": bool(ok_vel), "rel_torque_error": (pk - tgt["peak_tau"]) / tgt["peak_tau"]})
            match[ci, k] = ok_tau and ok_vel
        good = [r for r in runs if r["status"] == "ok"]
        closest = min(good, key=lambda r: (not r["vel_ok"], abs(r["rel_torque_error"]))) if good else None
        peaks = [r["peak_tau"] for r in good]
        vels = [r["vel_err"] for r in good]
        per_case[case] = {
            "target": {"peak_tau": tgt["peak_tau"], "peak_tau_tol": TORQUE_TOL, "vel_err": tgt["vel_err"]},
            "runs": len(runs), "failed": len(runs) - len(good),
            "peak_tau_range": [min(peaks), max(peaks)] if peaks else None,
            "vel_err_range": [min(vels), max(vels)] if vels else None,
            "torque_matches": int(sum(r["torque_ok"] for r in good)),
            "vel_matches": int(sum(r["vel_ok"] for r in good)),
            "reproducing_draws": [r["draw"] for r in good if r["torque_ok"] and r["vel_ok"]],
            "closest": None if closest is None else {**closest, "choices": _relevant(case, choices[closest["draw"]])},
            "verdict": ("reproduced" if any(r["torque_ok"] and r["vel_ok"] for r in good) else "not reproduced in the box"),
        }
        pc = per_case[case]
        if refine and closest is not None and not pc["reproducing_draws"]:
            # a directed search from the closest draw before concluding "not reproduced"
            d, c, r = _refine(case, design, choices[closest["draw"]], refine) or (math.inf, None, None)
            if c is not None:
                pc["refined"] = {"evaluations": refine, "distance": d, "peak_tau": _peak(r), "vel_err": _vel(r),
                                 "choices": _relevant(case, c), "reproduces": bool(d == 0.0),
                                 "method": "Nelder-Mead on the continuous quantities from the closest draw (discrete choices kept)"}
                if d == 0.0:
                    pc["verdict"] = "reproduced (refined)"
    counts = match.sum(axis=0)
    best = int(np.argmax(counts)) if n else None
    joint = {
        "best_draw": best, "cases_matched": int(counts[best]) if n else 0,
        "cases": [c for ci, c in enumerate(cases) if match[ci, best]] if n else [],
        "choices": choices[best] if n else None,
        "draws_matching_all": [int(k) for k in np.nonzero(counts == len(cases))[0]],
    }
    return {
        "title": "Thesis reproduction search (chapter 5 figures)",
        "method": f"{n} seeded draws (seed {seed}) of the open quantities, the same draw in every case; "
                  "each case run with workbench.sweep (CVODES on the compiled closed loop)",
        "box": {k: {kk: vv for kk, vv in v.items()} for k, v in BOX.items()},
        "fixed": {"force_onset_s": 5.0, "lambda_max": 100.0, "(5.5) reading": "qdd_r (reference acceleration)"},
        "not_searched": {"(5.5) printed reading": "Sr = qdd + Lambda edot makes the control law an algebraic loop "
                                                   "(tau -> qdd -> tau): not a draw of this search; its two implementable "
                                                   "readings are simulated by printed_reading.py"},
        "tolerance": {"peak_tau_relative": TORQUE_TOL, "vel_err": "TVHGO 1 to 6 rad/s; CHGO within a factor 10 of the order read"},
        "seed": seed, "draws": n, "cases": per_case, "joint": joint, "choices": choices,
        "wall_s": time.perf_counter() - t0,
    }


def markdown(result):
    """A short Markdown report of :func:`search`'s result."""
    lines = [f"# {result['title']}", "", result["method"] + ".", "",
             f"Tolerance: peak |tau| within {100 * TORQUE_TOL:.0f} % of the figure; velocity estimation error "
             + result["tolerance"]["vel_err"] + ".", "",
             "| case | figure peak (N m) | searched peaks (N m) | max abs(qd - qdhat) range | verdict | closest run |",
             "|---|---|---|---|---|---|"]
    for case, c in result["cases"].items():
        pr = c["peak_tau_range"]
        vr = c["vel_err_range"]
        cl = c["closest"]
        close = "-" if cl is None else (f"draw {cl['draw']}: {cl['peak_tau']:.1f} N m, {cl['vel_err']:.3g} rad/s; "
                                        + ", ".join(f"{k}={_fmt(v)}" for k, v in cl["choices"].items()))
        lines.append(f"| {case} | {c['target']['peak_tau']:g} | {pr[0]:.1f} - {pr[1]:.1f} | {vr[0]:.3g} - {vr[1]:.3g} | "
                     f"{c['verdict']} ({len(c['reproducing_draws'])}/{c['runs']}; torque alone {c['torque_matches']}, "
                     f"velocity alone {c['vel_matches']}) | {close} |" if pr else
                     f"| {case} | {c['target']['peak_tau']:g} | - | - | all runs failed | - |")
    j = result["joint"]
    ref = [(case, c["refined"]) for case, c in result["cases"].items() if "refined" in c]
    if ref:
        lines += ["", "Directed refinement (Nelder-Mead from the closest draw) of the cases not reproduced by a draw:", ""]
        for case, r in ref:
            lines.append(f"- {case}: {'reproduces' if r['reproduces'] else 'closest'} {r['peak_tau']:.1f} N m, "
                         f"{r['vel_err']:.3g} rad/s (distance {r['distance']:.3g}) at "
                         + ", ".join(f"{k}={_fmt(v)}" for k, v in r["choices"].items()))
    lines += ["", f"One consistent reading (the same draw in every case): draw {j['best_draw']} matches "
              f"{j['cases_matched']} of {len(result['cases'])} cases ({', '.join(j['cases']) or 'none'}); "
              f"draws matching all: {j['draws_matching_all'] or 'none'}.", ""]
    for k, v in result["not_searched"].items():
        lines.append(f"Not searched: {k} -- {v}.")
    return "\n".join(lines) + "\n"


def _fmt(v):
    return f"{v:.3g}" if isinstance(v, float) else str(v)


def write(result, folder):
    """``reproduction.json`` and ``reproduction.md`` in ``folder`` (atomic)."""
    from workbench.io.output import atomic_output_dir

    with atomic_output_dir(folder, command="python derivations/khan2015/reproduction.py") as tmp:
        (tmp / "reproduction.json").write_text(json.dumps(result, indent=2, default=float) + "\n")
        (tmp / "reproduction.md").write_text(markdown(result))
    return Path(folder)


def main(argv=None):
    import argparse

    from workbench.errors import WorkbenchError

    ap = argparse.ArgumentParser(description="Thesis reproduction search (chapter 5 figures).")
    ap.add_argument("--n", type=int, default=128, help="draws of the open quantities (8 runs each)")
    ap.add_argument("--refine", type=int, default=40, help="simulations of the directed refinement per unreproduced case")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--out", default="reproduction-search", help="output folder")
    a = ap.parse_args(argv)
    try:
        if a.n < 1:
            raise WorkbenchError(f"--n must be >= 1, got {a.n}")
        from workbench.io.output import check_output_dir

        check_output_dir(a.out)  # refuse before the search, not after
        res = search(a.n, a.seed, workers=a.workers, progress=sys.stderr.isatty(), refine=a.refine)
        write(res, a.out)
    except WorkbenchError as exc:
        print(f"reproduction: error: {exc}", file=sys.stderr)
        return 2
    sys.stdout.write(markdown(res))
    return 0


if __name__ == "__main__":
    sys.exit(main())
