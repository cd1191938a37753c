"""Robust verdicts over an identified region (issue 30): draws (consistent robots inside the region,
written so anyone can re-run them), region sweeps (serial = local processes = Dask), the worst case
over the region, and claims over the ellipsoid (exact support, a bound just below it fails with a
confirmed counterexample, M(q; beta) > 0, a set-point bound, a Lyapunov decrease). Bad input is
one line.

The identification: the double pendulum of example-robot-data, its truth changed by a seeded
factor (synthetic.perturbed_urdf, seed SEED, a 0.2 kg payload) with drive terms, run on MuJoCo
along a random excitation (about 6 s)."""
from __future__ import annotations

import json
import tempfile
from pathlib import Path
from types import SimpleNamespace

import casadi as ca
import numpy as np
import pandas as pd
import pytest

import workbench as wb
from workbench.claims import Definiteness, Domain, Inequality
from workbench.errors import WorkbenchError
from workbench.ident import synthetic
from workbench.ident.consistent import pseudo_inertia
from workbench.ident.estimate import Region

SEED = 0
DRIVE = {"armature": 0.01, "damping": 0.05, "frictionloss": 0.05}
DESIGN_FILE = '''import workbench as wb


def design():
    return wb.Design("double_pendulum", wb.controllers.pd_gravity(Kp=20.0, Kd=4.0), horizon=0.5, name="dp_pd")
'''


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("robust")
    r = wb.load_robot("double_pendulum")
    true = wb.load_robot(synthetic.perturbed_urdf(r, tmp / "true.urdf", seed=SEED, payload=0.2))
    log = synthetic.mujoco_log(r, true, wb.ident.random_excitation(r, seed=SEED), DRIVE, seed=SEED + 1)
    ident = wb.identify(r, log)
    (tmp / "dp_design.py").write_text(DESIGN_FILE)
    design = wb.load_design(tmp / "dp_design.py")
    return SimpleNamespace(robot=r, true=true, ident=ident, region=ident.region(0.95), design=design, tmp=tmp, log=log)


def _linear_claim(region, q0, joint):
    """``g_joint(q0; beta)`` over the region at a fixed configuration, and its exact maximum."""
    d = Domain("fixed configuration")
    b = d.region("beta", region)
    g = region.dynamics().g(ca.DM(q0), b)[joint]
    c = np.asarray(ca.Function("c", [b], [ca.jacobian(g, b)])(region.centre)).ravel()
    g0 = float(ca.Function("g", [b], [g])(region.centre))
    return d, g, region.support(c) + g0 - c @ region.centre


# --- bad input ----------------------------------------------------------------------------------
def test_bad_input(case):
    reg = case.region
    for level in (0, 1, 1.5, -0.1):
        with pytest.raises(WorkbenchError, match=r"level must be in \(0, 1\)"):
            case.ident.region(level)
    bad = reg.covariance.copy()
    bad[0, 0] = -abs(bad[0, 0])
    with pytest.raises(WorkbenchError, match="not positive semidefinite"):
        Region(reg.centre, bad, 0.95, reg.names)
    for n in (0, -3, 2.5):
        with pytest.raises(WorkbenchError, match="samples must be a positive integer"):
            wb.sweep(case.design, uncertainty=reg, samples=n, seed=SEED)
    other = wb.Design("thesis-arm", wb.controllers.pd_gravity(), horizon=0.5)
    with pytest.raises(WorkbenchError, match="the region is of robot 'double_pendulum'"):
        wb.sweep(other, uncertainty=reg, samples=2, seed=SEED)
    with pytest.raises(WorkbenchError, match="the region is of robot"):
        wb.Design("thesis-arm", wb.controllers.pd_gravity(), uncertainty=reg).closed_loop()
    # the identified URDF as the design's model is the region's robot too: its plant offsets vanish
    d = wb.Design(case.ident.robot, wb.controllers.pd_gravity(), uncertainty=reg)
    dpi = d.parameter_values()[d.closed_loop().param_slices()["plant.dpi"]]
    assert np.allclose(dpi, 0, atol=1e-12), (SEED, np.abs(dpi).max())


