"""The robot model: URDF -> Pinocchio model -> CasADi SX dynamics, checked against Pinocchio.

:mod:`.robots` (``load_robot``, the registry), :mod:`.spatial`, :mod:`.dynamics` (RNEA,
CRBA, ABA, Minv and their derivatives walked on SX from the Pinocchio model),
:mod:`.symbolic` (the named Functions of a robot, ``robot.symbolic()``), :mod:`.regressor`,
:mod:`.properties`, :mod:`.closed_form`, :mod:`.point_masses`, :mod:`.generic` (every numeric
constant a symbol, ``robot.symbolic("constants")``), :mod:`.bound` (a parameterized model with
its parameters bound, for a component's law), :mod:`.drive` (armature and friction per joint),
:mod:`.trees` (robots of the same kinematic tree).
"""
__all__ = ["robots", "spatial", "dynamics", "symbolic", "regressor", "properties", "closed_form", "point_masses", "generic", "bound", "drive", "trees"]
