"""
Proving a Lyapunov step
=======================

PD control with gravity compensation, ``tau = g(q) + Kp e - Kd qd``, with the energy
``V = 1/2 qd^T M qd + 1/2 e^T Kp e``. The claim: along the closed loop,
``Vdot = -qd^T Kd qd`` exactly. The engine differentiates ``V`` itself and proves the
identity by polynomial reduction (a certificate that
:func:`workbench.claims.verify_certificate` re-checks).
"""
import casadi as ca
import matplotlib.pyplot as plt
import numpy as np
from scipy.integrate import solve_ivp

import workbench as wb
from workbench.claims import Domain, LyapunovStep, verify_certificate

robot = wb.load_robot("thesis-arm")
sym, n = robot.symbolic(), robot.nv
Kp, Kd = 30 * np.eye(n), 5 * np.eye(n)
d = Domain("q, q_des in [-pi, pi]^2, qd in [-3, 3]^2")
q, qd, qdes = d.var("q", n, -np.pi, np.pi), d.var("qd", n, -3, 3), d.var("q_des", n, -np.pi, np.pi)
e = qdes - q
tau = sym.g(q) + Kp @ e - Kd @ qd
qdd = ca.solve(sym.M(q), tau - sym.h(q, qd))
V = 0.5 * qd.T @ sym.M(q) @ qd + 0.5 * e.T @ Kp @ e
claim = LyapunovStep("pd/Vdot", "Vdot = -qd^T Kd qd", V, [(q, qd), (qd, qdd)], -qd.T @ Kd @ qd, "==", d)
verdict = claim.evaluate()
print(verdict.label)
print("certificate re-checked:", verify_certificate(claim, verdict.certificate))
assert verdict.verdict == "holds" and verdict.proven

# %%
# The same expressions along a trajectory
# ---------------------------------------
# ``V`` decreases monotonically and its rate is ``-qd^T Kd qd`` (integrated here with SciPy
# from the same CasADi expressions).
f = ca.Function("f", [q, qd, qdes], [qdd])
Vf = ca.Function("V", [q, qd, qdes], [V])
goal = np.array([0.8, -0.4])
sol = solve_ivp(lambda t, x: np.concatenate([x[2:], np.asarray(f(x[:2], x[2:], goal)).ravel()]),
                (0, 4), np.zeros(4), max_step=0.01, rtol=1e-9, atol=1e-12)
Vt = np.array([float(Vf(x[:2], x[2:], goal)) for x in sol.y.T])
rate = -np.einsum("ij,jk,ik->i", sol.y[2:].T, Kd, sol.y[2:].T)
fig, axs = plt.subplots(1, 2, figsize=(10, 3.5))
axs[0].plot(sol.t, Vt)
axs[0].set_title("V along the closed loop")
axs[1].plot(sol.t[1:-1], np.gradient(Vt, sol.t)[1:-1], label="dV/dt (finite differences)")
axs[1].plot(sol.t, rate, "--", label="-qd^T Kd qd (the claim)")
axs[1].legend()
for ax in axs:
    ax.set_xlabel("t (s)")
fig.tight_layout()
