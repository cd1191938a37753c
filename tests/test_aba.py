"""Forward dynamics (ABA), Minv and the RNEA / ABA derivatives against Pinocchio.

Per known robot: 200 seeded states (q on the manifold), ``aba`` vs ``pin.aba``,
``Minv`` vs ``pin.computeMinverse``, ``rnea_derivatives`` vs
``pin.computeRNEADerivatives`` and ``aba_derivatives`` vs
``pin.computeABADerivatives``, relative error <= 1e-9 (relative to
``max(1, |reference|)``). The random trees of ``random_trees.py`` (continuous,
prismatic, unaligned axes, fixed-merged bodies, branches) get 20 states each.
Independent routes besides Pinocchio: central differences of ``aba`` on the
configuration manifold, the closed-form two-link arm with symbolic thesis
parameters, and a true plant with parameter error through the ``inertial``
parameterization.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from random_trees import TREE_SEEDS, random_tree
from reference_models import KNOWN, Reference, assert_close, random_states

import workbench as wb
from workbench.errors import WorkbenchError
from workbench.model.symbolic import DYNAMICS_FUNCTION_NAMES

#: Relative tolerance against Pinocchio (issue 11: forward dynamics <= 1e-9).
TOL = 1e-9


def _sym2(M):
    """Pinocchio fills only the upper triangle of M and Minv."""
    M = np.asarray(M, dtype=float)
    return np.triu(M) + np.triu(M, 1).T


def mapped(f, n, *cols):
    """Outputs of ``f`` at ``n`` stacked columns (one mapped call): list of (n, rows, cols) arrays."""
    out = f.map(n)(*cols)
    if f.n_out() == 1:
        out = [out]
    res = []
    for i, o in enumerate(out):
        o = np.asarray(o, dtype=float)
        r, c = f.size_out(i)
        res.append(o.reshape(r, n, c).transpose(1, 0, 2))
    return res


def pinocchio_values(model, S, taus):
    """Pinocchio's aba, Minv, RNEA derivatives (at a = S.A) and ABA derivatives (at taus)."""
    data = model.createData()
    out = {k: [] for k in ("aba", "Minv", "rd_q", "rd_v", "rd_a", "ad_q", "ad_v", "ad_tau", "C")}
    for k in range(S.n):
        q, v, a, tau = S.Q[:, k], S.V[:, k], S.A[:, k], taus[:, k]
        out["aba"].append(np.asarray(pin.aba(model, data, q, v, tau)).reshape(-1, 1))
        out["Minv"].append(_sym2(pin.computeMinverse(model, data, q)))
        dq, dv, da = pin.computeRNEADerivatives(model, data, q, v, a)
        out["rd_q"].append(np.array(dq))
        out["rd_v"].append(np.array(dv))
        out["rd_a"].append(_sym2(da))
        dq, dv, dt = pin.computeABADerivatives(model, data, q, v, tau)
        out["ad_q"].append(np.array(dq))
        out["ad_v"].append(np.array(dv))
        out["ad_tau"].append(_sym2(dt))
        out["C"].append(np.array(pin.computeCoriolisMatrix(model, data, q, v)))
    return {k: np.array(v) for k, v in out.items()}


def workbench_values(sym, S, taus, extra=()):
    n = S.n
    ex = [np.tile(np.asarray(e, dtype=float).reshape(-1, 1), (1, n)) for e in extra]
    (qdd,) = mapped(sym.aba, n, S.Q, S.V, taus, *ex)
    (Mi,) = mapped(sym.Minv, n, S.Q, *ex)
    rq, rv, ra = mapped(sym.rnea_derivatives, n, S.Q, S.V, S.A, *ex)
    aq, av, at = mapped(sym.aba_derivatives, n, S.Q, S.V, taus, *ex)
    (C,) = mapped(sym.C_analytic, n, S.Q, S.V, *ex)
    return {"aba": qdd, "Minv": Mi, "rd_q": rq, "rd_v": rv, "rd_a": ra, "ad_q": aq, "ad_v": av, "ad_tau": at, "C": C}


