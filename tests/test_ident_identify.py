"""Identification from logs, on MuJoCo data whose truth is known (a changed UR5 with drive terms)."""
from __future__ import annotations

import json
from types import SimpleNamespace

import numpy as np
import pytest

import workbench as wb
from workbench.ident import data as logs
from workbench.ident import synthetic
from workbench.ident.consistent import is_consistent
from workbench.ident.identify import COULOMB_THRESHOLD, coulomb_smoothing
from workbench.io.output import MANIFEST, read_manifest

SEED = 0
DRIVE = {"armature": [0.5, 0.5, 0.3, 0.05, 0.05, 0.05], "damping": [2.0, 2.0, 1.5, 0.3, 0.3, 0.3],
         "frictionloss": [3.0, 3.0, 2.0, 0.5, 0.5, 0.5]}
FIELDS = {"joints", "base", "condition_number", "friction", "armature", "validation", "consistent"}


def write_csv(path, t, q, tau, joints, extra=None):
    header = ["t"] + [f"q_{j}" for j in joints] + [f"tau_{j}" for j in joints] + list(extra or [])
    rows = np.column_stack([t, q, tau])
    path.write_text(",".join(header) + "\n" + "\n".join(",".join(f"{x:.17g}" for x in r) for r in rows) + "\n")
    return path


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """The UR5, a truth (links changed by up to 25 %, a 1.5 kg payload, drive terms), a designed
    excitation (20 s) and a random validation trajectory, both run on MuJoCo at 1 kHz."""
    tmp = tmp_path_factory.mktemp("ident")
    ur5 = wb.load_robot("ur5")
    true = wb.load_robot(synthetic.perturbed_urdf(ur5, tmp / "true_ur5.urdf", seed=SEED))
    ex = wb.excitation(ur5, periods=2, seed=SEED)  # about 9: the designed excitation
    va = wb.ident.random_excitation(ur5, seed=SEED + 5, fraction=0.5)
    D = synthetic.mujoco_log(ur5, true, ex, DRIVE, seed=SEED + 10)
    V = synthetic.mujoco_log(ur5, true, va, DRIVE, seed=SEED + 20)
    j = ur5.joint_names
    data = write_csv(tmp / "data.csv", D["t"], D["q"], D["tau"], j)
    val = write_csv(tmp / "validate.csv", V["t"], V["q"], V["tau"], j)
    ident = wb.identify(ur5, data, validate=val)
    return SimpleNamespace(ur5=ur5, true=true, D=D, V=V, data=data, val=val, ident=ident, tmp=tmp, ex=ex)


def test_validation_nrmse(case):
    """Held-out NRMSE against the noise-free torque, both low-pass filtered alike, over the torque RMS."""
    r, V, ident = case.ur5, case.V, case.ident
    p = logs.prepare(logs.as_log(r, {"t": V["t"], "q": V["q"], "tau": V["tau_true"]}), decimate=1)
    pred = logs.lowpass(ident.predict(p.q, p.qd, p.qdd), p.rate, p.cutoff)
    nrmse = np.sqrt(np.mean((pred - p.tau) ** 2, 0)) / np.sqrt(np.mean(p.tau ** 2, 0))
    import pinocchio as pin

    d = r.model.createData()
    nom = logs.lowpass(np.array([pin.rnea(r.model, d, p.q[i], p.qd[i], p.qdd[i]) for i in range(p.t.size)]), p.rate, p.cutoff)
    nominal = np.sqrt(np.mean((nom - p.tau) ** 2, 0)) / np.sqrt(np.mean(p.tau ** 2, 0))
    # every joint reaches the 0.6-3.4 % floor. The wrist's last joint is mostly friction:
    # sign(qd) gives 11 % even with the true parameters, tanh(qd / v_s) about 4 %, the friction
    # taken at qd + lead qdd (MuJoCo's soft friction constraint) 1.8-2.9 % (20 seeded truths)
    assert np.all(nrmse <= 0.034), (SEED, nrmse)

    def nrmse_of(W):
        pr = logs.lowpass((W @ ident.standard).reshape(-1, 6), p.rate, p.cutoff)
        return np.sqrt(np.mean((pr - p.tau) ** 2, 0)) / np.sqrt(np.mean(p.tau ** 2, 0))

    nrmse_sign = nrmse_of(ident.columns.numeric(p.q.T, p.qd.T, p.qdd.T))
    assert nrmse[5] < 0.3 * nrmse_sign[5], (SEED, nrmse, nrmse_sign)
    # the lead is what takes joint 6 below the floor: the best v_s without it (the same search) is worse
    prep = logs.prepare(logs.as_log(r, case.data))
    vs0, lead0 = coulomb_smoothing(ident.columns, ident.standard, prep, COULOMB_THRESHOLD, leads=(0.0,))
    assert np.all(lead0 == 0), lead0
    nrmse_lag = nrmse_of(ident.columns.numeric(p.q.T, p.qd.T, p.qdd.T, smooth=vs0))
    assert nrmse[5] < 0.8 * nrmse_lag[5] and nrmse_lag[5] > 0.034, (SEED, nrmse, nrmse_lag)
    # the leads bracket the 1/b = 9.5 ms of MuJoCo's default friction constraint (solref 0.02 s, dmax 0.95)
    assert np.all((ident.lead >= 0.0025) & (ident.lead <= 0.02)), (SEED, ident.lead)
    assert np.all(nrmse < 0.25 * nominal), (SEED, nrmse, nominal)
    raw = case.ident.validation["raw"]["nrmse"]
    assert len(raw) == 6 and all(0 < x < 0.25 for x in raw), (SEED, raw)


