r"""The physically consistent fit, and the identified URDF.

**The fit** (Wensing, Kim & Slotine 2018; Sousa & Cortesão 2014). Least squares finds base
parameters only, and nothing makes them belong to a real body: the mass matrix they imply can
fail to be positive definite. Over the standard parameters ``x`` (ten per link, then the drive
terms; :mod:`workbench.ident.columns`) this solves, with cvxpy and Clarabel,

.. math::

    \min_x\ (G x - \hat\beta)^T \Sigma^{-1} (G x - \hat\beta)
            + \lambda \sum_j \Big(\frac{x_j - x_{0,j}}{s_j}\Big)^2
    \quad\text{s.t.}\quad J_k(x) \succeq 0,\quad I_{a,k}, F_{v,k}, F_{c,k} \ge 0,

where :math:`\hat\beta, \Sigma` are the WLS estimate and its covariance
(:mod:`workbench.ident.estimate`), ``G`` the base grouping, and

.. math::

    J_k = \begin{bmatrix} \tfrac12 \operatorname{tr}(I_k)\,\mathbb 1 - I_k & h_k \\ h_k^T & m_k \end{bmatrix}

the pseudo-inertia of link ``k`` (``I_k`` about the joint origin, ``h_k = m_k c_k``): positive
semidefinite exactly when some non-negative mass density has these moments. The second term
(weight ``prior``, :data:`PRIOR`) pulls the directions the data cannot see towards the CAD values
``x_0`` (the URDF's; drive terms 0), each scaled by ``s_j`` (its CAD magnitude, at least
:data:`SCALE_FLOOR` of its kind); with ``prior=0`` they are left to the solver.

**The URDF** (:func:`identified_urdf`): the robot's URDF with the ``<inertial>`` of every joint's
child link replaced by the fit (centre of mass ``h/m``, inertia about it, ``rpy = 0``; links fixed
to it, which Pinocchio merges into the same body, get mass 0), and ``<dynamics damping friction>``
set to ``Fv`` and ``Fc``. URDF has no armature field: the armature is in ``identification.json``.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np

from ..errors import WorkbenchError

__all__ = ["PRIOR", "SCALE_FLOOR", "parameter_scales", "pseudo_inertia", "consistent_fit", "identified_urdf", "is_consistent",
           "set_inertial"]

#: Default weight of the pull towards the CAD values.
PRIOR = 1e-2
#: Smallest scale ``s_j`` per kind of parameter (kg, kg m, kg m^2, drive terms in SI).
SCALE_FLOOR = {"m": 0.1, "h": 0.01, "I": 1e-3, "Ia": 1e-3, "Fv": 0.1, "Fc": 0.1, "Fo": 0.1}


def _blocks():
    """Constant 4x4 matrices ``E_j`` with ``J = sum_j pi_j E_j`` over one link's ten parameters."""
    E = np.zeros((10, 4, 4))
    E[0, 3, 3] = 1.0
    for a in range(3):
        E[1 + a, a, 3] = E[1 + a, 3, a] = 1.0
    idx = {4: (0, 0), 5: (0, 1), 6: (1, 1), 7: (0, 2), 8: (1, 2), 9: (2, 2)}
    for j, (r, c) in idx.items():
        Ij = np.zeros((3, 3))
        Ij[r, c] = Ij[c, r] = 1.0
        E[j, :3, :3] = 0.5 * np.trace(Ij) * np.eye(3) - Ij
    return E


def pseudo_inertia(pi10):
    """The 4x4 pseudo-inertia of one link's ten parameters (module docstring)."""
    return np.tensordot(np.asarray(pi10, float), _blocks(), axes=1)


def is_consistent(x, nv, tol=1e-9):
    """Whether every link's pseudo-inertia is positive semidefinite (to ``tol`` relative)."""
    for k in range(nv):
        J = pseudo_inertia(x[10 * k:10 * k + 10])
        w = np.linalg.eigvalsh(J)
        if w[0] < -tol * max(1.0, abs(w[-1])):
            return False
    return True


def parameter_scales(cols, x0):
    """The scale ``s_j`` of every standard parameter: its magnitude in ``x0``, at least :data:`SCALE_FLOOR`."""
    s = np.empty(cols.n)
    for j, name in enumerate(cols.names):
        kind = name.split("_")[0]
        key = {"m": "m", "mx": "h", "my": "h", "mz": "h"}.get(kind, "I" if kind.startswith("I") and kind != "Ia" else kind)
        s[j] = max(abs(x0[j]), SCALE_FLOOR[key])
    return s