def _taus(model, S):
    """Seeded torques: inverse dynamics of the drawn accelerations (so qdd is of order 1)
    plus a seeded perturbation."""
    rng = np.random.default_rng(S.seed + 1)
    data = model.createData()
    return np.column_stack(
        [pin.rnea(model, data, S.Q[:, k], S.V[:, k], S.A[:, k]) for k in range(S.n)]
    ) + rng.uniform(-1, 1, S.A.shape)


def check_against_pinocchio(robot, sym, S, what):
    taus = _taus(robot.model, S)
    want = pinocchio_values(robot.model, S, taus)
    got = workbench_values(sym, S, taus)
    worst = {}
    for key in want:
        worst[key] = assert_close(got[key], want[key], TOL, f"{key} of {what} vs Pinocchio", S.seed, S)
    return worst


# ----------------------------------------------------------------------------
@pytest.mark.parametrize("ref", KNOWN, ids=[r.name for r in KNOWN])
def test_known_robot_vs_pinocchio(loaded, ref):
    robot, sym, S = loaded(ref)
    assert S.n >= 200
    check_against_pinocchio(robot, sym, S, ref.name)


# the same references (names, seeds, 20 states) as test_random_trees.py, so that one
# session builds each tree's model once (conftest's ``loaded`` cache)
TREES = [
    Reference(f"tree{s}", random_tree(s).urdf, nstates=20, seed=s + 100000, urdf=True, load_kw=random_tree(s).load_kw)
    for s in TREE_SEEDS
]


@pytest.mark.parametrize("ref", TREES, ids=[r.name for r in TREES])
def test_random_tree_vs_pinocchio(loaded, ref):
    robot, sym, S = loaded(ref)
    check_against_pinocchio(robot, sym, S, ref.name)


def test_trees_cover_continuous_and_prismatic(loaded):
    kinds = set()
    for ref in TREES:
        kinds |= {j.kind for j in loaded(ref)[1].kinematics.joints}
    assert kinds == {"revolute", "continuous", "prismatic"}


# ----------------------------------------------------------------------------
def test_names_shapes_and_size_checks():
    robot = wb.load_robot("panda")
    sym = robot.symbolic()
    nq, nv = robot.nq, robot.nv
    assert sym.aba.name_in() == ["q", "v", "tau"] and sym.aba.name_out() == ["qdd"]
    assert sym.Minv.name_in() == ["q"] and sym.Minv.name_out() == ["Minv"]
    assert sym.rnea_derivatives.name_in() == ["q", "v", "a"]
    assert sym.rnea_derivatives.name_out() == ["dtau_dq", "dtau_dv", "dtau_da"]
    assert sym.aba_derivatives.name_in() == ["q", "v", "tau"]
    assert sym.aba_derivatives.name_out() == ["dqdd_dq", "dqdd_dv", "dqdd_dtau"]
    for name in DYNAMICS_FUNCTION_NAMES:
        f = getattr(sym, name)
        assert f.size_in(0) == (nq, 1)
        for i in range(f.n_out()):
            assert f.size_out(i) == ((nv, 1) if name in ("aba", "friction") else (nv, nv)), (name, i)
    with pytest.raises(WorkbenchError, match=r"aba: input 'tau' must have shape \(7, 1\)"):
        sym.aba(np.zeros(nq), np.zeros(nv), np.zeros(3))
    with pytest.raises(WorkbenchError, match="takes 1 inputs"):
        sym.Minv(np.zeros(nq), np.zeros(nv))


