"""wb.sweep: table contract, metrics against simulate_design (fresh integrators, numpy signal
path), the initial state and nominal masses against the scenario route, failures as rows,
interruption, local processes and a real dask.distributed.LocalCluster equal to serial, the
worst-case certificate, and bad input (one line, exit 2)."""
from __future__ import annotations

import json
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest

import workbench as wb
from workbench.errors import WorkbenchError
from workbench.sim.simulation import run_scenario, simulate_design
from workbench.sim.signals import flatten_summary
from workbench.sim.sweep import SKIP_SUMMARY_KEYS, Runner, normal, uniform
from workbench.sim.sweep_plan import as_design

SC = "ch5-chgo-case4"
H = 0.5  # short horizon: every test stays fast


@pytest.fixture(scope="module")
def design():
    return as_design(SC).with_changes(horizon=H)


def _ref_row(res):
    return flatten_summary({k: v for k, v in res.summary.items() if k not in SKIP_SUMMARY_KEYS})


def _close(row, ref, what, tol=1e-9):
    for k, v in ref.items():
        assert abs(row[k] - v) <= tol * max(1.0, abs(v)), f"{what}: {k} = {row[k]!r}, expected {v!r}"


def test_table_contract_and_metrics_equal_simulate(design):
    seed = 11
    res = wb.sweep(design, samples={"plant.theta": "uniform(-0.2, 0.4)", "disturbance.t_on": uniform(0.1, 0.4)},
                   grid={"disturbance.amplitude[0]": [0.0, 4.0]}, n=3, seed=seed, workers=1, worst=2)
    tab = res.table
    assert len(tab) == 6
    assert res.varied == ["disturbance.amplitude[0]", "plant.theta[0]", "plant.theta[1]", "disturbance.t_on[0]"]
    for c in ("peak_abs_tau[0]", "peak_abs_tau[1]", "rms_tracking_error[1]", "max_abs_velocity_estimation_error[0]",
              "final_ahat", "saturated_fraction", "status"):
        assert c in tab.columns, c
    assert list(tab["disturbance.amplitude[0]"]) == [0.0] * 3 + [4.0] * 3  # grid point major, then the draws
    rng = np.random.default_rng(seed)
    th = rng.uniform(-0.2, 0.4, size=(3, 2))
    np.testing.assert_array_equal(tab[["plant.theta[0]", "plant.theta[1]"]].to_numpy()[:3], th, err_msg=f"seed {seed}")
    assert (tab["status"] == "ok").all(), tab["status"].tolist()
    # every row against simulate_design (fresh integrators, the numpy signal path): the same numbers
    for k in (0, 4):
        r = tab.iloc[k]
        ov = {"plant": {"theta": [r["plant.theta[0]"], r["plant.theta[1]"]]},
              "disturbance": {"t_on": r["disturbance.t_on[0]"], "amplitude": [r["disturbance.amplitude[0]"], 0.0, 4.0]}}
        ref = _ref_row(simulate_design(design, overrides=ov))
        _close(r.to_dict(), ref, f"row {k} (seed {seed})")
    assert len(res.trajectories) == 2
    k = res.worst(1)[0]
    t, sig = res.trajectories[k]
    assert abs(np.max(np.abs(sig["tau"])) - max(tab.loc[k, "peak_abs_tau[0]"], tab.loc[k, "peak_abs_tau[1]"])) < 1e-9


def test_initial_state_and_states_against_the_scenario_route(design):
    q0, qhat_off, ahat = [0.4, 0.1], [0.05, -0.02], 0.5
    res = wb.sweep(design, samples={"initial.q": np.array([q0]), "initial.qhat_offset": np.array([qhat_off]),
                                    "initial.ahat": np.array([[ahat]])}, workers=1, worst=0)
    ref = run_scenario(SC, horizon=H, initial={"q": q0, "qhat_offset": qhat_off, "ahat": ahat})
    _close(res.table.iloc[0].to_dict(), _ref_row(ref), "initial state")
    # the observer follows the plant's varied q(0) (its offset stays the scenario's 0)
    res2 = wb.sweep(design, samples={"initial.q[1]": np.array([0.3])}, workers=1, worst=0)
    ref2 = run_scenario(SC, horizon=H, initial={"q": [0.5, 0.3]})
    _close(res2.table.iloc[0].to_dict(), _ref_row(ref2), "initial.q[1]")


