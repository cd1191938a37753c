"""CasADi SX rigid-body dynamics built by walking a Pinocchio model.

The PyPI wheels of Pinocchio have no ``pinocchio.casadi``, so this module
re-implements, on SX, the algorithms Pinocchio runs on floats, reading the model
itself: the tree (``model.parents``), joint types and axes (``model.joints``),
joint placements (``model.jointPlacements``), spatial inertias
(``model.inertias``), the tip frame (``model.frames``) and gravity
(``model.gravity``). Pinocchio stays the one model truth; the tests prove every
expression equal to its numerics.

Algorithms (Featherstone, *Rigid Body Dynamics Algorithms*, in Pinocchio's
``[linear; angular]`` convention):

* :func:`rnea` -- recursive Newton-Euler, ``tau = M(q) a + h(q, v)`` (3.1);
* :func:`crba` -- composite rigid body, ``M(q)`` (3.3);
* :func:`aba` -- articulated body, forward dynamics ``qdd = M^{-1} (tau - h)`` in
  O(n), without a symbolic factorisation of ``M``; :func:`minv` -- ``M^{-1}(q)`` by
  the same recursion on unit torques;
* :func:`rnea_derivatives` / :func:`aba_derivatives` -- partial derivatives of
  inverse and forward dynamics, on the tangent space for continuous joints;
* :func:`frame_jacobian` -- ``J(q)`` at a frame, LOCAL_WORLD_ALIGNED (3.25);
* :func:`integrate` / :func:`tangent_map` -- the configuration manifold
  (continuous joints use ``q = (cos th, sin th)``), so that ``dM/dq_k`` in the
  Christoffel form (3.11) is a derivative along the tangent direction ``k``.

The code lives in :mod:`.kinematics` (joints, placements, forward kinematics, manifold),
:mod:`.rnea` (RNEA, CRBA, Jacobian), :mod:`.articulated` (ABA, ``M^{-1}``) and
:mod:`.derivatives`; this module gathers their names (its import path is the one of earlier
releases and of the model's own code).
"""
from __future__ import annotations

from .articulated import ArticulatedBodies, aba, aba_solve, minv
from .derivatives import aba_derivatives, rnea_derivatives, rnea_derivatives_ad, rnea_derivatives_analytic
from .kinematics import Joint, Kinematics, forward_kinematics, integrate, joint_placement, joints_of, kinematics_of, tangent_map
from .rnea import crba, frame_jacobian, rnea, tip_position
from .spatial import SE3

__all__ = [
    "Joint",
    "Kinematics",
    "joints_of",
    "kinematics_of",
    "joint_placement",
    "forward_kinematics",
    "rnea",
    "crba",
    "aba",
    "minv",
    "aba_solve",
    "rnea_derivatives",
    "aba_derivatives",
    "frame_jacobian",
    "integrate",
    "tangent_map",
    "ArticulatedBodies",
    "rnea_derivatives_ad",
    "rnea_derivatives_analytic",
    "tip_position",
    "SE3",
]
