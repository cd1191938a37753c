"""Identification regressor (against Pinocchio), Fourier trajectories and the excitation design."""
from __future__ import annotations

import json

import numpy as np
import pytest

import workbench as wb
from workbench.ident import fourier
from workbench.ident.columns import base_set, columns
from workbench.ident.excite import condition_number, excitation, random_excitation, resolve_limits


@pytest.fixture(scope="module")
def ur5():
    return wb.load_robot("ur5")


@pytest.fixture(scope="module")
def pendulum():
    return wb.load_robot("double_pendulum")


def test_rigid_columns_are_pinocchios_regressor(ur5):
    import pinocchio as pin

    seed = 11
    cols = columns(ur5, ("viscous", "coulomb", "offset"), armature=True)
    Q, V, A = ur5.random_state(seed, 5)
    W = cols.numeric(Q, V, A)
    data = ur5.model.createData()
    for i in range(5):
        Yp = pin.computeJointTorqueRegressor(ur5.model, data, Q[:, i], V[:, i], A[:, i])
        rows = W[6 * i:6 * i + 6]
        assert np.abs(rows[:, :60] - Yp).max() < 1e-10 * max(1.0, np.abs(Yp).max()), f"seed {seed} sample {i}"
        drive = rows[:, 60:].reshape(6, 4, 6)  # Ia, Fv, Fc, Fo blocks
        for blk, want in zip(range(4), (A[:, i], V[:, i], np.sign(V[:, i]), np.ones(6))):
            assert np.allclose(drive[:, blk, :], np.diag(want)), f"seed {seed} sample {i} term {cols.terms[blk]}"
    # the torque of the nominal parameters is Pinocchio's RNEA
    pi = cols.nominal()
    for i in range(5):
        tau = pin.rnea(ur5.model, data, Q[:, i], V[:, i], A[:, i])
        assert np.allclose(W[6 * i:6 * i + 6] @ pi, tau, atol=1e-9), f"seed {seed} sample {i}"


def test_symbolic_columns_match_numeric_with_sign(pendulum):
    import casadi as ca

    seed = 3
    cols = columns(pendulum, ("viscous", "coulomb"), armature=True)
    Q, V, A = pendulum.random_state(seed, 3)
    W = cols.numeric(Q, V, A)
    for i in range(3):
        S = np.asarray(ca.DM(cols.symbolic(ca.DM(Q[:, i]), ca.DM(V[:, i]), ca.DM(A[:, i]), smooth=None)))
        assert np.allclose(S, W[2 * i:2 * i + 2]), f"seed {seed} sample {i}"


def test_base_set_reproduces_the_torque(ur5):
    seed = 5
    cols = columns(ur5)
    base = base_set(cols)
    assert base.rank == 52, base.names  # 36 rigid + armature of joints 3..6 + 12 friction
    assert "Ia_1" not in base.names and "Ia_2" not in base.names  # joined with the links' inertias
    Q, V, A = ur5.random_state(seed, 20)
    W = cols.numeric(Q, V, A)
    pi = np.random.default_rng(seed).standard_normal(cols.n)
    assert np.allclose(W @ pi, W[:, base.columns] @ (base.grouping @ pi), atol=1e-8), f"seed {seed}"
    comb = base.combination(base.names.index("Izz_1"), cols.names)
    assert comb["Izz_1"] == 1.0 and comb["Ia_1"] == pytest.approx(1.0)


def test_fourier_rest_and_limits():
    seed = 7
    rng = np.random.default_rng(seed)
    L, f0, n = 5, 0.2, 3
    X = fourier.random_coefficients(n, L, rng)
    t = np.linspace(0, 1 / f0, 401)
    lo, hi = np.array([-1.0, 0.0, -np.inf]), np.array([1.0, 2.0, np.inf])
    v, a = np.array([1.0, 2.0, 0.5]), np.array([3.0, 3.0, 1.0])
    Xs = fourier.scale_to_limits(X, t, L, f0, lo, hi, v, a, 0.5)
    q, qd, qdd = fourier.evaluate(Xs, t, L, f0)
    assert np.allclose(qd[[0, -1]], 0, atol=1e-12) and np.allclose(qdd[[0, -1]], 0, atol=1e-12), f"seed {seed}"
    assert np.allclose(q[0], q[-1]), f"seed {seed}"
    assert np.all(np.abs(qd) <= 0.5 * v + 1e-12) and np.all(np.abs(qdd) <= 0.5 * a + 1e-12), f"seed {seed}"
    assert np.all(q[:, :2] >= lo[:2] + 0.25 * (hi - lo)[:2] - 1e-12), f"seed {seed}"
    assert np.all(q[:, :2] <= hi[:2] - 0.25 * (hi - lo)[:2] + 1e-12), f"seed {seed}"
    # derivatives: finite differences of the closed forms
    h = 1e-6
    qp, _, _ = fourier.evaluate(Xs, t + h, L, f0)
    qm, _, _ = fourier.evaluate(Xs, t - h, L, f0)
    assert np.allclose((qp - qm) / (2 * h), qd, atol=1e-6)