COVERAGE_SEEDS = (0, 1, 2, 3, 4)


def _coverage(ident, true):
    xt = synthetic.true_parameters(ident.columns, true, DRIVE)
    bt = ident.base.grouping @ xt
    iv = ident.region(0.95).intervals()
    inside = (bt >= iv[:, 0]) & (bt <= iv[:, 1])
    naive = np.mean(np.abs(ident.fit.beta - bt) <= 1.959964 * ident.fit.std_naive)
    return inside, naive


@pytest.mark.parametrize("seed", COVERAGE_SEEDS)
def test_interval_coverage(case, seed, tmp_path):
    """95 % intervals against the true base parameters (the truth through the base grouping), on
    seeded truths: every seed's coverage >= 0.90, the issue's goal (bench/bench_identify.py, 20
    seeds: 0.90-1.0; without the leverage correction and the processing term 0.83-1.0)."""
    if seed == SEED:
        ident, true = case.ident, case.true
    else:
        true = wb.load_robot(synthetic.perturbed_urdf(case.ur5, tmp_path / "true.urdf", seed=seed))
        ident = wb.identify(case.ur5, synthetic.mujoco_log(case.ur5, true, case.ex, DRIVE, seed=seed + 10))
    inside, naive = _coverage(ident, true)
    assert inside.mean() >= 0.9, (seed, inside.mean(), [ident.base.names[i] for i in np.nonzero(~inside)[0]])
    assert inside.mean() >= naive, (seed, inside.mean(), naive)
    # not uselessly wide: the median relative std stays below 1 % (measured 0.40-0.53 %)
    assert np.median(ident.fit.std / np.abs(ident.fit.beta)) < 0.01, seed
    json_base = ident.to_json()["base"]
    assert all(b["std"] >= b["std_hac"] > 0 for b in json_base), seed