def test_nominal_masses_rebuild_per_value(design):
    res = wb.sweep(design, grid={"nominal.masses[1]": [1.0, 1.5]}, workers=1, worst=0)
    assert res.info["nominal_groups"] == 2
    for k, m2 in enumerate((1.0, 1.5)):
        ref = run_scenario(SC, horizon=H, nominal={"masses": [2.0, m2]})
        _close(res.table.iloc[k].to_dict(), _ref_row(ref), f"nominal m2={m2}")
    assert res.table.loc[0, "peak_abs_tau[0]"] != res.table.loc[1, "peak_abs_tau[0]"]


def test_solver_failure_is_a_row(design):
    d = design.with_changes(solver={"max_num_steps": 40})
    res = wb.sweep(d, grid={"observer.L4": [11.0, 1.0 + 100.0**4]}, workers=1, worst=1)
    st = res.table["status"].tolist()
    assert st[0] == "ok", st
    assert st[1].startswith("CVODES failed after t="), st
    assert np.isnan(res.table.loc[1, "peak_abs_tau[0]"])


def test_normal_draw_outside_the_bounds_is_a_row(design):
    res = wb.sweep(design, samples={"plant.theta[0]": normal(-0.9, 0.5)}, n=6, seed=2, workers=1, worst=0)
    bad = res.table["plant.theta[0]"] <= -1
    assert bad.any(), "seed 2 should draw theta <= -1"
    assert res.table.loc[bad, "status"].str.startswith("invalid: plant.theta must be > -1").all()
    assert (res.table.loc[~bad, "status"] == "ok").all()


def test_interrupt_keeps_finished_rows(design, monkeypatch):
    calls = {"n": 0}
    orig = Runner.run

    def run(self, x0, p, **kw):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return orig(self, x0, p, **kw)

    monkeypatch.setattr(Runner, "run", run)
    res = wb.sweep(design, samples={"plant.theta[0]": np.linspace(0, 0.2, 5)}, workers=1)
    assert res.interrupted
    assert res.table["status"].tolist() == ["ok", "ok"] + ["not run (interrupted)"] * 3
    assert np.isfinite(res.table.loc[1, "peak_abs_tau[0]"])


def _cmp_cols(res):
    return res.varied + res.metrics + ["nsteps", "status"]


def test_local_processes_equal_serial(design):
    kw = dict(samples={"plant.theta": "uniform(-0.2, 0.4)"}, n=8, seed=5, worst=0)
    a = wb.sweep(design, workers=1, **kw)
    b = wb.sweep(design, workers=2, **kw)
    assert b.info["mode"] == "local processes (2)"
    pd.testing.assert_frame_equal(a.table[_cmp_cols(a)], b.table[_cmp_cols(b)])


def test_dask_localcluster_equals_serial(design):
    distributed = pytest.importorskip("dask.distributed")
    kw = dict(samples={"plant.theta": "uniform(-0.2, 0.4)", "initial.q[0]": normal(0.5, 0.05)}, n=8, seed=9, worst=0)
    serial = wb.sweep(design, workers=1, **kw)
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        res = wb.sweep(design, client=client, **kw)
        assert res.info["mode"] == "dask" and res.info["workers"] == 2
    pd.testing.assert_frame_equal(serial.table[_cmp_cols(serial)], res.table[_cmp_cols(res)])


def test_dask_needs_a_rebuildable_design(design):
    d = design.with_changes(source=None)
    with pytest.raises(WorkbenchError, match="client= needs a design that Dask workers can rebuild"):
        wb.sweep(d, samples={"plant.theta[0]": [0.1]}, client=object())


