"""Benchmark: identification from logs on MuJoCo data whose truth is known.

Issue 29's goals: on held-out validation data from a plant whose truth is known (a URDF with links
changed by up to 25 %, a 1.5 kg payload, armature and friction, encoder-quantized positions, 1 %
torque noise) the fit predicts the torques to 0.6-3.4 % NRMSE per joint (against the noise-free
torque, both low-pass filtered alike, over the joint's torque RMS); the 95 % intervals contain the
true base parameter for >= 90 % of the base parameters.

The UR5 and :data:`SEEDS` seeded truths (:mod:`workbench.ident.synthetic`: changed URDF, drive
terms :data:`DRIVE`), tracking a designed excitation (``wb.excitation(seed=0)``, 2 periods, 20 s
at 1 kHz) and a random validation trajectory (half the limits, 10 s). Per seed:

- ``wb.identify`` (filtering, WLS, HAC covariance, consistent fit): wall time, NRMSE per joint,
  coverage of its 95 % intervals and of the naive WLS ones; the URDF model's NRMSE;
- the baseline: the same prepared rows, plain OLS only (``numpy.linalg.lstsq``), its time;
- FIGAROH (PyPI ``figaroh``, when it imports) on the same log, as its ``BaseIdentification.solve``
  does it (``bench/figaroh_pipeline.py``: its filter, differentiation, regressor, decimation,
  double QR, OLS and relative std): its wall time, the ratio ``identify_s / figaroh_s``, and its
  held-out NRMSE on the same metric; then FIGAROH's physically consistent fit (its
  ``physical_fit.solve_direct_effort_fit``, an LMI per link, picos + CVXOPT) on the same rows: the
  ratio against FIGAROH's OLS plus SDP (``time_ratio_identify_over_figaroh_with_sdp``, the like-for-
  like comparison, since ``wb.identify`` includes a consistent fit) and its NRMSE.

Also the median relative standard deviation of the base parameters (the reported one and the
HAC one without the leverage correction and processing term), against the coverage.

Run: ``python bench/bench_identify.py [out_dir]`` or ``workbench bench --only identify``.
"""
from __future__ import annotations

import json
import os
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

RESULTS = Path(__file__).resolve().parent / "results"
SEEDS = (0, 1, 2, 3, 4)
#: ``BENCH_IDENTIFY_SEEDS=0-19`` (or ``0,3,7``) runs other seeds (the guide's twenty-seed study).
SEEDS_ENV = "BENCH_IDENTIFY_SEEDS"


def _seeds():
    text = os.environ.get(SEEDS_ENV, "").strip()
    if not text:
        return SEEDS
    if "-" in text:
        a, b = (int(x) for x in text.split("-"))
        return tuple(range(a, b + 1))
    return tuple(int(x) for x in text.split(","))
DRIVE = {"armature": [0.5, 0.5, 0.3, 0.05, 0.05, 0.05], "damping": [2.0, 2.0, 1.5, 0.3, 0.3, 0.3],
         "frictionloss": [3.0, 3.0, 2.0, 0.5, 0.5, 0.5]}


def _load():
    try:
        return list(os.getloadavg())
    except OSError:
        return None


def _nrmse(pred, ref):
    return np.sqrt(np.mean((pred - ref) ** 2, 0)) / np.sqrt(np.mean(ref ** 2, 0))


def _figaroh():
    """The FIGAROH pipeline module, or the reason it cannot run."""
    try:
        import figaroh  # noqa: F401

        sys.path.insert(0, str(Path(__file__).resolve().parent))
        import figaroh_pipeline

        return figaroh_pipeline, None
    except ImportError as exc:
        return None, f"not run: {exc}"