def test_consistent_model_and_urdf(case, tmp_path):
    ident = case.ident
    x = ident.standard
    assert is_consistent(x, 6), SEED
    assert np.all(ident.drive("Fv") >= 0) and np.all(ident.drive("Fc") >= 0) and np.all(ident.drive("Ia") >= 0)
    rob = ident.robot
    pi = np.concatenate([np.asarray(rob.model.inertias[i].toDynamicParameters()) for i in range(1, 7)])
    assert np.allclose(pi, x[:60], rtol=1e-8, atol=1e-9), SEED
    assert np.allclose(rob.model.damping, ident.drive("Fv")) and np.allclose(rob.model.friction, ident.drive("Fc"))
    assert np.allclose(rob.model.armature, ident.drive("Ia")) and np.allclose(rob.drive.armature, ident.drive("Ia")), SEED
    # the identified model predicts what its model computes: Pinocchio's rnea (armature included) + friction
    import pinocchio as pin

    q, v, a = case.ur5.random_state(SEED, 1)
    tau = pin.rnea(rob.model, rob.model.createData(), q[:, 0], v[:, 0], a[:, 0])
    vs, lead = ident.smoothing, ident.lead
    assert vs.shape == lead.shape == (6,) and np.all(vs >= 0), SEED
    u = v[:, 0] + lead * a[:, 0]  # the Coulomb friction at the velocity lead seconds ahead
    fric = np.where(vs > 0, np.tanh(u / np.where(vs > 0, vs, 1.0)), np.sign(u))
    drive = ident.drive("Fv") * v[:, 0] + ident.drive("Fc") * fric  # the armature is in rob.model (pin.rnea adds it)
    assert np.allclose(ident.predict(q.T, v.T, a.T)[0], tau + drive), SEED
    # and the workbench's model of the identified robot: M with the armature, friction(v) with the
    # identification's per-joint smoothing (tanh(v / vs_k), sign where vs_k = 0)
    sym = rob.symbolic()
    assert np.array_equal(rob.drive.coulomb_velocity, vs), (SEED, rob.drive.coulomb_velocity, vs)
    want = tau + drive
    got = np.asarray(sym.tau(q[:, 0], v[:, 0], a[:, 0])).ravel() + np.asarray(sym.friction(v[:, 0])).ravel()
    assert np.allclose(got, want, rtol=1e-10, atol=1e-10), SEED
    # ident.robot's torque (its symbolic model: tau + friction) is ident.predict's without the lead (a robot's
    # friction is a function of qd only) at seeded random states, slow ones included (where the smoothing shows)
    Q, V, A = case.ur5.random_state(SEED + 7, 40)
    V[:, :20] *= 0.02
    tau_f = sym.tau.map(40)(Q, V, A) + sym.friction.map(40)(V)
    pred = ident.predict(Q.T, V.T, A.T, lead=0)
    err = np.max(np.abs(np.asarray(tau_f).T - pred)) / np.max(np.abs(pred))
    assert err < 1e-10, (SEED + 7, err)
    lead = ident.predict(Q.T, V.T, A.T) - pred  # the identified lead changes the Coulomb term only
    assert np.any(ident.lead != 0) and np.max(np.abs(lead)) > 1e-6, (SEED + 7, ident.lead)
    assert np.all(np.abs(lead) <= 2 * np.abs(ident.drive("Fc"))[None, :] + 1e-12), SEED + 7
    # identified.urdf + the drive table of identification.json round-trip through load_robot
    ident.write(tmp_path)
    table = json.loads((tmp_path / "identification.json").read_text())["drive"]
    back = wb.load_robot(tmp_path / "identified.urdf", gravity=rob.gravity, drive=table)
    assert back.drive.same(rob.drive), (SEED, back.drive, rob.drive)
    assert np.allclose(back.symbolic().pi, sym.pi, rtol=1e-12, atol=1e-12), SEED
    # identified M is positive definite at sampled configurations
    Q, _, _ = case.ur5.random_state(SEED + 1, 50)
    d = rob.model.createData()
    assert all(np.linalg.eigvalsh(pin.crba(rob.model, d, Q[:, k]))[0] > 0 for k in range(50)), SEED
    reg = ident.region(0.9)
    assert reg.level == 0.9 and reg.contains(reg.centre) and reg.covariance.shape == (52, 52)


def test_cli_writes_the_fields(case, tmp_path):
    from click.testing import CliRunner

    from workbench.cli.main import cli

    out = tmp_path / "id"
    r = CliRunner().invoke(cli, ["identify", "--robot", "ur5", "--data", str(case.data), "--validate", str(case.val),
                                 "--out", str(out), "--json"])
    assert r.exit_code == 0, r.output
    meta = json.loads((out / "identification.json").read_text())
    assert FIELDS <= set(meta)
    assert meta["joints"] == case.ur5.joint_names and meta["consistent"] is True
    b = meta["base"][0]
    assert set(b) >= {"name", "combination", "value", "std"} and b["name"] == "Izz_1"
    assert b["combination"]["Izz_1"] == 1.0 and "Ia_1" in b["combination"]
    assert set(meta["friction"]) >= {"viscous", "coulomb"} and len(meta["armature"]) == 6
    assert set(meta["validation"]) == {"rmse", "nrmse"}
    assert (out / "identified.urdf").is_file()
    assert json.loads(r.output)["condition_number"] == meta["condition_number"]


