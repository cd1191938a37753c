"""
A counterexample to a wrong bound
=================================

The same PD loop as in *Proving a Lyapunov step*, with a wrong claim:
``Vdot <= -qd^T Kd qd - 0.1 e^T e``. At ``qd = 0`` the exact derivative is 0 while the bound
is negative for every ``e != 0``. The engine finds such a point, re-evaluates it in 200-bit
ball arithmetic, and only then reports ``fails`` with the counterexample.
"""
import casadi as ca
import matplotlib.pyplot as plt
import numpy as np

import workbench as wb
from workbench.claims import Domain, LyapunovStep, derivative

robot = wb.load_robot("thesis-arm")
sym, n = robot.symbolic(), robot.nv
Kp, Kd = np.diag([30.0] * n), np.diag([5.0] * n)
d = Domain("q, q_des in [-pi, pi]^2, qd in [-3, 3]^2")
q, qd, qdes = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -3, 3), d.var("q_des", n, -np.pi, np.pi)
e = qdes - q
qdd = ca.solve(sym.M(q), sym.g(q) + Kp @ e - Kd @ qd - sym.h(q, qd))
V = 0.5 * qd.T @ sym.M(q) @ qd + 0.5 * e.T @ Kp @ e
bound = -qd.T @ Kd @ qd - 0.1 * ca.dot(e, e)
claim = LyapunovStep("wrong/bound", "Vdot <= -qd^T Kd qd - 0.1 e^T e", V, [(q, qd), (qd, qdd)], bound, "<=", d)
v = claim.evaluate()
print(v.label, "--", v.summary())
cx = v.counterexample
print("point:", cx["point"])
print("high-precision check:", {k: cx["high_precision"][k] for k in list(cx["high_precision"])[:3]})
assert v.verdict == "fails"

# %%
# Along a line through the counterexample
# ---------------------------------------
# Vary ``qd`` along the line ``a (1, 0.5)`` with ``q`` and ``q_des`` at the counterexample: the
# exact ``Vdot`` (the engine's own derivative of ``V`` along the flow) stays above the claimed
# bound, and the gap is largest at ``qd = 0``.
Vdot = derivative(V, [(q, qd), (qd, qdd)])
F = ca.Function("F", [q, qd, qdes], [Vdot, bound])
p = {k: np.asarray(val, dtype=float).ravel() for k, val in cx["point"].items()}
s = np.linspace(-3, 3, 121)
vals = np.array([[float(x) for x in F(p["q"], a * np.array([1.0, 0.5]), p["q_des"])] for a in s])
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.plot(s, vals[:, 0], label="Vdot (exact)")
ax.plot(s, vals[:, 1], "--", label="claimed bound")
ax.set_xlabel("a, with qd = a (1, 0.5)")
ax.set_title("the bound fails near qd = 0")
ax.legend()
fig.tight_layout()
