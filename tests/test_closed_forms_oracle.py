"""Closed-form oracles for one- and two-link arms (a route independent of Pinocchio).

The formulas below are derived here from mechanics (positions of the masses,
kinetic and potential energy, Christoffel symbols), not copied from the thesis,
whose printed (3.3)-(3.25) contain errors.

Two-link planar arm, point masses ``m1, m2`` at the link ends, lengths ``l1, l2``,
angles from the horizontal, ``q2`` relative, positive raising the arm; the mass
positions in the vertical (x, z) plane are

    p1 = l1 (c1, s1),   p2 = p1 + l2 (c12, s12),

so ``T = 1/2 m1 |p1'|^2 + 1/2 m2 |p2'|^2`` and ``V = g (m1 z1 + m2 z2)`` give

    M11 = m1 l1^2 + m2 (l1^2 + l2^2 + 2 l1 l2 c2),  M12 = m2 (l2^2 + l1 l2 c2),  M22 = m2 l2^2,
    g(q) = [(m1 + m2) g l1 c1 + m2 g l2 c12,  m2 g l2 c12],

and with ``hh = -m2 l1 l2 s2`` the Christoffel symbols give
``C = [[hh v2, hh (v1 + v2)], [-hh v1, 0]]`` and ``Mdot = [[2 hh v2, hh v2], [hh v2, 0]]``.
The tip ``l1 (c1, s1) + l2 (c12, s12)`` has the planar Jacobian rows
``[[-l1 s1 - l2 s12, -l2 s12], [l1 c1 + l2 c12, l2 c12]]``.
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
from reference_models import _reference_values, assert_close, random_states

import workbench as wb
from workbench.model.point_masses import point_mass_pi, point_mass_values

TOL = 1e-10
SEED_THESIS = 3300
SEED_PENDULUM = 3400
N = 200


# ----------------------------------------------------------------------------
# closed forms (numpy, by hand)


def two_link(q, v, m1, m2, l1, l2, g):
    """Hand-derived ``M, C, g, Mdot, (x, z) Jacobian rows`` of the two-link point-mass arm."""
    c1, s1 = np.cos(q[0]), np.sin(q[0])
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    c12, s12 = np.cos(q[0] + q[1]), np.sin(q[0] + q[1])
    M = np.array(
        [
            [m1 * l1**2 + m2 * (l1**2 + l2**2 + 2 * l1 * l2 * c2), m2 * (l2**2 + l1 * l2 * c2)],
            [m2 * (l2**2 + l1 * l2 * c2), m2 * l2**2],
        ]
    )
    G = np.array([(m1 + m2) * g * l1 * c1 + m2 * g * l2 * c12, m2 * g * l2 * c12])
    hh = -m2 * l1 * l2 * s2
    C = np.array([[hh * v[1], hh * (v[0] + v[1])], [-hh * v[0], 0.0]])
    Mdot = np.array([[2 * hh * v[1], hh * v[1]], [hh * v[1], 0.0]])
    Jp = np.array([[-l1 * s1 - l2 * s12, -l2 * s12], [l1 * c1 + l2 * c12, l2 * c12]])
    return M, C, G, Mdot, Jp


def _thesis_draws(seed, n):
    """Random states and parameters m1, m2, l1, l2 in [0.2, 3], g in [1, 20]."""
    rng = np.random.default_rng(seed)
    Q = rng.uniform(-np.pi, np.pi, (2, n))
    V = rng.uniform(-3, 3, (2, n))
    A = rng.uniform(-5, 5, (2, n))
    P = np.vstack([rng.uniform(0.2, 3.0, (4, n)), rng.uniform(1.0, 20.0, (1, n))])
    return Q, V, A, P


def _unstack(out, n):
    out = np.asarray(out, dtype=float)
    rows = out.shape[0]
    return out.reshape(rows, n, -1).transpose(1, 0, 2)


def _call(f, n, *cols):
    return _unstack(f.map(n)(*cols), n)


def _worst(got, want):
    err = np.linalg.norm((got - want).reshape(len(got), -1), axis=1) / np.maximum(
        1.0, np.linalg.norm(want.reshape(len(want), -1), axis=1)
    )
    k = int(np.argmax(err))
    return err[k], k


@pytest.fixture(scope="module")
def thesis():
    robot = wb.load_robot("thesis-arm")
    return robot, robot.symbolic("point-masses")


def test_thesis_parameterization_inputs(thesis):
    _, symt = thesis
    assert [symt.M.name_in(i) for i in range(symt.M.n_in())] == ["q", "m1", "m2", "l1", "l2", "g"]
    assert [symt.h.name_in(i) for i in range(symt.h.n_in())] == ["q", "v", "m1", "m2", "l1", "l2", "g"]


@pytest.mark.parametrize("what", ["M", "C", "g", "Mdot", "J", "h", "tau", "Y"])
def test_thesis_arm_closed_form(thesis, what):
    """symbolic("point-masses") equals the hand-derived formulas at random m1, m2, l1, l2, g, q, v, a."""
    _, symt = thesis
    seed = SEED_THESIS + ["M", "C", "g", "Mdot", "J", "h", "tau", "Y"].index(what)
    Q, V, A, P = _thesis_draws(seed, N)
    pars = [P[i : i + 1] for i in range(5)]
    forms = [two_link(Q[:, k], V[:, k], *P[:, k]) for k in range(N)]
    if what == "M":
        got, want = _call(symt.M, N, Q, *pars), np.array([f[0] for f in forms])
    elif what == "C":
        got, want = _call(symt.C, N, Q, V, *pars), np.array([f[1] for f in forms])
    elif what == "g":
        got, want = _call(symt.g, N, Q, *pars)[:, :, 0], np.array([f[2] for f in forms])
    elif what == "Mdot":
        got, want = _call(symt.Mdot, N, Q, V, *pars), np.array([f[3] for f in forms])
    elif what == "J":
        J = _call(symt.J, N, Q, *pars)
        got = J[:, [0, 2], :]
        want = np.array([f[4] for f in forms])
        # the rest of J: no y motion, rotation about -y, both joints
        rest = J[:, [1, 3, 4, 5], :]
        want_rest = np.broadcast_to(np.array([[0, 0], [0, 0], [-1, -1], [0, 0]], float), rest.shape)
        e, k = _worst(rest, want_rest)
        assert e <= TOL, f"J rows y, wx, wy, wz: error {e:.3e} at draw {k} (seed {seed})"
    elif what == "h":
        got = _call(symt.h, N, Q, V, *pars)[:, :, 0]
        want = np.array([f[1] @ V[:, k] + f[2] for k, f in enumerate(forms)])
    elif what == "tau":
        got = _call(symt.tau, N, Q, V, A, *pars)[:, :, 0]
        want = np.array([f[0] @ A[:, k] + f[1] @ V[:, k] + f[2] for k, f in enumerate(forms)])
    else:  # Y pi with pi of the two point masses equals the closed-form tau
        import casadi as ca

        Y = _call(symt.Y, N, Q, V, A, *pars)
        pis = [
            np.concatenate(
                [np.asarray(ca.DM(point_mass_pi(P[0, k], [P[2, k], 0, 0]))).ravel(),
                 np.asarray(ca.DM(point_mass_pi(P[1, k], [P[3, k], 0, 0]))).ravel()]
            )
            for k in range(N)
        ]
        got = np.array([Y[k] @ pis[k] for k in range(N)])
        want = np.array([f[0] @ A[:, k] + f[1] @ V[:, k] + f[2] for k, f in enumerate(forms)])
    e, k = _worst(got, want)
    assert e <= TOL, (
        f"thesis-arm {what} vs closed form: relative error {e:.3e} at draw {k} (seed {seed}); "
        f"q={Q[:, k].tolist()} v={V[:, k].tolist()} m1,m2,l1,l2,g={P[:, k].tolist()}"
    )


def test_closed_form_catches_a_wrong_formula(thesis):
    """The oracle is not vacuous: a wrong M22 = m2 l2^2 + m2 l1 l2 c2 is caught."""
    _, symt = thesis
    Q, V, A, P = _thesis_draws(SEED_THESIS + 99, 20)
    got = _call(symt.M, 20, Q, *[P[i : i + 1] for i in range(5)])
    wrong = []
    for k in range(20):
        M = two_link(Q[:, k], V[:, k], *P[:, k])[0].copy()
        M[1, 1] += P[1, k] * P[2, k] * P[3, k] * np.cos(Q[1, k])
        wrong.append(M)
    assert _worst(got, np.array(wrong))[0] > 1e-3, f"seed {SEED_THESIS + 99}"


@pytest.mark.parametrize("name", ["thesis-arm", "thesis-arm-horizontal"])
@pytest.mark.parametrize("fname", ["M", "h", "g", "C", "Mdot", "J", "tau", "Y", "Ysl"])
def test_thesis_values_reproduce_numeric_model(name, fname):
    """symbolic("point-masses") at point_mass_values(robot) == symbolic() == Pinocchio."""
    robot = wb.load_robot(name)
    sym, symt = robot.symbolic(), robot.symbolic("point-masses")
    vals = point_mass_values(robot)
    assert set(vals) == {"m1", "m2", "l1", "l2", "g"}
    seed = SEED_THESIS + 500 + len(fname) + (7 if name.endswith("horizontal") else 0)
    S = random_states(robot.model, 50, seed)
    cols = {"M": (S.Q,), "g": (S.Q,), "J": (S.Q,), "h": (S.Q, S.V), "C": (S.Q, S.V), "Mdot": (S.Q, S.V),
            "tau": (S.Q, S.V, S.A), "Y": (S.Q, S.V, S.A), "Ysl": (S.Q, S.V, S.VR, S.AR)}[fname]
    pars = [vals[n] for n in ("m1", "m2", "l1", "l2", "g")]
    got_t = _call(symt.functions[fname], S.n, *cols, *pars)
    got_n = _call(sym.functions[fname], S.n, *cols)
    assert_close(got_t, got_n, 1e-12, f"{name} {fname}: thesis parameters vs URDF numbers", seed, S)
    if fname == "Ysl":
        got_t = got_t @ np.asarray(sym.pi)[:, None]
    assert_close(got_t, _reference_values(robot, sym, fname, S), TOL, f"{name} {fname}: thesis vs Pinocchio", seed, S)


def test_thesis_values_are_the_urdf_numbers():
    assert point_mass_values(wb.load_robot("thesis-arm")) == {"m1": 2.0, "m2": 1.0, "l1": 0.5, "l2": 0.5, "g": 9.8}
    assert point_mass_values(wb.load_robot("thesis-arm-horizontal")) == {"m1": 2.0, "m2": 1.0, "l1": 1.0, "l2": 1.0, "g": 9.8}


def test_thesis_arm_numeric_closed_form():
    """The URDF model itself (no parameterization) is the hand-derived one at m = (2, 1), l = 0.5, g = 9.8."""
    robot = wb.load_robot("thesis-arm")
    sym = robot.symbolic()
    S = random_states(robot.model, N, SEED_THESIS + 700)
    forms = [two_link(S.Q[:, k], S.V[:, k], 2.0, 1.0, 0.5, 0.5, 9.8) for k in range(N)]
    for i, (name, cols) in enumerate([("M", (S.Q,)), ("C", (S.Q, S.V)), ("g", (S.Q,)), ("Mdot", (S.Q, S.V))]):
        got = _call(sym.functions[name], N, *cols)
        want = np.array([f[i] for f in forms]).reshape(got.shape)
        assert_close(got, want, TOL, f"thesis-arm {name} vs closed form", SEED_THESIS + 700, S)


def test_horizontal_arm_gravity_is_exactly_zero():
    """Axes parallel to gravity: g(q) == 0 exactly, in the numeric and the thesis parameterization."""
    robot = wb.load_robot("thesis-arm-horizontal")
    seed = SEED_THESIS + 800
    Q, V, A, P = _thesis_draws(seed, N)
    g_num = np.asarray(robot.symbolic().g.map(N)(Q))
    assert np.all(g_num == 0.0), f"max |g| = {np.abs(g_num).max():.3e} (seed {seed})"
    g_thesis = np.asarray(robot.symbolic("point-masses").g.map(N)(Q, *[P[i : i + 1] for i in range(5)]))
    assert np.all(g_thesis == 0.0), f"max |g| = {np.abs(g_thesis).max():.3e} (seed {seed})"
    model, data = robot.model, robot.model.createData()
    g_pin = max(np.abs(pin.computeGeneralizedGravity(model, data, Q[:, k])).max() for k in range(N))
    assert g_pin <= 1e-12, f"Pinocchio's gravity torque {g_pin:.3e} (seed {seed})"
    # and the horizontal arm's M, C are the same closed form (the plane does not matter)
    symt = robot.symbolic("point-masses")
    got = _call(symt.M, N, Q, *[P[i : i + 1] for i in range(5)])
    want = np.array([two_link(Q[:, k], V[:, k], *P[:, k])[0] for k in range(N)])
    e, k = _worst(got, want)
    assert e <= TOL, f"horizontal M vs closed form {e:.3e} at draw {k} (seed {seed})"


# ----------------------------------------------------------------------------
# one link

ROD = """<?xml version="1.0"?>
<robot name="rod">
  <link name="base_link"/>
  <joint name="hinge" type="revolute">
    <parent link="base_link"/><child link="rod"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="0 1 0"/>
    <limit lower="-10" upper="10" effort="100" velocity="10"/>
  </joint>
  <link name="rod">
    <inertial>
      <origin xyz="0 0 {mz}" rpy="0 0 0"/>
      <mass value="{m}"/>
      <inertia ixx="{I}" ixy="0" ixz="0" iyy="{I}" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="rod"/><child link="tip"/><origin xyz="0 0 {tz}" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