# --- draws --------------------------------------------------------------------------------------
def test_draws_are_consistent_robots_inside_the_region(case, tmp_path):
    from workbench.ident.draws import draw

    reg = case.region
    for dist in ("normal", "uniform"):
        D = draw(reg, 12, seed=SEED + 3, distribution=dist)
        info = D.info()
        assert info["draws"] == 12 and info["tried"] == 12 + info["rejected"], (SEED, dist, info)
        assert 0 <= info["rejected_share"] < 1 and 0 <= info["projected_share"] <= 1, (SEED, dist, info)
        assert np.all(D.mahalanobis2() <= reg.radius2), (SEED, dist, D.mahalanobis2().max())
        out = D.write(tmp_path / dist)
        G = reg.base.grouping
        for i in range(len(D)):
            # what an outside check does: load the URDF, read the drive terms, rebuild beta
            rob = wb.load_robot(out / f"{i}.urdf")
            rec = json.loads((out / f"{i}.json").read_text())
            pi = np.concatenate([np.asarray(rob.model.inertias[k].toDynamicParameters()) for k in range(1, rob.model.njoints)])
            drive = rec["drive"]
            x = np.concatenate([pi, drive["armature"], drive["damping"], drive["friction"]])
            for k in range(rob.nv):
                assert np.linalg.eigvalsh(pseudo_inertia(x[10 * k:10 * k + 10]))[0] >= 0, (SEED, dist, i, k)
            assert min(min(v) for v in drive.values()) >= 0, (SEED, dist, i, drive)
            assert reg.contains(G @ x), (SEED, dist, i, reg.mahalanobis2(G @ x), reg.radius2)
            assert np.allclose(G @ x, D.beta[i], rtol=1e-9, atol=1e-12), (SEED, dist, i)
    again = draw(reg, 12, seed=SEED + 3)
    assert np.array_equal(again.beta, draw(reg, 12, seed=SEED + 3).beta), SEED


# --- sweeps and worst case ----------------------------------------------------------------------
def _cmp(t):
    return t[[c for c in t.columns if c != "wall_s"]]


def test_region_sweep_serial_local_dask_same_table(case, tmp_path):
    distributed = pytest.importorskip("dask.distributed")
    reg, d = case.region, case.design
    kw = dict(uncertainty=reg, samples=6, seed=SEED + 7, worst=0)
    a = wb.sweep(d, workers=1, out=tmp_path / "sweep", **kw)
    b = wb.sweep(d, workers=2, **kw)
    assert b.info["mode"] == "local processes (2)"
    pd.testing.assert_frame_equal(_cmp(a.table), _cmp(b.table))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cl, \
            distributed.Client(cl) as client:
        c = wb.sweep(d, client=client, **kw)
    assert c.info["mode"] == "dask"
    pd.testing.assert_frame_equal(_cmp(a.table), _cmp(c.table))
    t = a.table
    assert list(t["draw"]) == list(range(6)) and (t["status"] == "ok").all(), (SEED, t["status"].tolist())
    assert np.allclose(t[[f"beta.{n}" for n in reg.names]].to_numpy(), a.draws.beta), SEED
    assert set(a.info["region"]) >= {"rejected_share", "projected_share", "tried"}
    files = sorted(p.name for p in (tmp_path / "sweep" / "draws").iterdir())
    assert {"0.urdf", "0.json", "5.urdf", "draws.json"} <= set(files) and (tmp_path / "sweep" / "table.csv").is_file()
    # the rows differ from the nominal plant's run: the draws reach the plant
    nominal = wb.simulate(d.with_changes(uncertainty=None)).summary["peak_abs_tau"]
    assert not np.allclose(t["peak_abs_tau[0]"].to_numpy(), nominal[0], rtol=1e-6), (SEED, nominal)


def test_region_worst_case(case):
    reg, d = case.region, case.design
    res = wb.sweep(d, uncertainty=reg, samples=5, seed=SEED + 11, worst=0)
    wc = wb.worst_case(d, over=reg, metric="peak_abs_tau", start=res, starts=2, budget=16, seed=SEED)
    assert reg.contains(wc.beta) and wc.status == "ok", (SEED, wc.mahalanobis2, wc.status)
    assert wc.value >= res.table["peak_abs_tau[0]"].max() - 1e-9, (SEED, wc.value)
    assert "<robot" in wc.urdf_text()
    lo = wb.worst_case(d, over=reg, metric="peak_abs_tau", bound=0.0, starts=1, budget=4, seed=SEED)
    assert lo.verdict == "fails", (SEED, lo.value)


