"""Sampled-data simulation (workbench.sim.sampled): convergence to the continuous run at the
measured order, seeded sensor models, the delay and actuator rules, divergence, bad input,
the plant-only ODE against the closed loop's, scenario tables, CLI flags and sweeps."""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

import workbench as wb
from workbench.cli import cli
from workbench.sim.sampled import SampledDataWarning
from workbench.sim.sampled_parts import plant_loop

RATES = (250.0, 500.0, 1000.0, 2000.0)


def _pd(observer=None, horizon=0.4, **kw):
    """Thesis arm, PD + gravity on a sinusoid (cheap: 2 joints)."""
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), observer=observer,
                     reference=wb.references.sinusoid(amplitude=0.3, omega=2.0), horizon=horizon,
                     grid_step=horizon / 400, name="pd_sampled" + ("_obs" if observer else ""), **kw)


def _orders(design, method, key="q"):
    cont = wb.simulate(design)
    errs = []
    for r in RATES:
        res = wb.simulate(design, sampling={"rate": r, "method": method})
        assert res.summary["status"] == "ok", res.summary["status"]
        errs.append(float(np.max(np.abs(res.x[key] - cont.x[key]))))
    errs = np.array(errs)
    return errs, np.log2(errs[:-1] / errs[1:])


@pytest.mark.parametrize("observer", [None, "luenberger"])
@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_converges_to_the_continuous_run_at_first_order(observer, method):
    """The loop error vs the continuous run halves with the period: order ~1 for both methods, the
    zero-order hold of the torque (an O(dt) perturbation) being first order whatever the step."""
    d = _pd(wb.observers.luenberger() if observer else None)
    errs, orders = _orders(d, method)
    assert np.all(errs > 0) and errs[-1] < 2e-3, errs
    # first order asymptotically (the finest pair); the coarsest pair may show the observer's own higher-order error
    assert 0.85 < orders[-1] < 1.2 and np.all((orders > 0.8) & (orders < 1.5)), (method, observer, errs, orders)
    if observer:  # the estimate converges too
        e2, o2 = _orders(d, method, "qhat")
        assert 0.8 < o2[-1] < 1.25 and np.all((o2 > 0.7) & (o2 < 1.6)), (e2, o2)


def test_continuous_run_unchanged_without_tables():
    d = _pd()
    r1, r2 = wb.simulate(d), wb.simulate(d, sampling=None, sensor=None, actuator=None)
    assert r1.samples is None and r2.samples is None and "status" not in r1.summary
    assert np.array_equal(r1.x["q"], r2.x["q"])


def test_quantization_and_noise_are_seeded_and_reproducible():
    d = _pd(horizon=0.2)
    counts = 2**12
    q0 = wb.simulate(d, sensor={"encoder_counts": counts})
    res = 2 * np.pi / counts
    y = q0.samples["y"]
    assert np.allclose(y / res, np.round(y / res), rtol=0, atol=1e-9), "quantized y is not on the encoder grid"
    # the reading is the nearest encoder step of the true q(t_k) (grid points at the samples)
    k = np.searchsorted(q0.t, q0.samples["t"])
    assert np.allclose(q0.t[k], q0.samples["t"])
    assert np.all(np.abs(y - q0.x["q"][k]) <= res / 2 + 1e-12)
    seed = 1234
    kw = {"sensor": {"noise_std": 1e-3, "velocity_noise_std": 1e-2, "seed": seed}}
    a, b = wb.simulate(d, **kw), wb.simulate(d, **kw)
    for key in ("y", "yd", "tau", "z"):
        assert np.array_equal(a.samples[key], b.samples[key]), f"seed {seed}: {key} differs between two runs"
    assert np.array_equal(a.x["q"], b.x["q"]), f"seed {seed}"
    c = wb.simulate(d, sensor={"noise_std": 1e-3, "velocity_noise_std": 1e-2, "seed": seed + 1})
    assert not np.array_equal(a.samples["y"], c.samples["y"]), f"seeds {seed} and {seed + 1} give the same noise"
    # the noise is what the documented draws say: position draws (K, nv) first, then velocity draws
    K = a.samples["t"].size
    rng = np.random.default_rng(seed)
    npos, nvel = rng.standard_normal((K, 2)) * 1e-3, rng.standard_normal((K, 2)) * 1e-2
    k = np.searchsorted(a.t, a.samples["t"])
    assert np.allclose(a.samples["y"] - a.x["q"][k], npos, rtol=0, atol=1e-12), f"seed {seed}"
    assert np.allclose(a.samples["yd"] - a.x["qd"][k], nvel, rtol=0, atol=1e-12), f"seed {seed}"
    assert a.parameters["sensor"]["seed"] == seed and a.summary["sampling"]["noise_std"] == 1e-3