def test_continuous_joint_tangent_space():
    """A tree with continuous joints: nq > nv, derivative w.r.t. q has nv columns and
    equals central differences of ``aba`` along ``integrate(q, h e_k)``."""
    seed = next(s for s in TREE_SEEDS if any(m[1] == "continuous" for m in random_tree(s).moving))
    import tempfile
    from pathlib import Path

    t = random_tree(seed)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "t.urdf"
        p.write_text(t.urdf)
        robot = wb.load_robot(str(p), **t.load_kw)
    model = robot.model
    assert model.nq > model.nv, f"tree seed {seed}"
    sym = robot.symbolic()
    S = random_states(model, 10, seed + 300000)
    taus = S.A
    h = 1e-6
    for k in range(S.n):
        q, v, tau = S.Q[:, k], S.V[:, k], taus[:, k]
        dq, dv, dt = (np.asarray(x) for x in sym.aba_derivatives(q, v, tau))
        rq, rv, ra = (np.asarray(x) for x in sym.rnea_derivatives(q, v, tau))
        assert dq.shape == (model.nv, model.nv)
        fd = np.zeros_like(dq)
        fr = np.zeros_like(rq)
        for c in range(model.nv):
            e = np.zeros(model.nv)
            e[c] = h
            qp, qm = pin.integrate(model, q, e), pin.integrate(model, q, -e)
            fd[:, c] = (np.asarray(sym.aba(qp, v, tau)) - np.asarray(sym.aba(qm, v, tau))).ravel() / (2 * h)
            fr[:, c] = (np.asarray(sym.tau(qp, v, tau)) - np.asarray(sym.tau(qm, v, tau))).ravel() / (2 * h)
        scale = max(1.0, np.abs(fd).max())
        assert np.abs(dq - fd).max() <= 1e-5 * scale, f"tree seed {seed}, state {k}: dqdd_dq vs central differences"
        assert np.abs(rq - fr).max() <= 1e-5 * max(1.0, np.abs(fr).max()), f"tree seed {seed}, state {k}"


def test_thesis_parameters_closed_form():
    """``aba`` and ``Minv`` with symbolic thesis parameters equal the hand-derived two-link
    arm at seeded random parameter values (not only the URDF's)."""
    from test_closed_forms_oracle import two_link

    robot = wb.load_robot("thesis-arm")
    symt = robot.symbolic("point-masses")
    assert symt.aba.name_in() == ["q", "v", "tau", "m1", "m2", "l1", "l2", "g"]
    seed = 20261215
    rng = np.random.default_rng(seed)
    for k in range(50):
        q, v, tau = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-2, 2, 2), rng.uniform(-20, 20, 2)
        P = [rng.uniform(0.5, 3), rng.uniform(0.5, 3), rng.uniform(0.2, 1.5), rng.uniform(0.2, 1.5), rng.uniform(1, 10)]
        M, C, g, _ = two_link(q, v, *P)[:4]
        want = np.linalg.solve(M, tau - C @ v - g)
        got = np.asarray(symt.aba(q, v, tau, *P)).ravel()
        assert np.abs(got - want).max() <= 1e-10 * max(1, np.abs(want).max()), f"seed {seed}, draw {k}: {P}"
        Mi = np.asarray(symt.Minv(q, *P))
        assert np.abs(Mi - np.linalg.inv(M)).max() <= 1e-10 * max(1, np.abs(Mi).max()), f"seed {seed}, draw {k}"
        dq, dv, dt = (np.asarray(x) for x in symt.aba_derivatives(q, v, tau, *P))
        assert np.abs(dt - Mi).max() <= 1e-12 * max(1, np.abs(Mi).max()), f"seed {seed}, draw {k}"