def test_worst_case_certificate(design):
    res = wb.sweep(design, samples={"plant.theta": "uniform(-0.2, 0.2)"}, n=6, seed=1, workers=1, worst=0)
    box = {"plant.theta": (-0.2, 0.2)}
    wc = wb.worst_case.worst_case(design, box, metric="peak_abs_tau", bound=0.0, start=res, budget=12, seed=1)
    assert wc.verdict == "fails" and wc.status == "ok"
    # the certificate's value is the direct re-simulation at its point, and beats every sample
    ref = _ref_row(simulate_design(design, overrides={"plant": {"theta": [wc.point["plant.theta[0]"], wc.point["plant.theta[1]"]]}}))
    assert abs(wc.value - max(ref["peak_abs_tau[0]"], ref["peak_abs_tau[1]"])) < 1e-9
    best_sample = res.table[["peak_abs_tau[0]", "peak_abs_tau[1]"]].to_numpy().max()
    assert wc.value >= best_sample - 1e-12
    assert all(-0.2 <= v <= 0.2 for v in wc.point.values())
    assert wc.tau.shape[1] == 2 and "fails" in wc.statement()
    high = wb.worst_case.worst_case(design, box, bound=1e6, start=res, budget=4)
    assert high.verdict == "holds"


def test_worst_case_gradients_are_cvodes_sensitivities(design):
    """The gradient route's metric derivative (forward mode through CVODES) against central
    differences of the same metric on the sweep's route (compiled C, fresh integrators)."""
    import casadi as ca

    from workbench.sim.sweep import runner_for
    from workbench.sim.sweep_plan import Plan, sweep_targets
    from workbench.sim.worst_case import SURROGATES, metric_graph

    seed = 21
    rng = np.random.default_rng(seed)
    design = design.with_changes(solver={"abstol": 1e-12, "reltol": 1e-11})  # FD noise ~ tolerance / h
    runner = runner_for(design)
    cols = ["plant.theta[0]", "plant.theta[1]", "controller.gamma_a[0]"]
    plan = Plan(design, cols, sweep_targets(design))
    v, a = metric_graph(runner, plan, SURROGATES["rms_tracking_error"], 0, runner.grid(plan.p_base)[1])
    J = ca.Function("J", [v], [ca.jtimes(a, v, ca.DM.eye(len(cols)))])  # forward mode: CVODES forward sensitivities
    x = np.array([rng.uniform(-0.1, 0.2), rng.uniform(-0.1, 0.2), 0.03])
    g = np.array(J(x)).ravel()

    def m(xx):
        p, x0 = plan.point(xx)
        return runner.run(x0, p)[0]["rms_tracking_error[0]"]

    for j, h in enumerate((1e-3, 1e-3, 1e-4)):
        e = np.eye(3)[j] * h
        fd = (m(x + e) - m(x - e)) / (2 * h)
        assert abs(g[j] - fd) <= 1e-5 * max(abs(fd), 1e-3), f"seed {seed}: d/d{cols[j]}: {g[j]} vs {fd}"


def test_worst_case_ipopt_route(design):
    box = {"plant.theta": (-0.2, 0.2)}
    wc = wb.worst_case.worst_case(design, box, metric="peak_abs_tau", bound=0.0, budget=12, starts=1, method="ipopt")
    assert wc.verdict == "fails" and "IPOPT" in wc.evidence["method"] and "CVODES forward sensitivities" in wc.evidence["method"]
    ref = _ref_row(simulate_design(design, overrides={"plant": {"theta": [wc.point["plant.theta[0]"], wc.point["plant.theta[1]"]]}}))
    assert abs(wc.value - max(ref["peak_abs_tau[0]"], ref["peak_abs_tau[1]"])) < 1e-9
    st = wc.evidence["starts"][0]
    assert wc.value >= st["start_value"] - 1e-12 and st["ipopt_status"]
    with pytest.raises(WorkbenchError, match="method='ipopt' needs a box over parameters"):
        wb.worst_case.worst_case(design, {"initial.q[0]": (0.4, 0.6)}, method="ipopt", budget=2)