@pytest.mark.parametrize("delay", [1, 3])
def test_delay_shifts_the_applied_torque_by_whole_samples(delay):
    d = _pd(horizon=0.2)
    r = wb.simulate(d, sampling={"rate": 500.0, "delay": delay})
    tc, ta = r.samples["tau_c"], r.samples["tau"]
    assert np.array_equal(ta[delay:], tc[:-delay])
    assert np.array_equal(ta[:delay], np.repeat(tc[:1], delay, axis=0))
    r0 = wb.simulate(d, sampling={"rate": 500.0})
    assert np.array_equal(r0.samples["tau"], r0.samples["tau_c"])
    assert not np.allclose(r.x["q"], r0.x["q"])  # the delay changes the loop
    # on the output grid: the torque applied at the last sample, held
    k = np.clip(np.searchsorted(r.samples["t"], r.t + 1e-12, side="right") - 1, 0, None)
    assert np.array_equal(r.x["tau"], ta[k])


def test_actuator_saturation_and_rate_limit():
    d = _pd(horizon=0.2)
    r = wb.simulate(d, sampling={"rate": 1000.0}, actuator={"u_max": [1.0, 0.5], "rate_limit": 50.0})
    ta = r.samples["tau"]
    assert np.all(np.abs(ta) <= np.array([1.0, 0.5]) + 1e-15)
    assert np.all(np.abs(np.diff(ta, axis=0)) <= 50.0 * 1e-3 + 1e-12)
    assert r.summary["saturated_fraction"] > 0
    assert r.parameters["actuator"] == {"u_max": [1.0, 0.5], "rate_limit": [50.0, 50.0]}


def test_plant_ode_equals_the_closed_loops():
    """The plant-only ODE (torque a parameter) against the closed loop's (q, qd) derivative at the torque
    the closed loop applies, at seeded random states."""
    seed = 7
    rng = np.random.default_rng(seed)
    d = _pd(disturbance=None, uncertainty=0.2)
    cl, pl = d.closed_loop(), plant_loop(d)
    p = d.parameter_values()
    pp = pl.pack_params({"plant": {"theta": list(p[cl.param_slices()["plant.theta"]])}})
    tau_sl = pl.param_slices()["controller.tau"]
    for _ in range(5):
        t, x = float(rng.uniform(0, 1)), rng.normal(size=cl.nx)
        tau = np.asarray(cl.outputs(t, x, p)[0]).ravel()
        pp[tau_sl] = tau
        want = np.asarray(cl.rhs(t, x, p)).ravel()[:4]
        got = np.asarray(pl.rhs(t, x[:4], pp)).ravel()
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12), f"seed {seed}"


def test_unstable_rate_warns_and_diverges_with_a_status():
    L = np.vstack([2e4 * np.eye(2), 1e8 * np.eye(2)])  # error poles at -1e4
    d = _pd(wb.observers.luenberger(L=L), horizon=0.2)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        r = wb.simulate(d, sampling={"rate": 1000.0, "method": "euler"})
    assert r.summary["status"].startswith("diverged at t = "), r.summary["status"]
    assert "CVODES" not in r.summary["status"] or "failed" in r.summary["status"]
    assert np.isnan(r.x["q"][-1]).all()
    msgs = [str(w.message) for w in caught if issubclass(w.category, SampledDataWarning)]
    assert any("largest stable period" in m for m in msgs), msgs


