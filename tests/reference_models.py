"""Reference models and the Pinocchio oracles the symbolic layer is proved against.

After Crocoddyl's ``unittest/bindings/test_actions.py`` (one abstract test case,
many models) and SymPy's ``physics/mechanics/models.py`` (a registry of
reference systems): :data:`KNOWN` lists every robot of
:func:`workbench.known_robots`, :data:`ORACLES` says how Pinocchio computes each
public Function, and :class:`ModelVsPinocchio` is the one abstract test class;
``conftest.py`` parametrizes it over every ``(function, reference)`` pair of the
subclass's ``REFERENCES``.

Every random draw is seeded; the seed is in every assertion message.
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

import workbench as wb

__all__ = [
    "Reference",
    "KNOWN",
    "FUNCTIONS",
    "ORACLES",
    "States",
    "random_states",
    "evaluate",
    "rel_errors",
    "assert_close",
    "ModelVsPinocchio",
]

#: Relative tolerance of the exact comparisons (relative to max(1, |reference|)).
TOL = 1e-10
#: Relative tolerance of the central finite differences of Mdot.
FD_TOL = 1e-6
#: Step of the central finite differences on the manifold.
FD_STEP = 1e-5

FUNCTIONS = ("M", "h", "g", "C", "Mdot", "Mdot_fd", "J", "tau", "Y", "Ysl")


@dataclass(frozen=True)
class Reference:
    """One reference model.

    Parameters
    ----------
    name : str
        Test id.
    source : str
        A known robot name, or URDF text (``urdf=True``) written to a temporary file.
    nstates : int
        Number of seeded random states.
    seed : int
        Seed of the states (and of the URDF generator for random trees).
    load_kw : dict
        Extra keywords of :func:`workbench.load_robot` (``tip``, ``gravity``).
    """

    name: str
    source: str
    nstates: int = 200
    seed: int = 0
    urdf: bool = False
    load_kw: dict = field(default_factory=dict, hash=False, compare=False)

    def load(self, tmpdir):
        if not self.urdf:
            return wb.load_robot(self.source, **self.load_kw)
        path = Path(tmpdir) / f"{self.name}.urdf"
        path.write_text(self.source)
        return wb.load_robot(str(path), **self.load_kw)


def _seed_of(name, base=20261213):
    return base + zlib.crc32(name.encode()) % 100000


KNOWN = [Reference(n, n, nstates=200, seed=_seed_of(n)) for n in wb.known_robots()]


# ----------------------------------------------------------------------------
@dataclass
class States:
    """``N`` states as columns: q (nq x N), v, a, vr, ar (nv x N)."""

    Q: np.ndarray
    V: np.ndarray
    A: np.ndarray
    VR: np.ndarray
    AR: np.ndarray
    seed: int

    @property
    def n(self):
        return self.Q.shape[1]


def random_states(model, n, seed):
    """Seeded states; ``q = integrate(neutral, dq)`` lies on the manifold."""
    rng = np.random.default_rng(seed)
    q0 = pin.neutral(model)
    Q = np.empty((model.nq, n))
    for k in range(n):
        Q[:, k] = pin.integrate(model, q0, rng.uniform(-np.pi, np.pi, model.nv))
    V, A, VR, AR = (rng.uniform(-lim, lim, (model.nv, n)) for lim in (2.0, 5.0, 2.0, 5.0))
    return States(Q, V, A, VR, AR, seed)


def _unstack(out, n):
    """``horzcat`` of ``n`` equal blocks -> array (n, rows, cols)."""
    out = np.asarray(out, dtype=float)
    rows, total = out.shape
    cols = total // n
    return out.reshape(rows, n, cols).transpose(1, 0, 2)


def evaluate(f, n, *columns):
    """Evaluate the casadi Function ``f`` at ``n`` stacked columns in one mapped call."""
    return _unstack(f.map(n)(*columns), n)


# ----------------------------------------------------------------------------
# Pinocchio oracles: (model, data, robot, q, v, a, vr, ar) -> ndarray


def _crba(model, data, q):
    M = pin.crba(model, data, q)
    return np.triu(M) + np.triu(M, 1).T


def _coriolis(model, data, q, v):
    return np.array(pin.computeCoriolisMatrix(model, data, q, v))


def _jacobian(model, data, robot, q):
    pin.computeJointJacobians(model, data, q)
    pin.updateFramePlacements(model, data)
    return np.array(pin.getFrameJacobian(model, data, robot.tip_id, pin.LOCAL_WORLD_ALIGNED))


def _mdot_fd(model, data, q, v):
    h = FD_STEP
    Mp = _crba(model, data, pin.integrate(model, q, h * v))
    Mm = _crba(model, data, pin.integrate(model, q, -h * v))
    return (Mp - Mm) / (2 * h)


def _drive_cols(robot, v, a):
    """The drive terms' regressor columns of ``robot`` in closed form (workbench.model.drive): per term of
    ``robot.drive.terms`` a diagonal block, ``diag(a)``, ``diag(v)``, ``diag(tanh(v / vs))``, the identity."""
    d = robot.drive
    cols = {"Ia": a, "Fv": v, "Fc": np.tanh(v / d.coulomb_velocity), "Fo": np.ones_like(v)}
    return np.hstack([np.diag(cols[t]) for t in d.terms]) if d.terms else np.zeros((v.size, 0))


def _friction(robot, v):
    d = robot.drive
    return d.viscous * v + d.coulomb * np.tanh(v / d.coulomb_velocity) + d.offset


def _ysl_ref(model, data, pi, q, v, vr, ar, robot=None):
    """Pinocchio's ``M ar + C vr + g`` (its ``M`` has the armature) plus the friction (the oracle of ``Ysl pi``)."""
    M = _crba(model, data, q)
    C = _coriolis(model, data, q, v)
    g = np.array(pin.computeGeneralizedGravity(model, data, q))
    return M @ ar + C @ vr + g + (_friction(robot, v) if robot is not None else 0.0)