def test_report(case, tmp_path):
    """``workbench identify --report``: report.html with the figures, the parameter table and the
    feasibility of M; the check can fail (a parameter vector with its sign flipped)."""
    from click.testing import CliRunner

    from workbench.cli.main import cli
    from workbench.ident.report import mass_feasibility

    out = tmp_path / "rep"
    r = CliRunner().invoke(cli, ["identify", "--robot", "ur5", "--data", str(case.data), "--validate", str(case.val),
                                 "--out", str(out), "--report"])
    assert r.exit_code == 0, r.output
    page = (out / "report.html").read_text()
    for fig in ("ident_prediction.png", "ident_residuals.png"):
        assert (out / "figures" / fig).stat().st_size > 10000, fig
        assert f'id="fig-{fig}"' in page, fig
    for sec in ("summary", "prediction", "residuals", "parameters", "feasibility"):
        assert f'<section id="{sec}">' in page, sec
    assert "relative std" in page and "Izz_1" in page and "condition number" in page
    assert "http://" not in page and "https://" not in page  # offline
    ident = case.ident
    feas = mass_feasibility(ident, samples=100, seed=SEED)
    assert feas["consistent"] == 0.0 and feas["min_eigenvalue"]["consistent"] > 0, (SEED, feas)
    assert 0.0 <= feas["ols"] <= 1.0 and 0.0 <= feas["wls"] <= 1.0, (SEED, feas)
    flipped = SimpleNamespace(robot_nominal=ident.robot_nominal, columns=ident.columns, base=ident.base,
                              standard=-ident.standard, fit=SimpleNamespace(ols=-ident.fit.ols, beta=-ident.fit.beta))
    bad = mass_feasibility(flipped, samples=20, seed=SEED)
    assert bad["ols"] == bad["wls"] == bad["consistent"] == 1.0, (SEED, bad)


def _bad(tmp_path, name, header, rows):
    p = tmp_path / name
    p.write_text(",".join(header) + "\n" + "\n".join(",".join(str(x) for x in r) for r in rows) + "\n")
    return p


def test_bad_input_is_one_line_and_nothing_written(case, tmp_path):
    from click.testing import CliRunner

    from workbench.cli.main import cli

    j = case.ur5.joint_names
    D = case.D
    good_h = ["t"] + [f"q_{x}" for x in j] + [f"tau_{x}" for x in j]
    rows = np.column_stack([D["t"], D["q"], D["tau"]])[:3000]
    nan = rows.copy()
    nan[100, 3] = np.nan
    back = rows.copy()
    back[200, 0] = back[199, 0]
    still = rows.copy()
    still[:, 1 + 5] = still[0, 1 + 5]  # the last joint never moves
    pend = wb.load_robot("double_pendulum").joint_names
    cases = {
        "missing column": _bad(tmp_path, "a.csv", good_h[:-1], rows[:, :-1]),
        "unknown column": _bad(tmp_path, "b.csv", good_h + ["tau_nope"], np.column_stack([rows, rows[:, :1]])),
        "NaN row": _bad(tmp_path, "c.csv", good_h, nan),
        "time not increasing": _bad(tmp_path, "d.csv", good_h, back),
        "too short": _bad(tmp_path, "e.csv", good_h, rows[:120]),
        "not excited": _bad(tmp_path, "f.csv", good_h, still),
    }
    other = _bad(tmp_path, "g.csv", ["t"] + [f"q_{x}" for x in pend] + [f"tau_{x}" for x in pend],
                 np.column_stack([rows[:, 0], rows[:, 1:3], rows[:, 7:9]]))
    out = tmp_path / "out"
    for what, path in cases.items():
        r = CliRunner().invoke(cli, ["identify", "--robot", "ur5", "--data", str(path), "--out", str(out)])
        assert r.exit_code == 2, (what, r.output)
        assert len(r.output.strip().splitlines()) == 1 and r.output.startswith("workbench: error:"), (what, r.output)
        assert not out.exists(), what
    r = CliRunner().invoke(cli, ["identify", "--robot", "ur5", "--data", str(case.data), "--validate", str(other),
                                 "--out", str(out)])
    assert r.exit_code == 2 and "unknown column" in r.output and not out.exists(), r.output
    r = CliRunner().invoke(cli, ["identify", "--robot", "ur5", "--data", str(cases["not excited"]), "--out", str(out)])
    assert "Fv_6" in r.output or "Fc_6" in r.output, r.output


