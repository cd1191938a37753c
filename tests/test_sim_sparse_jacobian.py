"""workbench.sim.integrate.SparseJacobianRHS: a right-hand side that reports its custom
(sparser) Jacobian's pattern, with the same values and the same trajectory under CVODES."""
from __future__ import annotations

import casadi as ca
import numpy as np

from workbench.sim.integrate import SparseJacobianRHS, integrate


def _coupled(n=6):
    """``xdot_i = -k_i x_i + 0.05 (sum_j x_j)``: structurally dense; custom Jacobian diagonal (aggregate frozen)."""
    t, x, p = ca.SX.sym("t"), ca.SX.sym("x", n), ca.SX.sym("p", n)
    s = ca.sum1(x)
    xdot = -p * x + 0.05 * s
    out = ca.SX.sym("out_xdot", n)
    jac = ca.Function("jac_rhs", [t, x, p, out], [ca.SX.zeros(n, 1), ca.diag(-p), ca.diag(-x)],
                      ["t", "x", "p", "out_xdot"], ["jac_xdot_t", "jac_xdot_x", "jac_xdot_p"])
    f = ca.Function("rhs", [t, x, p], [xdot], ["t", "x", "p"], ["xdot"], {"custom_jacobian": jac, "jac_penalty": 0})
    return f


def test_values_and_reported_sparsity():
    seed = 31
    rng = np.random.default_rng(seed)
    f = _coupled()
    cb = SparseJacobianRHS(f, f.jacobian(), name="test_rhs")
    x, p = rng.normal(size=6), rng.uniform(1, 3, 6)
    assert np.allclose(np.asarray(cb(0.0, x, p)).ravel(), np.asarray(f(0.0, x, p)).ravel(), atol=0), f"seed {seed}"
    xs = ca.SX.sym("x", 6)
    assert ca.jacobian_sparsity(f(0.0, xs, ca.DM(p)), xs).nnz() == 36  # the SX Function's own pattern: dense
    jx = cb.jacobian()
    assert jx.sparsity_out(1).nnz() == 6  # d xdot / d x: the diagonal, not the dense structural pattern
    Jx = np.asarray(ca.DM(jx(0.0, x, p, np.zeros(6))[1]))
    assert np.allclose(Jx, np.diag(-p)), f"seed {seed}"


def test_cvodes_trajectory_is_the_same():
    seed = 32
    rng = np.random.default_rng(seed)
    f = _coupled()
    cb = SparseJacobianRHS(f, f.jacobian())
    x0, p = rng.normal(size=6), rng.uniform(1, 3, 6)
    grid = np.linspace(0.0, 2.0, 21)
    solver = {"abstol": 1e-11, "reltol": 1e-10}
    Xa, _ = integrate(cb, x0, p, grid, solver=solver)
    Xb, _ = integrate(f, x0, p, grid, solver=solver)
    A = np.diag(-p) + 0.05 * np.ones((6, 6))
    from scipy.linalg import expm

    exact = np.array([expm(A * t) @ x0 for t in grid])
    assert np.max(np.abs(Xa - exact)) < 1e-8, f"seed {seed}: {np.max(np.abs(Xa - exact))}"
    assert np.max(np.abs(Xa - Xb)) < 1e-8, f"seed {seed}"
