"""The compiled sampled-data loop (``sampling.plant_solver = "dopri5"``, workbench.sim.sampled_loop)
against the Python loop with the CVODES plant (an independent route: another integrator, the
sensor and actuator in numpy), and its own rules checked on its outputs."""
from __future__ import annotations

import warnings

import numpy as np
import pytest
from click.testing import CliRunner

import workbench as wb
from workbench.cli import cli
from workbench.sim.sampled import SampledDataWarning

FUSED = {"plant_solver": "dopri5"}  # the default, named: these tests compare it with the CVODES plant
CVODES = {"plant_solver": "adams"}


def _pd(observer=None, horizon=0.2, solver=None, **kw):
    """Thesis arm, PD + gravity on a sinusoid (cheap: 2 joints)."""
    extra = {"solver": solver} if solver else {}
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), observer=observer,
                     reference=wb.references.sinusoid(amplitude=0.3, omega=2.0), horizon=horizon,
                     grid_step=horizon / 200, name="pd_fused" + ("_obs" if observer else ""), **extra, **kw)


@pytest.mark.parametrize("observer", [None, "luenberger"])
@pytest.mark.parametrize("method", ["euler", "rk4"])
def test_fused_loop_equals_the_python_loop_on_cvodes(observer, method):
    d = _pd(wb.observers.luenberger() if observer else None)
    a = wb.simulate(d, sampling={"rate": 500.0, "method": method, **CVODES})
    b = wb.simulate(d, sampling={"rate": 500.0, "method": method, **FUSED})
    assert "cvodes" in a.parameters["solver"]["method"].lower(), a.parameters["solver"]
    assert a.summary["status"] == b.summary["status"] == "ok", (a.summary["status"], b.summary["status"])
    assert "Dormand-Prince" in b.parameters["solver"]["method"]
    # both integrators are error controlled to the design's tolerances (rtol 1e-7 by default)
    for key in ("q", "qd"):
        assert np.max(np.abs(a.x[key] - b.x[key])) < 1e-6, key
    for key in ("tau", "tau_c", "z", "y", "yd"):
        assert np.allclose(a.samples[key], b.samples[key], rtol=1e-6, atol=1e-6), key
    assert np.array_equal(a.samples["t"], b.samples["t"])
    st = b.summary["solver_stats"]
    # one right-hand side call to start each interval, six per step (the seventh stage is the next first)
    assert st["intervals"] >= a.samples["t"].size and st["rhs_calls"] == st["intervals"] + 6 * (st["steps"] + st["rejected_steps"]), st
    if observer:
        assert np.max(np.abs(a.x["qhat"] - b.x["qhat"])) < 1e-6


def _tol(tol):
    """Long intervals (20 Hz, no grid point between samples) on a fast reference: the step size matters
    (the sampled loop is unstable at this period, so errors grow: fine for comparing integrators over 0.5 s)."""
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=30.0, Kd=5.0),
                     reference=wb.references.sinusoid(amplitude=0.5, omega=6.0), horizon=0.5, grid_step=0.05,
                     name="pd_fused_tol", solver={"abstol": tol, "reltol": tol})