ORACLES = {
    "M": lambda m, d, r, q, v, a, vr, ar: _crba(m, d, q),
    "h": lambda m, d, r, q, v, a, vr, ar: np.array(pin.nonLinearEffects(m, d, q, v))[:, None],
    "g": lambda m, d, r, q, v, a, vr, ar: np.array(pin.computeGeneralizedGravity(m, d, q))[:, None],
    "C": lambda m, d, r, q, v, a, vr, ar: _coriolis(m, d, q, v),
    "Mdot": lambda m, d, r, q, v, a, vr, ar: (lambda C: C + C.T)(_coriolis(m, d, q, v)),
    "Mdot_fd": lambda m, d, r, q, v, a, vr, ar: _mdot_fd(m, d, q, v),
    "J": lambda m, d, r, q, v, a, vr, ar: _jacobian(m, d, r, q),
    "tau": lambda m, d, r, q, v, a, vr, ar: np.array(pin.rnea(m, d, q, v, a))[:, None],
    # (nv x 10 nb; eigenpy returns a 1 x n matrix of a one-joint tree as a vector: reshaped)
    "Y": lambda m, d, r, q, v, a, vr, ar: np.hstack([np.array(pin.computeJointTorqueRegressor(m, d, q, v, a)).reshape(m.nv, -1),
                                                     _drive_cols(r, v, a)]),
}


def _symbolic_values(sym, fname, S):
    """(N, rows, cols) values of the workbench Function behind ``fname``."""
    n = S.n
    if fname == "Mdot_fd":
        fname = "Mdot"
    f = sym.functions[fname]
    args = {
        "M": (S.Q,),
        "g": (S.Q,),
        "J": (S.Q,),
        "h": (S.Q, S.V),
        "C": (S.Q, S.V),
        "Mdot": (S.Q, S.V),
        "tau": (S.Q, S.V, S.A),
        "Y": (S.Q, S.V, S.A),
        "Ysl": (S.Q, S.V, S.VR, S.AR),
    }[fname]
    out = evaluate(f, n, *args)
    if fname == "Ysl":  # the check is Ysl pi == M ar + C vr + g
        out = out @ np.asarray(sym.pi)[:, None]
    return out


def _reference_values(robot, sym, fname, S):
    model = robot.model
    data = model.createData()
    out = []
    f = sym.functions["Mdot" if fname == "Mdot_fd" else fname]
    shape = (f.size1_out(0), 1 if fname == "Ysl" else f.size2_out(0))
    for k in range(S.n):
        q, v, a, vr, ar = S.Q[:, k], S.V[:, k], S.A[:, k], S.VR[:, k], S.AR[:, k]
        if fname == "Ysl":
            r = _ysl_ref(model, data, sym.pi, q, v, vr, ar, robot)
        else:
            r = ORACLES[fname](model, data, robot, q, v, a, vr, ar)
        r = np.asarray(r, dtype=float)
        assert r.size == shape[0] * shape[1], f"Pinocchio's {fname} has shape {r.shape}, expected {shape}"
        out.append(r.reshape(shape))  # eigenpy returns n x 1 matrices as 1-D arrays
    return np.array(out)


def rel_errors(got, ref):
    """Per-state ``|got - ref| / max(1, |ref|)`` (Frobenius norms)."""
    num = np.linalg.norm((got - ref).reshape(len(ref), -1), axis=1)
    den = np.maximum(1.0, np.linalg.norm(ref.reshape(len(ref), -1), axis=1))
    return num / den


