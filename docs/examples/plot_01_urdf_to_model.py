"""
URDF to symbolic M, h and C
===========================

Load the two-joint arm of Khan (2015) from its URDF, build the named CasADi Functions of its
dynamics, print the closed form of the joint-space inertia ``M(q)`` in the point-mass
parameterization, and check the numbers against Pinocchio's own algorithms.
"""
import matplotlib.pyplot as plt
import numpy as np
import pinocchio as pin

import workbench as wb
from workbench.model.closed_form import latex_of, simplify_matrix, to_sympy

robot = wb.load_robot("thesis-arm")  # urdf/thesis_arm.urdf, gravity 9.8 along -z
sym = robot.symbolic()               # the URDF's values
print(robot)
print({name: int(f.n_instructions()) for name, f in sym.functions.items()})

# %%
# The closed form
# ---------------
# ``robot.symbolic("point-masses")`` keeps the masses and lengths symbolic:
# ``M(q, m1, m2, l1, l2, g)``. Replaying its SX graph on SymPy symbols and simplifying gives
# the textbook formula :math:`M_{11} = m_1 l_1^2 + m_2 (l_1^2 + l_2^2 + 2 l_1 l_2 \cos q_2)`.
symp = robot.symbolic("point-masses")
M = simplify_matrix(to_sympy(symp.M))
print(latex_of("M", M))
print("M11 =", M[0, 0])

# %%
# Against Pinocchio
# -----------------
# ``M``, ``h = C(q, v) v + g(q)`` and the Christoffel-form ``C`` evaluated by CasADi agree
# with Pinocchio's CRBA and RNEA at random states (seeded).
rng = np.random.default_rng(0)
data = robot.model.createData()
err = []
for _ in range(20):
    q, v = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-2, 2, 2)
    Mp = pin.crba(robot.model, data, q)
    Mp = np.triu(Mp) + np.triu(Mp, 1).T
    hp = pin.rnea(robot.model, data, q, v, np.zeros(2))
    Cv = np.asarray(sym.C(q, v)) @ v + np.asarray(sym.g(q)).ravel()
    err.append(max(np.abs(np.asarray(sym.M(q)) - Mp).max(), np.abs(np.asarray(sym.h(q, v)).ravel() - hp).max(),
                   np.abs(Cv - hp).max()))
print(f"largest difference to Pinocchio over 20 states: {max(err):.2e}")
assert max(err) < 1e-10

# %%
# ``M`` over the elbow angle
# --------------------------
# Only ``q2`` enters ``M``; the diagonal entry ``M11`` is largest with the arm stretched.
q2 = np.linspace(-np.pi, np.pi, 181)
Ms = np.array([np.asarray(sym.M([0.0, a])) for a in q2])
fig, ax = plt.subplots(figsize=(6, 3.5))
for (i, j), style in zip([(0, 0), (0, 1), (1, 1)], ["-", "--", ":"]):
    ax.plot(q2, Ms[:, i, j], style, label=f"M{i + 1}{j + 1}")
ax.set_xlabel("q2 (rad)")
ax.set_ylabel("kg m²")
ax.set_title("thesis arm: joint-space inertia")
ax.legend()
fig.tight_layout()