def test_true_plant_with_parameter_error():
    """``aba(q, v, tau; pi_true)`` (inertial parameterization) is Pinocchio's ABA of the model
    whose inertias are ``pi_true``: a closed loop can simulate a plant with parameter error."""
    robot = wb.load_robot("ur5")
    symi = robot.symbolic("inertial")
    assert symi.aba.name_in() == ["q", "v", "tau", "pi"]
    seed = 20261216
    rng = np.random.default_rng(seed)
    model = robot.model.copy()
    pi_true = np.array(robot.symbolic().pi, dtype=float)
    for i in range(1, model.njoints):
        I = model.inertias[i]
        new = pin.Inertia(I.mass * rng.uniform(0.8, 1.2), I.lever + rng.uniform(-0.01, 0.01, 3), I.inertia * rng.uniform(0.9, 1.1))
        model.inertias[i] = new
        pi_true[10 * (i - 1) : 10 * i] = new.toDynamicParameters()
    S = random_states(model, 40, seed)
    taus = _taus(model, S)
    want = pinocchio_values(model, S, taus)
    got = workbench_values(symi, S, taus, extra=[pi_true])
    for key in want:
        assert_close(got[key], want[key], TOL, f"{key} of ur5 with parameter error", seed, S)
    nominal = workbench_values(robot.symbolic(), S, taus)
    assert np.abs(nominal["aba"] - want["aba"]).max() > 1e-3, f"the parameter error is not visible (seed {seed})"


def test_oracle_detects_a_perturbation():
    """The comparison is not vacuous: a 1e-7 change of one inertia entry is caught."""
    robot = wb.load_robot("xarm7")
    S = random_states(robot.model, 20, 4242)
    model = robot.model.copy()
    I = model.inertias[4]
    J = np.array(I.inertia)
    J[0, 0] *= 1 + 1e-7
    model.inertias[4] = pin.Inertia(I.mass, I.lever, J)
    taus = _taus(robot.model, S)
    want = pinocchio_values(model, S, taus)
    got = workbench_values(robot.symbolic(), S, taus)
    with pytest.raises(AssertionError, match="relative error"):
        assert_close(got["ad_q"], want["ad_q"], 1e-12, "perturbed", 4242, S)
    assert np.abs(got["aba"] - want["aba"]).max() > 1e-12, "seed 4242"


def test_graphs_are_small():
    """ABA is O(n) in operations, not a symbolic factorisation of M: for every known
    robot its op count stays within a small multiple of RNEA's ``h``."""
    for name in ("ur5", "xarm7", "panda", "kinova"):
        sym = wb.load_robot(name).symbolic()
        ratio = sym.aba.n_instructions() / sym.h.n_instructions()
        assert ratio < 3.0, f"{name}: aba has {sym.aba.n_instructions()} ops, h {sym.h.n_instructions()}"


@pytest.mark.parametrize("seed", TREE_SEEDS[:40])
def test_analytic_rnea_derivatives_equal_ad(seed):
    """The world-frame analytic RNEA derivatives equal CasADi AD of the SX RNEA graph
    (times the tangent map) on seeded random trees, symbolically evaluated at seeded states."""
    import tempfile
    from pathlib import Path

    import casadi as ca

    from workbench.model import dynamics as dyn

    t = random_tree(seed)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "t.urdf"
        p.write_text(t.urdf)
        robot = wb.load_robot(str(p), **t.load_kw)
    kin = robot.symbolic().kinematics
    q, v, a = ca.SX.sym("q", robot.nq), ca.SX.sym("v", robot.nv), ca.SX.sym("a", robot.nv)
    F = ca.Function("an", [q, v, a], list(dyn.rnea_derivatives_analytic(kin, q, v, a)))
    G = ca.Function("ad", [q, v, a], list(dyn.rnea_derivatives_ad(kin, q, v, a)))
    S = random_states(robot.model, 10, seed + 400000)
    got, want = mapped(F, S.n, S.Q, S.V, S.A), mapped(G, S.n, S.Q, S.V, S.A)
    for name, x, y in zip(("dtau_dq", "dtau_dv", "dtau_da"), got, want):
        assert_close(x, y, 1e-10, f"analytic {name} vs AD, tree seed {seed}", S.seed, S)