def test_condition_number_is_scale_free():
    seed = 2
    W = np.random.default_rng(seed).standard_normal((50, 4))
    assert condition_number(W * np.array([1e-3, 1, 1e4, 7])) == pytest.approx(condition_number(W), rel=1e-9)


def test_limits_overrides(ur5):
    lim = resolve_limits(ur5, {"velocity": {"elbow_joint": 1.0}, "acceleration": 4.0, "position": (-1, 1)})
    assert lim["velocity"][2] == 1.0 and lim["velocity"][0] == pytest.approx(3.15)
    assert np.all(lim["acceleration"] == 4.0) and np.all(lim["position"] == [-1, 1])
    for bad in ({"speed": 1}, {"velocity": {"nope": 1}}, {"velocity": -1}, {"position": (1, -1)}, {"velocity": [1, 2]}):
        with pytest.raises(wb.WorkbenchError):
            resolve_limits(ur5, bad)


def test_design_beats_random_within_limits(pendulum, tmp_path):
    seed = 4
    lim = {"velocity": 2.0, "acceleration": 6.0, "position": (-2.0, 2.0)}
    ex = excitation(pendulum, harmonics=3, base_frequency=0.25, limits=lim, seed=seed, periods=2)
    rnd = random_excitation(pendulum, harmonics=3, base_frequency=0.25, limits=lim, seed=seed)
    assert ex.condition_number < rnd.condition_number, (seed, ex.condition_number, rnd.condition_number)
    t, q, qd, qdd = ex.samples()
    assert t[-1] == pytest.approx(8.0)
    assert np.all(np.abs(q) <= 2.0 + 1e-6) and np.all(np.abs(qd) <= 2.0 + 1e-6) and np.all(np.abs(qdd) <= 6.0 + 1e-6), seed
    assert np.allclose(qd[[0, -1]], 0, atol=1e-7) and np.allclose(qdd[[0, -1]], 0, atol=1e-7), seed
    ex.write(tmp_path)
    meta = json.loads((tmp_path / "excitation.json").read_text())
    assert meta["condition_number"] == pytest.approx(ex.condition_number)
    assert set(meta["coefficients"]) == set(pendulum.joint_names) and "limits" in meta
    header = (tmp_path / "excitation.csv").read_text().splitlines()[0].split(",")
    j = pendulum.joint_names
    assert header == ["t"] + [f"q_{x}" for x in j] + [f"qd_{x}" for x in j] + [f"qdd_{x}" for x in j]
    # the trajectory as a reference: the same values, held at rest after the end
    import casadi as ca

    from workbench.components.base import Context

    ref = ex.reference()
    ts = ca.SX.sym("t")
    f = ca.Function("r", [ts], list(ref.law(Context(t=ts, n=2, p={}))))
    for k in (0, 137, 400, len(t) - 1):
        got = [np.asarray(x).ravel() for x in f(t[k])]
        for g, w in zip(got, (q[k], qd[k], qdd[k])):
            assert np.allclose(g, w, atol=1e-9), (seed, k)
    after = [np.asarray(x).ravel() for x in f(t[-1] + 3.0)]
    assert np.allclose(after[0], q[-1]) and np.allclose(after[1], 0) and np.allclose(after[2], 0)


def test_excite_cli(tmp_path):
    from click.testing import CliRunner

    from workbench.cli.main import cli

    out = tmp_path / "ex"
    r = CliRunner().invoke(cli, ["excite", "--robot", "double_pendulum", "--out", str(out), "--harmonics", "2",
                                 "--base-frequency", "0.5", "--seed", "1"])
    assert r.exit_code == 0, r.output
    assert (out / "excitation.csv").is_file() and (out / "excitation.json").is_file()
    bad = tmp_path / "bad"
    for args in (["--robot", "no_such_robot"], ["--robot", "double_pendulum", "--harmonics", "0"],
                 ["--robot", "double_pendulum", "--base-frequency", "-1"]):
        r = CliRunner().invoke(cli, ["excite", "--out", str(bad)] + args)
        assert r.exit_code == 2, (args, r.output)
        assert not bad.exists(), args