def test_error_control_is_real():
    """Tighter tolerances bring the fused loop closer to a tight CVODES reference (the step size
    adapts: more steps, and the error falls with the tolerance)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SampledDataWarning)
        ref = wb.simulate(_tol(1e-12), sampling={"rate": 20.0, **CVODES})
        runs = {tol: wb.simulate(_tol(tol), sampling={"rate": 20.0, **FUSED}) for tol in (1e-2, 1e-5, 1e-9)}
    errs, steps = [], []
    for tol, r in runs.items():
        assert r.summary["status"] == "ok"
        errs.append(float(np.max(np.abs(r.x["q"] - ref.x["q"]))))
        steps.append(r.summary["solver_stats"]["steps"])
    assert errs[0] > 10 * errs[1] > 100 * errs[2] and errs[2] < 1e-8, errs
    assert steps[0] < steps[1] < steps[2], steps


def test_quantization_noise_delay_and_actuator_rules():
    """The fused loop's readings and torques follow the documented rules (checked on its own outputs:
    the reading is the nearest encoder step of q(t_k) plus the seeded draws; the applied torque is the
    delayed command, saturated, then rate limited)."""
    seed, counts, d_ = 11, 2**12, 2
    d = _pd(horizon=0.2)
    r = wb.simulate(d, sampling={"rate": 1000.0, "delay": d_, **FUSED},
                    sensor={"encoder_counts": counts, "noise_std": 1e-4, "velocity_noise_std": 1e-3, "seed": seed},
                    actuator={"u_max": [1.0, 0.5], "rate_limit": 80.0})
    assert r.summary["status"] == "ok"
    s, K = r.samples, r.samples["t"].size
    rng = np.random.default_rng(seed)
    npos, nvel = rng.standard_normal((K, 2)) * 1e-4, rng.standard_normal((K, 2)) * 1e-3
    step = 2 * np.pi / counts
    k = np.searchsorted(r.t, s["t"])  # grid points at the samples (grid step = 1 ms, rate 1 kHz)
    assert np.allclose(r.t[k], s["t"], rtol=0, atol=1e-12)
    q, qd = r.x["q"][k], r.x["qd"][k]
    assert np.allclose(s["y"], np.rint(q / step) * step + npos, rtol=0, atol=1e-12), f"seed {seed}"
    assert np.allclose(s["yd"], qd + nvel, rtol=0, atol=1e-12), f"seed {seed}"
    tc, ta = s["tau_c"], s["tau"]
    want = np.empty_like(ta)
    for i in range(K):
        a = np.clip(tc[i - d_] if i >= d_ else tc[0], [-1.0, -0.5], [1.0, 0.5])
        if i > 0:
            a = np.clip(a, want[i - 1] - 80.0e-3, want[i - 1] + 80.0e-3)
        want[i] = a
    assert np.array_equal(ta, want)
    assert r.summary["saturated_fraction"] > 0
    # the same run on the Python loop (CVODES plant) gives the same torques up to the integrators
    b = wb.simulate(d, sampling={"rate": 1000.0, "delay": d_, **CVODES},
                    sensor={"noise_std": 1e-4, "velocity_noise_std": 1e-3, "seed": seed},
                    actuator={"u_max": [1.0, 0.5], "rate_limit": 80.0})
    c = wb.simulate(d, sampling={"rate": 1000.0, "delay": d_, **FUSED},
                    sensor={"noise_std": 1e-4, "velocity_noise_std": 1e-3, "seed": seed},
                    actuator={"u_max": [1.0, 0.5], "rate_limit": 80.0})
    assert np.allclose(b.samples["tau"], c.samples["tau"], rtol=0, atol=1e-5), f"seed {seed}"


def test_continuous_joints_read_through_atan2():
    """kinova (3 continuous joints, nq = 9, nv = 6): the compiled loop reads (cos, sin) of the quantized
    angle as the Python loop does."""
    r = wb.load_robot("kinova")
    d = wb.Design(r, wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), horizon=0.004, grid_step=0.0002, name="kinova_fused")
    counts = 4096
    kw = {"sensor": {"encoder_counts": counts}}
    a = wb.simulate(d, sampling={"rate": 50000.0, "method": "euler", **CVODES}, **kw)
    b = wb.simulate(d, sampling={"rate": 50000.0, "method": "euler", **FUSED}, **kw)
    assert b.summary["status"] == "ok", b.summary["status"]
    # (the encoder grid itself: tests/test_sampled.py, on both plant solvers)
    assert np.allclose(a.samples["y"], b.samples["y"], rtol=0, atol=1e-12)
    assert np.max(np.abs(a.x["q"] - b.x["q"])) < 1e-7


def test_divergence_ends_with_a_status():
    L = np.vstack([2e4 * np.eye(2), 1e8 * np.eye(2)])  # error poles at -1e4: explicit Euler at 1 kHz is unstable
    d = _pd(wb.observers.luenberger(L=L), horizon=0.2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = wb.simulate(d, sampling={"rate": 1000.0, "method": "euler", **FUSED})
    st = r.summary["status"]
    assert st.startswith("diverged at t = ") and ("beyond" in st or "not finite" in st), st
    t_fail = float(st.split("t = ")[1].split(" s")[0])
    assert 0 < t_fail < 0.2
    assert np.isnan(r.x["q"][-1]).all() and np.isfinite(r.x["q"][0]).all()


def test_cli_flag(tmp_path):
    path = tmp_path / "d.py"
    path.write_text("import workbench as wb\n\ndef design():\n"
                    "    return wb.Design('thesis-arm', wb.controllers.pd_gravity(Kp=30.0, Kd=5.0), horizon=0.05, "
                    "grid_step=0.001, name='cli_fused')\n")
    out = tmp_path / "out"
    res = CliRunner().invoke(cli, ["simulate", "--design", str(path), "--out", str(out), "--rate", "1000",
                                   "--plant-solver", "dopri5"])
    assert res.exit_code == 0, res.output
    res = CliRunner().invoke(cli, ["simulate", "--design", str(path), "--out", str(tmp_path / "o2"), "--rate", "1000",
                                   "--plant-solver", "dopri"])
    assert res.exit_code == 2 and len(res.output.strip().splitlines()) == 1, res.output


def test_sampled_sweeps_equal_serial_on_processes_and_dask():
    """A sweep over sampled-data settings of a design whose own [sampling] table picks the compiled loop:
    local processes and a Dask LocalCluster give the serial table (the tables travel to the workers:
    they do not show in the right-hand side probe)."""
    import pandas as pd

    from workbench.sim.sweep_plan import as_design

    d = as_design("ch5-hgo-case4").with_changes(horizon=0.1, sampling={"rate": 1000.0, **FUSED})
    kw = dict(grid={"sampling.rate": [1000.0, 5000.0], "sampling.delay": [0, 1]}, samples={"sensor.noise_std": [0.0, 1e-4]},
              worst=0)
    serial = wb.sweep(d, workers=1, **kw)
    assert (serial.table["status"] == "ok").all(), serial.table["status"].tolist()
    cols = serial.varied + serial.metrics + ["nsteps", "status"]
    # the compiled loop ran: a row equals the single run with the same settings on "dopri5", not on "adams"
    one = wb.simulate(d, sampling={"rate": 5000.0, "delay": 1}, sensor={"noise_std": 1e-4})
    other = wb.simulate(d, sampling={"rate": 5000.0, "delay": 1, **CVODES}, sensor={"noise_std": 1e-4})
    assert other.summary["rms_tracking_error"][0] != one.summary["rms_tracking_error"][0]
    row = serial.table[(serial.table["sampling.rate[0]"] == 5000.0) & (serial.table["sampling.delay[0]"] == 1)
                       & (serial.table["sensor.noise_std[0]"] == 1e-4)]
    assert row["rms_tracking_error[0]"].iloc[0] == one.summary["rms_tracking_error"][0]
    assert "Dormand-Prince" in one.parameters["solver"]["method"]
    procs = wb.sweep(d, workers=2, **kw)
    pd.testing.assert_frame_equal(serial.table[cols], procs.table[cols])
    distributed = pytest.importorskip("dask.distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        res = wb.sweep(d, client=client, **kw)
        assert res.info["mode"] == "dask"
    pd.testing.assert_frame_equal(serial.table[cols], res.table[cols])
