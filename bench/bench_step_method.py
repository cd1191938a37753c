"""Measurement: the evidence behind the one default step method (``workbench.codegen.discrete.DEFAULT_METHOD``).

For each design (observers of different stiffness on two robots), per step method ``euler`` and
``rk4``: the largest stable period of the discretized observer and of the sampled-data loop
(``design.rate_limits``, 21 reference samples), and, at each rate of :data:`RATES`, the largest
difference of ``q`` from the continuous run and of the velocity estimate from the plant's velocity
(``wb.simulate`` with ``sampling={"rate": R, "method": m}``, the compiled loop as plant, no sensor
model). Not a timing: an accuracy and stability measurement, deterministic (no random draws).

Run: ``python bench/bench_step_method.py [out_dir]``; results: ``bench/results/step_method.json``.
"""
from __future__ import annotations

import json
import sys
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "bench" / "results"
RATES = (500.0, 1000.0, 2000.0)
METHODS = ("euler", "rk4")
UR5_Q0 = [0.0, -1.2, 1.0, -0.5, 0.3, 0.0]


def designs():
    import workbench as wb

    ref = wb.references.sinusoid
    return {
        "ur5, PD + gravity, Luenberger (poles -100)": wb.Design(
            "ur5", wb.controllers.pd_gravity(), observer=wb.observers.luenberger(),
            reference=ref(amplitude=0.3, omega=2.0, offset=UR5_Q0), q0=UR5_Q0, horizon=2.0, grid_step=0.002,
            name="step_ur5_luenberger"),
        "thesis-arm, PD + gravity, high-gain eps 0.01": wb.Design(
            "thesis-arm", wb.controllers.pd_gravity(), observer=wb.observers.high_gain(eps=0.01),
            reference=ref(amplitude=0.3, omega=2.0), horizon=2.0, grid_step=0.002, name="step_arm_hgo01"),
        "thesis-arm, PD + gravity, high-gain eps 0.002": wb.Design(
            "thesis-arm", wb.controllers.pd_gravity(), observer=wb.observers.high_gain(eps=0.002),
            reference=ref(amplitude=0.3, omega=2.0), horizon=2.0, grid_step=0.002, name="step_arm_hgo002"),
    }


def run(out_dir):
    import workbench as wb
    from workbench.codegen.discrete import DEFAULT_METHOD

    out_dir = Path(out_dir)
    rows = []
    for label, d in designs().items():
        lim = d.rate_limits(samples=21)
        cont = wb.simulate(d)
        row = {"design": label, "observer_period_s": {m: lim["observer"][m] for m in METHODS},
               "loop_period_s": {m: lim["closed_loop"][m] for m in METHODS}, "runs": []}
        for rate in RATES:
            for m in METHODS:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    r = wb.simulate(d, sampling={"rate": rate, "method": m, "plant_solver": "dopri5"})
                ok = r.summary["status"] == "ok"
                row["runs"].append({
                    "rate_hz": rate, "method": m, "status": r.summary["status"],
                    "max_abs_q_minus_continuous_rad": float(np.max(np.abs(r.x["q"] - cont.x["q"]))) if ok else None,
                    "max_abs_qd_minus_qdhat_rad_s": float(np.max(np.abs(r.x["qd"] - r.x["qdhat"]))) if ok else None})
        rows.append(row)
    loop_wins = {m: sum(1 for r in rows if r["loop_period_s"][m] >= max(r["loop_period_s"].values())) for m in METHODS}
    closer = {m: 0 for m in METHODS}
    for r in rows:
        for rate in RATES:
            e = {x["method"]: x["max_abs_q_minus_continuous_rad"] for x in r["runs"] if x["rate_hz"] == rate}
            if None not in e.values():
                closer[min(e, key=e.get)] += 1
    result = {"default_method": DEFAULT_METHOD, "rates_hz": list(RATES), "designs": rows,
              "longest_stable_loop_period": loop_wins, "closer_to_the_continuous_run": closer,
              "notes": "observer_period_s: the discretized observer alone; loop_period_s: the sampled-data loop "
                       "(plant exact, torque held), what limits a run; runs on the compiled loop (dopri5)."}
    print(json.dumps({k: result[k] for k in ("default_method", "longest_stable_loop_period",
                                             "closer_to_the_continuous_run")}), flush=True)
    (out_dir / "step_method.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