def _metrics(res, keys):
    """``{"name[i]": value}`` of a run's summary (its warnings left out)."""
    out = {}
    for k in keys:
        name, i = k[:-1].split("[")
        out[k] = float(res.summary[name][int(i)])
    return out


def _draw_robot(folder, i):
    """Draw ``i`` as an outside user re-runs it: ``draws/<i>.urdf`` (inertias, damping, friction) read by
    load_robot, with the armature of ``draws/<i>.json`` as a drive table."""
    rec = json.loads((folder / "draws" / f"{i}.json").read_text())
    return wb.load_robot(folder / "draws" / f"{i}.urdf", drive={"armature": rec["drive"]["armature"]})


@pytest.mark.parametrize("sampling", [None, {"rate": 2000.0}], ids=["continuous", "sampled"])
def test_region_sweep_runs_each_draws_drive_terms(case, tmp_path, sampling):
    """A region sweep's row of a draw equals wb.simulate(design, plant_robot=that draw's robot, read back
    from its files): the draw's armature, viscous and Coulomb friction reach the plant, on the continuous
    and the sampled-data plant. Without its drive terms the draw's run differs (they matter here)."""
    reg = case.region
    d = case.design if sampling is None else case.design.with_changes(sampling=sampling)
    assert set(reg.columns.terms) == {"Ia", "Fv", "Fc"}, reg.columns.terms
    res = wb.sweep(d, uncertainty=reg, samples=2, seed=SEED + 5, worst=0, out=tmp_path / "sw")
    t = res.table
    assert {"plant.armature[1]", "plant.viscous[0]", "plant.coulomb[1]"} <= set(t.columns), list(t.columns)
    keys = ["rms_tracking_error[0]", "rms_tracking_error[1]", "final_tracking_error[0]", "final_tracking_error[1]"]
    for i in range(2):
        pr = _draw_robot(tmp_path / "sw", i)
        assert np.allclose(pr.drive.armature, t.loc[i, ["plant.armature[0]", "plant.armature[1]"]].to_numpy(float),
                           rtol=1e-12), (SEED, i)
        one = _metrics(wb.simulate(d, plant_robot=pr), keys)
        for k in keys:  # the URDF's 12-15 significant digits: equal to far below the tolerances
            assert abs(one[k] - t.loc[i, k]) <= 1e-7 * abs(one[k]), (SEED, i, k, one[k], t.loc[i, k])
        rigid = _metrics(wb.simulate(d, plant_robot=pr.with_drive(None)), keys)
        assert abs(rigid["rms_tracking_error[1]"] - one["rms_tracking_error[1]"]) > 1e-4 * one["rms_tracking_error[1]"], \
            (SEED, i, rigid["rms_tracking_error[1]"], one["rms_tracking_error[1]"])


def test_region_worst_case_robot_is_rerun_with_its_drive_terms(case, tmp_path):
    """The worst robot found over the region, written as its URDF (damping, friction) plus its armature,
    run by wb.simulate(plant_robot=...) gives the worst case's re-simulated value."""
    reg, d = case.region, case.design
    wc = wb.worst_case(d, over=reg, metric="rms_tracking_error[1]", starts=1, budget=6, seed=SEED + 2)
    assert wc.status == "ok" and reg.contains(wc.beta), (SEED, wc.status)
    path = tmp_path / "worst.urdf"
    path.write_text(wc.urdf_text())
    nv = case.robot.nv
    ia = wc.standard[10 * nv + reg.columns.terms.index("Ia") * nv:][:nv]
    one = wb.simulate(d, plant_robot=wb.load_robot(path, drive={"armature": ia.tolist()}))
    v = float(one.summary["rms_tracking_error"][1])
    assert abs(v - wc.value) <= 1e-7 * abs(v), (SEED, v, wc.value)


def test_region_without_drive_terms_adds_no_plant_parameters(case):
    """A region identified without drive terms gives the plant plant.dpi only (the runs of such a region
    are those of before the drive terms became plant parameters)."""
    ident = wb.identify(case.robot, case.log, friction=(), armature=False)
    reg = ident.region(0.95)
    assert reg.columns.terms == ()
    sl = case.design.with_changes(uncertainty=reg).closed_loop().param_slices()
    assert [k for k in sl if k.startswith("plant.")] == ["plant.theta", "plant.dpi"], list(sl)