def test_warning_limits_are_cached_per_horizon():
    """The limits behind the warning are the worst over the reference's samples in the run's
    horizon: runs of one design at two horizons cache two entries, each equal to a direct
    ``rate_limits`` call over that horizon (the report's deployment run reads them back)."""
    from workbench.sim.sampled_parts import WARNING_SAMPLES, rate_limits_key

    d = _pd(wb.observers.luenberger(), horizon=0.4)
    for T in (0.4, 0.2):
        wb.simulate(d, horizon=T, sampling={"rate": 500.0, "method": "euler"})
    cache = d.closed_loop().cached("sampled_rate_limits", dict)
    for T in (0.4, 0.2):
        dT = d.with_changes(keep_closed_loop=True, horizon=T)
        lim = cache[rate_limits_key(dT, "euler")]
        direct = dT.rate_limits(samples=WARNING_SAMPLES)
        assert lim["closed_loop"] == direct["closed_loop"] and lim["observer"] == direct["observer"], T


BAD = [
    ({"sampling": {"rate": 0.0}}, "sampling.rate"),
    ({"sampling": {"rate": -10.0}}, "sampling.rate"),
    ({"sampling": {"rate": float("nan")}}, "sampling.rate"),
    ({"sampling": {"rate": float("inf")}}, "sampling.rate"),
    ({"sampling": {"dt": 0.0}}, "sampling.dt"),
    ({"sampling": {"delay": 1.5}}, "whole number"),
    ({"sampling": {"delay": -1}}, "whole number"),
    ({"sampling": {"rat": 100.0}}, "unknown [sampling] key"),
    ({"sensor": {"encoder_count": 10}}, "unknown [sensor] key"),
    ({"actuator": {"umax": 1.0}}, "unknown [actuator] key"),
]


@pytest.mark.parametrize("tables, msg", BAD)
def test_bad_tables_refused(tables, msg):
    with pytest.raises(wb.WorkbenchError, match=msg.replace("[", r"\[").replace(".", r"\.")):
        wb.simulate(_pd(horizon=0.1), **tables)


def test_zoh_on_a_nonlinear_observer_refused():
    with pytest.raises(wb.WorkbenchError, match="zoh"):
        wb.simulate(_pd(wb.observers.luenberger(), horizon=0.1), sampling={"method": "zoh"})


SCENARIO = """
title = "sampled"
robot = "thesis-arm"
horizon = 0.1
[controller]
kind = "pd_gravity"
[sampling]
rate = 500.0
{extra}
"""


@pytest.mark.parametrize("extra, flags, msg", [
    ("", ["--rate", "0"], "sampling.rate"),
    ("", ["--rate", "nan"], "sampling.rate"),
    ("", ["--delay", "0.5"], "whole number"),
    ("bogus = 1", [], "unknown [sampling] key"),
    ("[sensor]\nnoise = 1.0", [], "unknown [sensor] key"),
    ("[actuator]\nlimit = 1.0", [], "unknown [actuator] key"),
])
def test_cli_bad_input_one_line_exit_2_nothing_written(tmp_path, extra, flags, msg):
    f = tmp_path / "s.toml"
    f.write_text(SCENARIO.format(extra=extra))
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["simulate", "--scenario", str(f), "--out", str(out)] + flags)
    assert r.exit_code == 2, r.output
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and msg in lines[0], r.output
    assert not out.exists()