def consistent_fit(cols, base, beta, cov, *, prior=PRIOR):
    """Solve the consistent fit (module docstring); returns ``(x, info)``."""
    import cvxpy as cp

    nv = cols.robot.nv
    x0 = cols.nominal()
    s = parameter_scales(cols, x0)
    w, V = np.linalg.eigh(0.5 * (cov + cov.T))
    w = np.maximum(w, w.max() * 1e-14)
    R = (V / np.sqrt(w)).T  # R^T R = cov^-1
    x = cp.Variable(cols.n)
    E = _blocks()
    cons = []
    for k in range(nv):
        J = sum(x[10 * k + j] * E[j] for j in range(10))
        cons.append(0.5 * (J + J.T) >> 0)
    for j, name in enumerate(cols.names):
        if name.split("_")[0] in ("Ia", "Fv", "Fc"):
            cons.append(x[j] >= 0)
    fit = cp.sum_squares(R @ (base.grouping @ x - beta))
    pull = cp.sum_squares(cp.multiply(1.0 / s, x - x0))
    prob = cp.Problem(cp.Minimize(fit + prior * pull), cons)
    try:
        prob.solve(solver=cp.CLARABEL)
    except cp.error.SolverError as exc:
        raise WorkbenchError(f"identification: the consistent fit failed ({exc})") from None
    if prob.status not in ("optimal", "optimal_inaccurate") or x.value is None:
        raise WorkbenchError(f"identification: the consistent fit is {prob.status}")
    xv = np.asarray(x.value, float)
    d = base.grouping @ xv - beta
    info = {"solver": "cvxpy + Clarabel", "status": prob.status, "prior": prior,
            "mahalanobis2": float(d @ np.linalg.solve(cov, d)), "base_parameters": int(len(beta)),
            "min_pseudo_inertia_eigenvalue": [float(np.linalg.eigvalsh(pseudo_inertia(xv[10 * k:10 * k + 10]))[0])
                                              for k in range(nv)]}
    return xv, info


def _fixed_descendants(root, link, moving):
    out, stack = [], [link]
    while stack:
        cur = stack.pop()
        for j in root.findall("joint"):
            p, c = j.find("parent"), j.find("child")
            if p is not None and c is not None and p.get("link") == cur and j.get("name") not in moving:
                out.append(c.get("link"))
                stack.append(c.get("link"))
    return out


def set_inertial(link, m, c, Ic):
    """Replace the ``<inertial>`` of a URDF ``<link>`` element: mass ``m``, centre ``c``, inertia ``Ic`` about it."""
    for e in link.findall("inertial"):
        link.remove(e)
    ine = ET.SubElement(link, "inertial")
    ET.SubElement(ine, "origin", {"xyz": " ".join(f"{v:.15g}" for v in c), "rpy": "0 0 0"})
    ET.SubElement(ine, "mass", {"value": f"{m:.15g}"})
    ET.SubElement(ine, "inertia", {"ixx": f"{Ic[0, 0]:.15g}", "ixy": f"{Ic[0, 1]:.15g}", "ixz": f"{Ic[0, 2]:.15g}",
                                   "iyy": f"{Ic[1, 1]:.15g}", "iyz": f"{Ic[1, 2]:.15g}", "izz": f"{Ic[2, 2]:.15g}"})


def identified_urdf(robot, x, terms):
    """The URDF text with the standard parameters ``x`` (module docstring)."""
    try:
        root = ET.parse(robot.urdf).getroot()
    except (OSError, ET.ParseError) as exc:
        raise WorkbenchError(f"cannot read the URDF of robot '{robot.name}': {exc}") from None
    names = robot.joint_names
    moving = set(names)
    links = {ln.get("name"): ln for ln in root.findall("link")}
    joints = {j.get("name"): j for j in root.findall("joint")}
    nv = robot.nv
    for k, jn in enumerate(names):
        j = joints.get(jn)
        if j is None:
            raise WorkbenchError(f"joint '{jn}' is not in the URDF of robot '{robot.name}'")
        child = j.find("child").get("link")
        p = x[10 * k:10 * k + 10]
        m = float(p[0])
        c = p[1:4] / m if m > 0 else np.zeros(3)
        I = np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])
        Ic = I - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
        set_inertial(links[child], m, c, Ic)
        for d in _fixed_descendants(root, child, moving):
            set_inertial(links[d], 0.0, np.zeros(3), np.zeros((3, 3)))
        for e in j.findall("dynamics"):
            j.remove(e)
        dyn = {}
        for t, attr in (("Fv", "damping"), ("Fc", "friction")):
            if t in terms:
                dyn[attr] = f"{max(float(x[10 * nv + terms.index(t) * nv + k]), 0.0):.12g}"
        if dyn:
            ET.SubElement(j, "dynamics", dyn)
    ET.indent(root)
    return '<?xml version="1.0"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
