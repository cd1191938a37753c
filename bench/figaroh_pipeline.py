"""FIGAROH's identification on a workbench log, as its ``BaseIdentification.solve`` does it.

Used by ``bench/bench_identify.py`` (FIGAROH is PyPI ``figaroh``; not a dependency of the
workbench). FIGAROH's high-level classes read a YAML robot configuration and its own trajectory
files; the bench calls the functions those classes call, in the same order, on the same log:

1. ``identification_tools.low_pass_filter_data`` (zero-phase Butterworth, FIGAROH's default
   order 5, border trimming) on positions and torques. Its cutoff argument is scaled by
   ``ts / 2`` before ``scipy.signal.butter`` (a normalized frequency of ``ts f / 2``), so the
   argument that gives the workbench's 5 Hz cutoff is ``4 f`` = 20 at 1 kHz: the same band;
2. ``identification_tools.calculate_first_second_order_differentiation`` (forward differences);
3. ``regressor.build_regressor_basic`` with friction (viscous and ``sign(qd)`` Coulomb) and
   actuator inertia columns, per sample through ``pinocchio.computeJointTorqueRegressor``;
4. ``regressor.eliminate_non_dynaffect`` (zero columns);
5. ``scipy.signal.decimate(q=10, zero_phase=True)`` per joint and column, as ``_apply_decimation``;
6. ``QRDecomposer.double_decomposition`` (base parameters and their OLS estimate);
7. ``identification_tools.relative_stdev`` (the textbook covariance).

8. with ``sdp=True``, its physically consistent fit: ``physical_fit.build_problem`` on the decimated
   full regressor (every standard column steps 3-4 kept, the URDF's inertial parameters as its
   prior, zero drive terms) and ``physical_fit.solve_direct_effort_fit`` (a pseudo-inertia LMI per
   link, picos with CVXOPT: FIGAROH's ``select_stage: physical_fit`` estimator). Its YAML-driven
   classes call the same functions; the array API needs no YAML.

The time compared is that of steps 1-8 against the workbench's whole ``wb.identify`` (filtering,
WLS, covariance with its two variant fits, consistent fit, smoothing); steps 1-7 alone are timed
too.
"""
from __future__ import annotations

import time
from types import SimpleNamespace

import numpy as np

DECIMATION = 10
ORDER = 5


def _names(nv):
    pin_order = ["m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz"]
    names = [f"{p}{k}" for k in range(1, nv + 1) for p in pin_order]
    names += [f"fv{k}" for k in range(1, nv + 1)] + [f"fs{k}" for k in range(1, nv + 1)]
    names += [f"Ia{k}" for k in range(1, nv + 1)]
    return names


