"""workbench.loop.coupling: coupling tables, their Laplacian, and the structured loop solve,
against dense NumPy computations."""
from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from workbench.errors import WorkbenchError
from workbench.loop.coupling import (
    coupling_table,
    is_uniform,
    laplacian_apply,
    loop_condition,
    loop_matrix,
    solve_structured,
    weighted_sums,
)


def _dense_laplacian(K):
    p, _, n = K.shape
    L = np.zeros((p * n, p * n))
    for i in range(p):
        for j in range(p):
            if i != j:
                L[i * n:(i + 1) * n, i * n:(i + 1) * n] += np.diag(K[i, j])
                L[i * n:(i + 1) * n, j * n:(j + 1) * n] -= np.diag(K[i, j])
    return L


def test_tables_of_each_kind():
    K = coupling_table(3, 2)
    assert K.shape == (3, 3, 2) and np.all(K[~np.eye(3, dtype=bool)] == 0.5) and np.all(K[np.eye(3, dtype=bool)] == 0)
    assert np.all(coupling_table(4, 2, {"kind": "all-to-all", "total": 1.5})[0, 1] == 0.5)
    R = coupling_table(5, 1, {"kind": "ring", "gain": 2.0})[..., 0]
    assert [np.flatnonzero(R[i]).tolist() for i in range(5)] == [[1, 4], [0, 2], [1, 3], [2, 4], [0, 3]]
    assert np.all(coupling_table(5, 1, {"kind": "ring", "total": 1.0})[0, 1] == 0.5)
    T = coupling_table(2, 3, [[9.0, 1.0], [2.0, 9.0]])
    assert T[0, 0].tolist() == [0, 0, 0] and T[0, 1].tolist() == [1, 1, 1] and T[1, 0].tolist() == [2, 2, 2]
    assert coupling_table(3, 2, [0.1, 0.2])[2, 0].tolist() == [0.1, 0.2]


@pytest.mark.parametrize("spec, match", [
    ({"kind": "star"}, "unknown coupling kind"),
    ({"kind": "all-to-all", "gain": 1, "total": 2}, "not both"),
    ({"gain": 1, "weight": 2}, "unknown key"),
    ({"kind": "table", "table": [[0, -1], [1, 0]]}, ">= 0"),
    ({"kind": "table", "table": [[0, 1, 2]]}, "shape"),
    ({"kind": "table", "table": [[0, np.inf], [1, 0]]}, "finite"),
])
def test_bad_tables_are_refused(spec, match):
    with pytest.raises(WorkbenchError, match=match):
        coupling_table(2, 2, spec)


def test_uniform_detection():
    assert is_uniform(coupling_table(4, 2, 0.3))[0]
    assert np.all(is_uniform(coupling_table(4, 2, 0.3))[1] == 0.3)
    assert is_uniform(coupling_table(4, 2, {"kind": "ring", "gain": 1.0})) == (False, None)
    assert is_uniform(coupling_table(1, 2))[0]


@pytest.mark.parametrize("spec", [0.4, {"kind": "ring", "gain": [0.2, 0.7]}, "table"])
def test_laplacian_and_sums_match_the_dense_matrix(spec):
    seed = 20240611
    rng = np.random.default_rng(seed)
    p, n = 4, 2
    if spec == "table":
        spec = {"kind": "table", "table": rng.uniform(0, 1, (p, p, n))}
    K = coupling_table(p, n, spec)
    X = [rng.normal(size=n) for _ in range(p)]
    got = np.concatenate(laplacian_apply(K, X))
    want = _dense_laplacian(K) @ np.concatenate(X)
    assert np.allclose(got, want, rtol=0, atol=1e-12), f"seed {seed}"
    w = weighted_sums(K, X)
    for i in range(p):
        ref = sum(K[i, j] * X[j] for j in range(p) if j != i)
        assert np.allclose(w[i], ref, atol=1e-12), f"seed {seed}, agent {i}"
    Xs = [ca.SX.sym(f"x{i}", n) for i in range(p)]
    f = ca.Function("L", Xs, laplacian_apply(K, Xs))
    assert np.allclose(np.concatenate([np.asarray(v).ravel() for v in f(*X)]), want, atol=1e-12), f"seed {seed} (SX)"


@pytest.mark.parametrize("spec", [0.5, {"kind": "ring", "gain": 0.3}])
@pytest.mark.parametrize("p", [1, 3, 5])
def test_structured_solve_matches_a_dense_solve(spec, p):
    seed = 7 + p
    rng = np.random.default_rng(seed)
    n = 2
    K = coupling_table(p, n, spec)
    A = [np.eye(n) * 3 + 0.3 * rng.normal(size=(n, n)) for _ in range(p)]
    T = [np.eye(n) + 0.2 * rng.normal(size=(n, n)) for _ in range(p)]
    r = [rng.normal(size=n) for _ in range(p)]
    big = loop_matrix(A, T, K)
    from scipy.linalg import block_diag

    assert np.allclose(big, block_diag(*A) + block_diag(*T) @ _dense_laplacian(K)), f"seed {seed}"
    want = np.linalg.solve(big, np.concatenate(r))
    got = solve_structured([ca.DM(a) for a in A], [ca.DM(t) for t in T], [ca.DM(v) for v in r], K)
    got = np.concatenate([np.asarray(ca.evalf(g)).ravel() for g in got])
    assert np.allclose(got, want, rtol=1e-10, atol=1e-12), f"seed {seed}, p {p}, spec {spec}"
    cond, smin = loop_condition(A, T, K)
    assert cond == pytest.approx(np.linalg.cond(big), rel=1e-8) and smin > 0, f"seed {seed}"


def test_loop_condition_singular_and_not_finite():
    K = coupling_table(2, 1, 1.0)
    A = [np.array([[1.0]]), np.array([[1.0]])]
    T = [np.array([[-0.5]]), np.array([[-0.5]])]  # A + T L singular: [[0.5, 0.5], [0.5, 0.5]]
    assert loop_condition(A, T, K)[0] > 1e15
    with pytest.raises(WorkbenchError, match="not finite"):
        loop_condition([np.array([[np.nan]]), A[1]], T, K)