def run(out_dir):
    from importlib.metadata import version

    import pinocchio as pin

    import workbench as wb
    from workbench.ident import data as logs
    from workbench.ident import synthetic
    from workbench.ident.columns import base_set, columns

    out_dir = Path(out_dir)
    load0 = _load()
    ur5 = wb.load_robot("ur5")
    ex = wb.excitation(ur5, periods=2, seed=0)
    va = wb.ident.random_excitation(ur5, seed=5, fraction=0.5)
    fig, why = _figaroh()
    rows = []
    for seed in _seeds():
        with tempfile.TemporaryDirectory() as tmp:
            true = wb.load_robot(synthetic.perturbed_urdf(ur5, Path(tmp) / "true.urdf", seed=seed))
            D = synthetic.mujoco_log(ur5, true, ex, DRIVE, seed=10 + seed)
            V = synthetic.mujoco_log(ur5, true, va, DRIVE, seed=20 + seed)
        t0 = time.perf_counter()
        ident = wb.identify(ur5, D)
        t_ident = time.perf_counter() - t0
        t0 = time.perf_counter()  # baseline: prepared rows, plain OLS
        cols = columns(ur5)
        base = base_set(cols)
        p = logs.prepare(logs.as_log(ur5, D))
        W = cols.numeric(p.q.T, p.qd.T, p.qdd.T)[:, base.columns]
        beta_ols = np.linalg.lstsq(W, p.tau.ravel(), rcond=None)[0]
        t_ols = time.perf_counter() - t0
        xt = synthetic.true_parameters(ident.columns, true, DRIVE)
        bt = ident.base.grouping @ xt
        z = np.abs(ident.fit.beta - bt)
        pv = logs.prepare(logs.as_log(ur5, {"t": V["t"], "q": V["q"], "tau": V["tau_true"]}), decimate=1)
        pred = logs.lowpass(ident.predict(pv.q, pv.qd, pv.qdd), pv.rate, pv.cutoff)
        Wv = cols.numeric(pv.q.T, pv.qd.T, pv.qdd.T)[:, base.columns]
        pred_ols = logs.lowpass((Wv @ beta_ols).reshape(-1, 6), pv.rate, pv.cutoff)
        d = ur5.model.createData()
        nom = np.array([pin.rnea(ur5.model, d, pv.q[i], pv.qd[i], pv.qdd[i]) for i in range(pv.t.size)])
        nom = logs.lowpass(nom, pv.rate, pv.cutoff)
        extra = {}
        if fig is not None:
            fpredict, finfo = fig.identify(ur5, D["t"], D["q"], D["tau"], cutoff=pv.cutoff, sdp=True)
            fpred = logs.lowpass(fpredict(pv.q, pv.qd, pv.qdd), pv.rate, pv.cutoff)
            sdp = finfo.pop("sdp")
            spredict = sdp.pop("predict")
            extra = {"figaroh_s": finfo["seconds"], "time_ratio_identify_over_figaroh": t_ident / finfo["seconds"],
                     "nrmse_figaroh": _nrmse(fpred, pv.tau).tolist(), "figaroh": finfo,
                     "figaroh_with_sdp_s": sdp["seconds_with_ols"],
                     "time_ratio_identify_over_figaroh_with_sdp": t_ident / sdp["seconds_with_ols"],
                     "figaroh_sdp": sdp}
            if spredict is not None:
                spred = logs.lowpass(spredict(pv.q, pv.qd, pv.qdd), pv.rate, pv.cutoff)
                extra["nrmse_figaroh_sdp"] = _nrmse(spred, pv.tau).tolist()
        rel = np.abs(ident.fit.beta)
        rows.append({"seed": seed, "identify_s": t_ident, "ols_baseline_s": t_ols, **extra,
                     "median_relative_std": float(np.median(ident.fit.std / rel)),
                     "median_relative_std_hac": float(np.median(ident.fit.std_hac / rel)),
                     "coverage_95_hac": float(np.mean(z <= 1.959964 * ident.fit.std_hac)),
                     "nrmse": _nrmse(pred, pv.tau).tolist(), "nrmse_ols_baseline": _nrmse(pred_ols, pv.tau).tolist(),
                     "nrmse_urdf_model": _nrmse(nom, pv.tau).tolist(),
                     "coverage_95": float(np.mean(z <= 1.959964 * ident.fit.std)),
                     "coverage_95_naive": float(np.mean(z <= 1.959964 * ident.fit.std_naive)),
                     "condition_number": ident.condition_number, "consistent": ident.consistent_info["status"],
                     "coulomb_smoothing_velocity": ident.smoothing.tolist(), "coulomb_lead_s": ident.lead.tolist()})
        print(json.dumps({k: rows[-1].get(k) for k in ("seed", "identify_s", "figaroh_s", "figaroh_with_sdp_s", "coverage_95",
                                                        "coverage_95_naive", "nrmse_figaroh_sdp")}
                         | {"nrmse": np.round(rows[-1]["nrmse"], 4).tolist()}), flush=True)
    result = {
        "robot": "ur5", "drive": DRIVE, "excitation_condition_number": ex.condition_number,
        "runs": rows,
        "coverage_95": [r["coverage_95"] for r in rows],
        "coverage_95_naive": [r["coverage_95_naive"] for r in rows],
        "max_nrmse_per_joint": np.max([r["nrmse"] for r in rows], axis=0).tolist(),
        "median_identify_s": float(np.median([r["identify_s"] for r in rows])),
        "min_coverage_95": min(r["coverage_95"] for r in rows),
        "median_relative_std": float(np.median([r["median_relative_std"] for r in rows])),
        "median_relative_std_hac": float(np.median([r["median_relative_std_hac"] for r in rows])),
        "figaroh": why or f"figaroh {version('figaroh')}, bench/figaroh_pipeline.py",
        **({"median_time_ratio_identify_over_figaroh": float(np.median([r["time_ratio_identify_over_figaroh"] for r in rows])),
            "max_nrmse_per_joint_figaroh": np.max([r["nrmse_figaroh"] for r in rows], axis=0).tolist(),
            "median_time_ratio_identify_over_figaroh_with_sdp": float(np.median(
                [r["time_ratio_identify_over_figaroh_with_sdp"] for r in rows])),
            "figaroh_sdp_accepted": [r["figaroh_sdp"]["accepted"] for r in rows],
            **({"max_nrmse_per_joint_figaroh_sdp": np.max([r["nrmse_figaroh_sdp"] for r in rows], axis=0).tolist()}
               if all("nrmse_figaroh_sdp" in r for r in rows) else {})} if fig else {}),
        "load_average_before": load0, "load_average_after": _load(),
        "machine": {"python": platform.python_version(), "cpus": os.cpu_count()},
    }
    (out_dir / "identify.json").write_text(json.dumps(result, indent=2) + "\n")
    return result


if __name__ == "__main__":
    from workbench.cli.bench import run_into

    run_into(run, sys.argv[1] if len(sys.argv) > 1 else RESULTS)