def test_log_writes_samples(tmp_path):
    robot = wb.load_robot("double_pendulum")
    t = np.arange(60) * 1e-3
    s = {"t": t, "y": np.column_stack([np.sin(t), np.cos(t)]), "tau": np.column_stack([t, -t])}
    res = SimpleNamespace(samples=s, closed_loop=SimpleNamespace(robot=robot))
    p = wb.log(res, tmp_path / "log.csv")
    lg = logs.read_log(robot, p)
    assert np.allclose(lg.q, s["y"]) and np.allclose(lg.tau, s["tau"]) and np.allclose(lg.t, t)
    user = tmp_path / "mine.csv"
    user.write_text("precious\n")
    with pytest.raises(wb.WorkbenchError):
        wb.log(res, user)
    assert user.read_text() == "precious\n"
    # a user's CSV with exactly a log's header is still the user's: only the manifest decides
    header = p.read_text().split("\n", 1)[0]
    theirs = tmp_path / "theirs.csv"
    theirs.write_text(header + "\n1,2,3,4,5\n")
    with pytest.raises(wb.WorkbenchError, match="did not write"):
        wb.log(res, theirs)
    assert theirs.read_text() == header + "\n1,2,3,4,5\n"
    assert read_manifest(tmp_path)["files"] == ["log.csv"]
    p.write_text("changed\n")  # the workbench's own log (the manifest lists it) is replaced
    assert wb.log(res, p) == p and np.allclose(logs.read_log(robot, p).q, s["y"])
    wb.log(res, tmp_path / "log2.csv")
    assert read_manifest(tmp_path)["files"] == ["log.csv", "log2.csv"]
    assert sorted(f.name for f in tmp_path.iterdir() if f.name.startswith(".")) == [MANIFEST]
    with pytest.raises(wb.WorkbenchError):
        wb.log(res, tmp_path / "no_such_folder" / "log.csv")
    with pytest.raises(wb.WorkbenchError):
        wb.log(SimpleNamespace(samples=None), tmp_path / "x.csv")


def test_own_plant_tracking_the_excitation_is_identified(tmp_path):
    """The workbench's sampled-data plant (the URDF's joint damping 0.05 N m s/rad, its only drive term)
    tracking ``ex.reference()``: the log that ``wb.log`` writes gives back the URDF's base parameters and
    that damping."""
    r = wb.load_robot("double_pendulum")
    seed = 0
    ex = wb.ident.random_excitation(r, harmonics=3, base_frequency=0.2, limits={"velocity": 2.0, "acceleration": 6.0},
                                    seed=seed)
    m = float(np.asarray(r.symbolic().M(np.zeros(2)))[1, 1])
    w = 20.0
    d = wb.Design(r, wb.controllers.pd_gravity(Kp=w * w * m, Kd=2 * w * m), reference=ex.reference(),
                  horizon=ex.duration, q0=ex.samples()[1][0].tolist(), name="excite_pendulum")
    res = wb.simulate(d, sampling={"rate": 1000.0})
    path = wb.log(res, tmp_path / "log.csv")
    assert r.drive.terms == ("Fv",) and np.allclose(r.drive.viscous, 0.05)
    ident = wb.identify(r, path, friction=("viscous",), armature=False)
    truth = ident.base.grouping @ ident.columns.nominal()
    assert np.allclose(ident.fit.beta, truth, rtol=1e-3, atol=1e-6), (seed, ident.fit.beta, truth)
    assert ident.to_json()["consistent"] is True