MUJOCO = {"integrator": "RK4", "timestep": 1e-4}


def test_region_sweep_on_mujoco(case, tmp_path):
    """plant='mujoco' over a region: a draw's sweep row equals the MuJoCo run of plant_robot= that draw's robot
    read back from its files (inertias, damping, friction, armature); the draws differ from one another."""
    pytest.importorskip("mujoco")
    d = case.design.with_changes(sampling={"rate": 2000.0}, plant="mujoco", mujoco=MUJOCO)
    res = wb.sweep(d, uncertainty=case.region, samples=2, seed=SEED + 13, worst=0, out=tmp_path / "sw")
    t = res.table
    assert (t["status"] == "ok").all(), t["status"].tolist()
    k = "rms_tracking_error[1]"
    assert t.loc[0, k] != t.loc[1, k], (SEED, t[k].tolist())
    for i in range(2):
        keys = ("rms_tracking_error[0]", k, "final_tracking_error[1]")
        one = _metrics(wb.simulate(d, plant_robot=_draw_robot(tmp_path / "sw", i)), keys)
        for key in keys:
            assert abs(one[key] - t.loc[i, key]) <= 1e-7 * abs(one[key]), (SEED, i, key, one[key], t.loc[i, key])


def test_region_on_mujoco_matches_the_model_plant(case):
    """A region with armature, viscous friction and an offset (no Coulomb, which MuJoCo models as a
    constraint): MuJoCo's run of the region's identified robot (the offset a bias actuator) equals the
    workbench's sampled plant's (RK4 at 0.1 ms)."""
    pytest.importorskip("mujoco")
    reg = wb.identify(case.robot, case.log, friction=("viscous", "offset"), armature=True).region(0.95)
    assert reg.columns.terms == ("Ia", "Fv", "Fo"), reg.columns.terms
    d = case.design.with_changes(uncertainty=reg, sampling={"rate": 2000.0})
    own = wb.simulate(d)
    mj = wb.simulate(d, plant="mujoco", mujoco=MUJOCO)
    nominal = wb.simulate(case.design.with_changes(sampling={"rate": 2000.0}), plant="mujoco", mujoco=MUJOCO)
    dq = np.max(np.abs(own.x["q"] - mj.x["q"]))
    assert dq < 1e-9, (SEED, dq)
    assert np.max(np.abs(mj.x["q"] - nominal.x["q"])) > 1e-5, SEED
    assert mj.parameters["plant"]["region"] is not None and mj.parameters["plant"]["offset"] is not None
    assert np.any(np.asarray(mj.parameters["plant"]["drive"]["offset"]) != 0), mj.parameters["plant"]["drive"]


# --- claims over the region ---------------------------------------------------------------------
def test_linear_bound_exact_maximum(case):
    reg = case.region
    d, g, exact = _linear_claim(reg, [0.3, -0.7], 1)
    v = Inequality("lin/above", "g_2 <= max", g, exact + 1e-6 * abs(exact), d).evaluate()
    assert v.verdict == "holds" and v.proven, (SEED, exact, v.label, v.evidence)
    w = Inequality("lin/below", "g_2 <= max - eps", g, exact - 1e-6 * abs(exact), d).evaluate()
    assert w.verdict == "fails", (SEED, exact, w.label, w.evidence)
    ce = w.counterexample
    b = np.asarray(ce["point"]["beta"])
    assert reg.contains(b) and ce["mahalanobis2"] <= reg.radius2, (SEED, ce["mahalanobis2"])
    assert ce["lhs"] > exact - 1e-6 * abs(exact) and "high_precision" in ce, (SEED, ce["lhs"], exact)
    assert "consistent" in ce["robot"], SEED
    s = Inequality("lin/strict", "g_2 < max", g, exact, d, strict=True).evaluate()
    assert s.verdict != "holds", (SEED, s.label)  # never "holds" at a zero margin


def test_mass_matrix_positive_definite_over_region(case):
    reg = case.region
    d = Domain("q box")
    q = d.var("q", 2, -np.pi, np.pi)
    b = d.region("beta", reg)
    v = Definiteness("M/pd", "M(q; beta) > 0", reg.dynamics().M(q, b), "pd", d).evaluate()
    assert v.verdict == "holds" and v.proven and v.certificate["method"] == "region-support", (SEED, v.label, v.evidence)