@pytest.mark.parametrize("kw, msg", [
    ({"samples": {"plant.thetaa": "uniform(0, 1)"}, "n": 2}, "unknown parameter 'plant.thetaa'"),
    ({"samples": {"plant.theta": "uniform(0.4, -0.2)"}, "n": 2}, "lo <= hi"),
    ({"samples": {"plant.theta": np.zeros((3, 3))}}, r"must have shape \(runs, 2\), got \(3, 3\)"),
    ({"samples": {"plant.theta[2]": [0.1]}}, "index 2 out of range"),
    ({"samples": {"plant.theta": "uniform(0, 1)"}}, "need n="),
    ({"samples": {"plant.theta": [[0.1, 0.1]], "initial.q[0]": [0.1, 0.2]}}, "has 2 runs"),
    ({"grid": {"nosuch.x": [1.0]}}, "unknown parameter 'nosuch.x'"),
    ({"samples": {"plant.theta[0]": [-2.0]}}, "plant.theta must be > -1"),
    ({"samples": {"plant.theta": "uniform(-1.5, 0.2)"}, "n": 2}, r"plant.theta = uniform\(-1.5, 0.2\): plant.theta must be > -1"),
    ({"samples": {"plant.theta": "normal(0, -1)"}, "n": 2}, "sd >= 0"),
    ({"samples": {"plant.theta": "triangle(0, 1)"}, "n": 2}, "cannot read distribution"),
    ({}, "needs samples=, grid="),
])
def test_bad_input(design, kw, msg):
    with pytest.raises(WorkbenchError, match=msg):
        wb.sweep(design, workers=1, **kw)


def _cli(*args, timeout=60):
    t0 = time.perf_counter()
    p = subprocess.run([sys.executable, "-m", "workbench.cli", "sweep", *args], capture_output=True, text=True, timeout=timeout)
    return p, time.perf_counter() - t0


@pytest.mark.parametrize("args, msg", [
    (["--sample", "plant.theta=uniform(0.4,-0.2)", "--n", "2"], "lo <= hi"),
    (["--sample", "plant.nope=uniform(0,1)", "--n", "2"], "unknown parameter"),
    (["--sample", "plant.theta=uniform(0,1)", "--n", "2", "--scheduler", "tcp://127.0.0.1:9"], "cannot reach the Dask scheduler"),
])
def test_cli_bad_input_one_line_exit_2(tmp_path, args, msg):
    p, wall = _cli("--scenario", SC, "--out", str(tmp_path / "o"), *args)
    assert p.returncode == 2, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and msg in p.stderr, p.stderr
    assert not (tmp_path / "o").exists()
    if "--scheduler" in args:
        assert wall < 10 + 8, f"unreachable scheduler took {wall:.1f} s"  # 5 s connect timeout + interpreter start


def test_cli_writes_table_figures_summary(tmp_path):
    import tomllib

    from workbench.loop import scenarios as scn

    # a 0.5 s copy of the scenario (the CLI takes a TOML file too)
    src = scn.load_scenario(SC)
    toml = tmp_path / "short.toml"
    toml.write_text(f'extends = "{src["path"]}"\nhorizon = {H}\n')
    out = tmp_path / "o"
    p, _ = _cli("--scenario", str(toml), "--sample", "plant.theta=uniform(-0.2,0.4)", "--n", "4", "--workers", "1",
                "--worst-case", "--bound", "1.0", "--budget", "6", "--out", str(out), timeout=120)
    assert p.returncode == 0, p.stderr
    for f in ("table.csv", "table.parquet", "summary.json", "histograms.png", "metric_vs_parameters.png",
              "worst_trajectories.png", "worst_case.json"):
        assert (out / f).is_file(), f
    tab = pd.read_parquet(out / "table.parquet")
    assert len(tab) == 4 and (tab["status"] == "ok").all()
    pd.testing.assert_frame_equal(tab, pd.read_csv(out / "table.csv"), check_dtype=False)
    s = json.loads((out / "summary.json").read_text())
    assert s["info"]["runs"] == 4 and s["worst_case"]["verdict"] == "fails"
    assert str(tmp_path) not in (out / "summary.json").read_text()
    assert "fails" in p.stdout


def test_cli_ctrl_c_writes_the_finished_rows(tmp_path):
    import signal

    out = tmp_path / "o"
    p = subprocess.Popen([sys.executable, "-m", "workbench.cli", "sweep", "--scenario", SC, "--sample",
                          "plant.theta=uniform(-0.2,0.4)", "--n", "2000", "--workers", "1", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))  # CI may start us with SIGINT ignored
    time.sleep(8)  # imports and the build take a few seconds; then runs of about 20 ms each
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 130, err
    tab = pd.read_csv(out / "table.csv")
    assert len(tab) == 2000
    st = tab["status"]
    assert (st == "ok").sum() >= 1 and (st == "not run (interrupted)").sum() >= 1, st.value_counts()
    assert "finished rows were written" in err