def identify(robot, t, q, tau, cutoff=5.0, sdp=False):
    """FIGAROH's base parameters from a log; returns ``(predict, info)``.

    ``predict(Q, V, A)`` gives the torques (N x n) of the estimate at states (N x n each). With
    ``sdp=True`` also ``info["sdp"]``: its physically consistent fit (step 8), with its own
    ``predict`` under ``"predict"`` (``None`` when the solve is not optimal).
    """
    import warnings

    from figaroh.identification.identification_tools import (
        calculate_first_second_order_differentiation, low_pass_filter_data, relative_stdev)
    from figaroh.tools.qrdecomposition import QRDecomposer
    from figaroh.tools.regressor import build_regressor_basic, eliminate_non_dynaffect
    from scipy import signal

    t0 = time.perf_counter()
    model = robot.model
    nv = model.nv
    ts = float(np.median(np.diff(t)))
    cfg = {"ts": ts, "cut_off_frequency_butterworth": 4.0 * cutoff,  # normalized ts * 4 f / 2 = f / (rate / 2)
           "has_friction": True, "has_actuator_inertia": True, "has_joint_offset": False,
           "is_joint_torques": True, "is_external_wrench": False, "act_idxv": list(range(nv))}
    qf = low_pass_filter_data(q, cfg, nbutter=ORDER)
    tauf = low_pass_filter_data(tau, cfg, nbutter=ORDER)
    qs, dq, ddq = calculate_first_second_order_differentiation(model, qf, cfg)
    tauf = tauf[:qs.shape[0]]
    rob = SimpleNamespace(model=model, data=model.createData())
    W = build_regressor_basic(rob, qs, dq, ddq, cfg)
    names = _names(nv)
    params = dict.fromkeys(names, 0.0)
    W_e, params_r = eliminate_non_dynaffect(W, params, tol_e=1e-6)
    keep = [names.index(p) for p in params_r]
    Ns = qs.shape[0]
    Wd, yd = [], []
    for j in range(nv):
        blk = W_e[j * Ns:(j + 1) * Ns]
        Wd.append(np.column_stack([signal.decimate(blk[:, c], q=DECIMATION, zero_phase=True) for c in range(blk.shape[1])]))
        yd.append(signal.decimate(tauf[:, j], q=DECIMATION, zero_phase=True))
    Wd, yd = np.vstack(Wd), np.concatenate(yd)
    dec = QRDecomposer()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        W_b, _, exprs, phi_b = dec.double_decomposition(yd, Wd, params_r)
        rel = relative_stdev(W_b, np.asarray(phi_b), yd)
    idx = list(dec.base_indices)
    seconds = time.perf_counter() - t0
    phi_b = np.asarray(phi_b, float)

    def predict(Q, V, A):
        N = Q.shape[0]
        Wv = build_regressor_basic(SimpleNamespace(model=model, data=model.createData()), Q, V, A, cfg)
        Wv = Wv[:, keep][:, idx]
        return (Wv @ phi_b).reshape(nv, N).T  # joint-major rows

    info = {"seconds": seconds, "base_parameters": int(len(phi_b)), "rows": int(yd.size),
            "median_relative_std_percent": float(np.median(rel)),
            "cutoff_argument": cfg["cut_off_frequency_butterworth"]}
    if sdp:
        info["sdp"] = _physical_fit(robot, Wd, yd, params_r, keep, cfg)
        info["sdp"]["seconds_with_ols"] = seconds + info["sdp"]["seconds"]
    return predict, info


def _physical_fit(robot, Wd, yd, params_r, keep, cfg):
    """Step 8 (module docstring): FIGAROH's direct effort fit with a pseudo-inertia LMI per link."""
    from figaroh.identification.physical_fit import build_problem, solve_direct_effort_fit
    from figaroh.tools.regressor import build_regressor_basic

    t0 = time.perf_counter()
    model = robot.model
    nv = model.nv
    joints = [str(k) for k in range(1, nv + 1)]
    split = [(p.rstrip("0123456789"), p[len(p.rstrip("0123456789")):]) for p in params_r]
    names = [f"{key}_{k}" for key, k in split]  # FIGAROH's physical-fit naming: <key>_<joint>
    prior_of = {}
    for k in range(1, nv + 1):
        dyn = np.asarray(model.inertias[k].toDynamicParameters(), float)
        for key, v in zip(["m", "mx", "my", "mz", "Ixx", "Ixy", "Iyy", "Ixz", "Iyz", "Izz"], dyn):
            prior_of[f"{key}_{k}"] = float(v)
    prior = np.array([prior_of.get(n, 0.0) for n in names])
    problem = build_problem(Wd, yd, names, joints, prior=prior)
    rec = solve_direct_effort_fit(problem, solver="cvxopt")
    seconds = time.perf_counter() - t0
    out = {"seconds": seconds, "status": rec.solver_status, "accepted": bool(rec.accepted),
           "solver": "picos + cvxopt", "predict": None}
    if rec.theta is not None:
        order = [problem.params_std.index(n) for n in names]
        theta = np.asarray(rec.theta, float)[order]

        def predict(Q, V, A):
            N = Q.shape[0]
            Wv = build_regressor_basic(SimpleNamespace(model=model, data=model.createData()), Q, V, A, cfg)
            return (Wv[:, keep] @ theta).reshape(nv, N).T

        out["predict"] = predict
    return out