def assert_close(got, ref, tol, what, seed, S=None):
    """Assert every state within ``tol``; the message has the seed and the worst state."""
    assert got.shape == ref.shape, f"{what}: shape {got.shape} != reference {ref.shape} (seed {seed})"
    assert np.all(np.isfinite(got)), f"{what}: non-finite values (seed {seed})"
    err = rel_errors(got, ref)
    k = int(np.argmax(err))
    state = ""
    if S is not None:
        state = f"; q={S.Q[:, k].tolist()} v={S.V[:, k].tolist()}"
    assert err[k] <= tol, (
        f"{what}: relative error {err[k]:.3e} > {tol:g} at state {k} of {len(err)} (seed {seed}){state}"
    )
    return float(err[k])


# ----------------------------------------------------------------------------
class ModelVsPinocchio:
    """The one abstract test class: every Function of every reference vs Pinocchio.

    Subclasses set ``REFERENCES`` (a list of :class:`Reference`); the fixtures
    ``ref`` and ``fname`` are parametrized by ``conftest.pytest_generate_tests``
    and ``loaded(ref) -> (robot, sym, states)`` is a cached session fixture.
    """

    REFERENCES: list = []
    BASE_STATES = 30

    def test_function(self, loaded, ref, fname):
        robot, sym, S = loaded(ref)
        got = _symbolic_values(sym, fname, S)
        want = _reference_values(robot, sym, fname, S)
        tol = FD_TOL if fname == "Mdot_fd" else TOL
        what = f"{fname} of {ref.name} vs Pinocchio" + (" central differences" if fname == "Mdot_fd" else "")
        assert_close(got, want, tol, what, S.seed, S)

    def test_shapes_and_names(self, loaded, ref):
        """Shapes as documented; every input and output named."""
        robot, sym, _ = loaded(ref)
        nq, nv = robot.nq, robot.nv
        shapes = {
            "M": (nv, nv), "h": (nv, 1), "g": (nv, 1), "C": (nv, nv), "Mdot": (nv, nv),
            "J": (6, nv), "tau": (nv, 1), "Y": (nv, sym.np), "Ysl": (nv, sym.np),
        }
        for name, f in sym.functions.items():
            assert f.size_out(0) == shapes[name], f"{name} of {ref.name}: {f.size_out(0)} != {shapes[name]}"
            assert f.size_in(0) == (nq, 1), f"{name} of {ref.name}: q input {f.size_in(0)}"
            assert f.name_in(0) == "q"
            for i in range(1, f.n_in()):
                assert f.size_in(i) == (nv, 1)
        assert sym.g.name_out(0) == "tau_g"
        assert [sym.Ysl.name_in(i) for i in range(4)] == ["q", "v", "vr", "ar"]

    def test_base_parameters(self, loaded, ref):
        """``Yb beta == Y pi`` at fresh states; rank == numerical rank of stacked Y."""
        robot, sym, S = loaded(ref)
        base = sym.base
        model, data = robot.model, robot.model.createData()
        fresh_seed = S.seed + 7919  # not the seed the base parameters were computed with
        assert fresh_seed != base.seed
        F = random_states(model, max(self.BASE_STATES, 2 * sym.np // robot.nv + 5), fresh_seed)
        pi = np.asarray(sym.pi)
        beta = base.values(pi)
        Yb = evaluate(base.Yb, F.n, F.Q, F.V, F.A)
        got = Yb @ beta[:, None]
        Ys = np.array(
            [
                np.hstack([np.reshape(pin.computeJointTorqueRegressor(model, data, F.Q[:, k], F.V[:, k], F.A[:, k]),
                                      (robot.nv, -1)), _drive_cols(robot, F.V[:, k], F.A[:, k])])
                for k in range(F.n)
            ]
        )
        want = Ys @ pi[:, None]
        assert_close(got, want, TOL, f"Yb beta vs Pinocchio Y pi of {ref.name}", fresh_seed, F)
        W = Ys.reshape(-1, sym.np)
        s = np.linalg.svd(W, compute_uv=False)
        tol = max(W.shape) * np.finfo(float).eps * s[0] * 1e3
        rank = int(np.sum(s > tol))
        gap = f"singular values around the cut: {s[max(rank - 1, 0):rank + 1].tolist()}"
        assert base.rank == rank, (
            f"base rank of {ref.name} is {base.rank}, numerical rank of {W.shape} stacked Pinocchio regressors "
            f"is {rank} (seed {fresh_seed}; {gap})"
        )
        assert len(base.columns) == base.rank and base.grouping.shape == (base.rank, sym.np)