"""

POINT = """<?xml version="1.0"?>
<robot name="point">
  <link name="base_link"/>
  <joint name="hinge" type="continuous">
    <parent link="base_link"/><child link="bob"/>
    <origin xyz="0 0 0" rpy="0 0 0"/><axis xyz="{n}"/>
  </joint>
  <link name="bob">
    <inertial>
      <origin xyz="{c}" rpy="0 0 0"/><mass value="{m}"/>
      <inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/>
    </inertial>
  </link>
  <joint name="tip_joint" type="fixed">
    <parent link="bob"/><child link="tip"/><origin xyz="{c}" rpy="0 0 0"/>
  </joint>
  <link name="tip"/>
</robot>
"""


def _r(x):
    return " ".join(repr(float(v)) for v in np.atleast_1d(x))


@pytest.mark.parametrize("k", range(8))
def test_rod_pendulum(tmp_path, k):
    """Uniform rod of length L hanging from a +y hinge: M = m L^2 / 3, g = m g L/2 sin q, C = 0."""
    seed = SEED_PENDULUM + k
    rng = np.random.default_rng(seed)
    m, L, gmag = rng.uniform(0.1, 5), rng.uniform(0.1, 2), rng.uniform(1, 20)
    p = tmp_path / "rod.urdf"
    p.write_text(ROD.format(m=_r(m), mz=_r(-L / 2), I=_r(m * L**2 / 12), tz=_r(-L)))
    robot = wb.load_robot(str(p), gravity=gmag)
    assert robot.tip == "tip"
    sym = robot.symbolic()
    q = rng.uniform(-np.pi, np.pi, (1, 50))
    v = rng.uniform(-3, 3, (1, 50))
    a = rng.uniform(-5, 5, (1, 50))
    Mw = m * L**2 / 3
    checks = {
        "M": (sym.M.map(50)(q), np.full((1, 50), Mw)),
        "g": (sym.g.map(50)(q), m * gmag * L / 2 * np.sin(q)),
        "C": (sym.C.map(50)(q, v), np.zeros((1, 50))),
        "Mdot": (sym.Mdot.map(50)(q, v), np.zeros((1, 50))),
        "tau": (sym.tau.map(50)(q, v, a), Mw * a + m * gmag * L / 2 * np.sin(q)),
        "J": (
            sym.J.map(50)(q),
            np.vstack([-L * np.cos(q), 0 * q, L * np.sin(q), 0 * q, 1 + 0 * q, 0 * q]),
        ),
    }
    for name, (got, want) in checks.items():
        err = np.abs(np.asarray(got) - want).max() / max(1.0, np.abs(want).max())
        assert err <= TOL, f"rod {name}: error {err:.3e} (seed {seed}; m={m}, L={L}, g={gmag})"


@pytest.mark.parametrize("k", range(8))
def test_point_mass_unaligned_axis(tmp_path, k):
    """Point mass m at c on a continuous hinge about a random unit axis n, random gravity vector.

    p(q) = R(n, q) c; M = m (|c|^2 - (n.c)^2); g(q) = -m gvec . (n x p); C = 0;
    J at the mass = [n x p; n].
    """
    seed = SEED_PENDULUM + 100 + k
    rng = np.random.default_rng(seed)
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    c = rng.uniform(-1, 1, 3)
    m = rng.uniform(0.1, 5)
    gvec = rng.uniform(-10, 10, 3)
    p = tmp_path / "point.urdf"
    p.write_text(POINT.format(n=_r(n), c=_r(c), m=_r(m)))
    robot = wb.load_robot(str(p), gravity=gvec)
    assert robot.nq == 2 and robot.nv == 1
    np.testing.assert_array_equal(robot.gravity, gvec)
    sym = robot.symbolic()
    th = rng.uniform(-np.pi, np.pi, 50)
    Q = np.vstack([np.cos(th), np.sin(th)])
    K = np.array([[0, -n[2], n[1]], [n[2], 0, -n[0]], [-n[1], n[0], 0]])
    Mw = m * (c @ c - (n @ c) ** 2)
    for i in range(50):
        R = np.eye(3) + np.sin(th[i]) * K + (1 - np.cos(th[i])) * K @ K
        pos = R @ c
        dp = np.cross(n, pos)
        want = {"M": Mw, "g": -m * gvec @ dp, "J": np.r_[dp, n]}
        got = {
            "M": float(sym.M(Q[:, i])),
            "g": float(sym.g(Q[:, i])),
            "J": np.asarray(sym.J(Q[:, i])).ravel(),
        }
        for name in want:
            err = np.abs(got[name] - want[name]).max() / max(1.0, np.abs(want[name]).max())
            assert err <= TOL, f"point mass {name}: error {err:.3e} at theta={th[i]} (seed {seed})"
    vv = np.array([[1.7]])
    assert float(sym.C(Q[:, 0], vv)) == 0.0 and float(sym.Mdot(Q[:, 0], vv)) == 0.0, f"seed {seed}"
    # Pinocchio agrees on the same closed form (independent check of the oracle itself)
    data = robot.model.createData()
    assert abs(pin.crba(robot.model, data, Q[:, 0])[0, 0] - Mw) <= TOL * max(1, Mw), f"seed {seed}"