def test_scenario_tables_and_cli_flags(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(SCENARIO.format(extra="[sensor]\nencoder_counts = 4096\nseed = 3"))
    out = tmp_path / "out"
    r = CliRunner().invoke(cli, ["simulate", "--scenario", str(f), "--out", str(out), "--delay", "2", "--u-max", "3"])
    assert r.exit_code == 0, r.output
    s = json.loads((out / "summary.json").read_text())
    assert s["parameters"]["sampling"]["rate"] == 500.0 and s["parameters"]["sampling"]["delay"] == 2
    assert s["parameters"]["sensor"]["encoder_counts"] == 4096 and s["parameters"]["actuator"]["u_max"] == [3.0, 3.0]
    assert s["summary"]["status"] == "ok"
    head = (out / "samples.csv").read_text().splitlines()[0].split(",")
    assert head[:3] == ["t", "y1", "y2"] and "tau1" in head
    # --rate over a file's dt replaces it
    g = tmp_path / "dt.toml"
    g.write_text(SCENARIO.replace("rate = 500.0", "dt = 0.004").format(extra=""))
    r = CliRunner().invoke(cli, ["simulate", "--scenario", str(g), "--out", str(tmp_path / "o2"), "--rate", "1000"])
    assert r.exit_code == 0, r.output
    s = json.loads((tmp_path / "o2" / "summary.json").read_text())
    assert s["parameters"]["sampling"]["rate"] == 1000.0 and s["summary"]["n_samples"] == 100


def test_sweep_over_sampling_names():
    d = _pd(horizon=0.1)
    res = wb.sweep(d, grid={"sampling.rate": [250.0, 1000.0], "sampling.delay": [0, 2]},
                   samples={"sensor.noise_std": [0.0, 1e-4]}, workers=1, worst=0)
    t = res.table
    assert len(t) == 8 and (t["status"] == "ok").all(), t["status"].tolist()
    assert list(res.varied[:2]) == ["sampling.rate[0]", "sampling.delay[0]"]
    # a row equals the single run with the same settings
    one = wb.simulate(d, sampling={"rate": 1000.0, "delay": 2}, sensor={"noise_std": 1e-4})
    row = t[(t["sampling.rate[0]"] == 1000.0) & (t["sampling.delay[0]"] == 2) & (t["sensor.noise_std[0]"] == 1e-4)]
    assert np.isclose(row["rms_tracking_error[0]"].iloc[0], one.summary["rms_tracking_error"][0], rtol=1e-12)
    with pytest.raises(wb.WorkbenchError, match="whole number"):
        wb.sweep(d, grid={"sampling.delay": [0.5]}, workers=1, worst=0)


def test_fixed_step_plant_agrees_with_cvodes():
    """plant_solver = "rk4" (fixed RK4 steps between events, no error control) against the CVODES plant."""
    d = _pd(horizon=0.2)
    a = wb.simulate(d, sampling={"rate": 500.0, "plant_solver": "adams"})
    assert "cvodes" in a.parameters["solver"]["method"]
    b = wb.simulate(d, sampling={"rate": 500.0, "plant_solver": "rk4", "plant_substeps": 2})
    assert b.summary["status"] == "ok" and "RK4" in b.parameters["solver"]["method"]
    assert np.max(np.abs(a.x["q"] - b.x["q"])) < 1e-6
    with pytest.raises(wb.WorkbenchError, match="plant_substeps"):
        wb.simulate(d, sampling={"plant_solver": "rk4", "plant_substeps": 0})


@pytest.mark.parametrize("plant_solver", ["adams", "dopri5"])
def test_continuous_joints_are_read_as_quantized_angles(plant_solver):
    """A continuous joint (Pinocchio's (cos, sin)) is measured as (cos, sin) of its angle rounded to the
    encoder grid; revolute joints on the grid directly (kinova: 3 continuous joints, nq = 9, nv = 6)."""
    r = wb.load_robot("kinova")
    d = wb.Design(r, wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), horizon=0.004, grid_step=0.0002, name="kinova_sampled")
    counts = 4096
    res = wb.simulate(d, sampling={"rate": 50000.0, "method": "euler", "plant_solver": plant_solver},
                      sensor={"encoder_counts": counts})
    assert res.summary["status"] == "ok", res.summary["status"]
    y, step = res.samples["y"], 2 * np.pi / counts
    kinds = set()
    for j in r.symbolic().kinematics.joints:
        kinds.add(j.kind)
        if j.kind == "continuous":
            c, s = y[:, j.idx_q], y[:, j.idx_q + 1]
            assert np.allclose(c**2 + s**2, 1.0, atol=1e-15)
            a = np.arctan2(s, c) / step
        else:
            a = y[:, j.idx_q] / step
        assert np.allclose(a, np.round(a), rtol=0, atol=1e-9), j.kind
    assert kinds == {"continuous", "revolute"}