def test_set_point_bound_pd_gravity(case):
    """At an equilibrium of tau = g0(q) + Kp e, Kp e = g(q; beta) - g0(q): a bound on the gravity
    mismatch over a box around the set point bounds the equilibrium error of every robot there."""
    reg, sym = case.region, case.robot.symbolic()
    qr, Kp = np.array([0.5, -0.3]), 20.0
    d = Domain("set-point box")
    q = d.var("q", 2, qr - 0.2, qr + 0.2)
    b = d.region("beta", reg)
    dg = reg.dynamics().g(q, b) - sym.g(q)
    held = Inequality("sp/2", "g_2 - g0_2 <= Kp 0.01", dg[1], Kp * 0.01, d).evaluate()
    assert held.verdict == "holds" and held.proven, (SEED, held.label)
    failed = Inequality("sp/1", "g0_1 - g_1 <= Kp 0.01", -dg[0], Kp * 0.01, d).evaluate()
    assert failed.verdict == "fails" and reg.contains(failed.counterexample["point"]["beta"]), (SEED, failed.label)


def test_lyapunov_decrease_with_model_error(case):
    """PD + gravity compensation on the true plant: Vdot = -qd^T Kd qd + qd^T (g0(q) - g(q; beta))
    (V = qd^T M qd / 2 + e^T Kp e / 2, skew symmetry; friction dropped, it only adds -qd^T F <= 0)
    is negative for |qd| >= 0.1 at the set point, for every robot of the region; not so for
    |qd| <= 0.01, where the model error wins. (Over a box of q as well: tests/test_region_certificates.py.)"""
    reg, sym = case.region, case.robot.symbolic()
    qr, Kd = np.array([0.5, -0.3]), 4.0

    def claim(id, lo, hi):
        d = Domain(f"q = q_r, |qd| = rho in [{lo:g}, {hi:g}]")
        q = d.var("q", 2, qr, qr)
        rho = d.var("rho", 1, lo, hi)
        phi = d.var("phi", 1, -np.pi, np.pi)
        b = d.region("beta", reg)
        qd = rho * ca.vertcat(ca.cos(phi), ca.sin(phi))
        Vdot = -Kd * ca.sumsqr(qd) + ca.dot(qd, sym.g(q) - reg.dynamics().g(q, b))
        return Inequality(id, "Vdot < 0", Vdot, 0, d, strict=True).evaluate()

    v = claim("lyap", 0.1, 0.5)
    assert v.verdict == "holds" and v.proven, (SEED, v.label, v.evidence)
    w = claim("lyap/small", 0.001, 0.01)
    assert w.verdict == "fails" and reg.contains(w.counterexample["point"]["beta"]), (SEED, w.label)


def test_quadratic_form_by_the_s_procedure(case):
    """A weighted distance from the centre over the ellipsoid: its exact maximum is
    chi2 * lambda_max(L^T W L); 1 % above is proven (S-procedure, checked in ball arithmetic),
    1 % below fails at the maximiser, inside the region."""
    reg = case.region
    W = np.diag(1.0 / np.diag(reg.covariance))
    exact = reg.radius2 * np.linalg.eigvalsh(reg.factor() @ W @ reg.factor())[-1]
    for f, verdict in ((1.01, "holds"), (0.99, "fails")):
        d = Domain("region")
        b = d.region("beta", reg)
        dl = b - reg.centre
        v = Inequality(f"quad/{f}", "weighted distance <= bound", ca.mtimes(dl.T, ca.mtimes(ca.DM(W), dl)), f * exact, d).evaluate()
        assert v.verdict == verdict, (SEED, f, exact, v.label, v.evidence)
        if verdict == "holds":
            assert v.proven and v.certificate["method"] == "region-s-procedure", (SEED, v.label)
        else:
            ce = v.counterexample
            assert reg.contains(ce["point"]["beta"]) and ce["lhs"] > f * exact, (SEED, ce["lhs"], exact)


def test_out_refuses_a_users_folder(case, tmp_path):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("mine")
    with pytest.raises(WorkbenchError):
        wb.sweep(case.design, uncertainty=case.region, samples=2, seed=SEED, worst=0, out=mine)
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"], SEED
