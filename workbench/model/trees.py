"""Robots of the same kinematic tree: the check behind a true plant that is another robot.

``wb.simulate(design, plant_robot=R)`` runs the design's controller against ``R``; ``R`` must have
the design robot's joints (names, types, parents, in order) and its tip frame, its own inertias,
placements and drive terms (:mod:`workbench.model.drive`) may differ.
"""
from __future__ import annotations

from ..errors import WorkbenchError

__all__ = ["same_tree", "plant_robot_of"]


def same_tree(robot, other, what="plant robot"):
    """Raise a one-line :class:`~workbench.errors.WorkbenchError` unless ``other`` has ``robot``'s joints
    (names, types and order) and its tip frame."""
    a = [(j.name, j.kind, j.parent) for j in robot.symbolic().kinematics.joints]
    b = [(j.name, j.kind, j.parent) for j in other.symbolic().kinematics.joints]
    if a != b:
        diff = next((f"joint {k + 1}: {x[0]} ({x[1]}, parent {x[2]}) vs {y[0]} ({y[1]}, parent {y[2]})" for k, (x, y) in enumerate(zip(a, b)) if x != y),
                    f"{len(a)} joints vs {len(b)}")
        raise WorkbenchError(f"{what} '{other.name}' is not the kinematic tree of robot '{robot.name}' ({diff})")
    if not other.model.existFrame(robot.tip):
        raise WorkbenchError(f"{what} '{other.name}' has no frame '{robot.tip}' (the tip of robot '{robot.name}')")


def plant_robot_of(robot, plant_robot, what="plant robot"):
    """The true plant's :class:`~workbench.Robot`: ``robot`` itself (``plant_robot=None``), or
    ``plant_robot`` (a Robot, name or URDF path; its tip set to ``robot``'s), checked by :func:`same_tree`."""
    from .robots import Robot, load_robot

    if plant_robot is None or plant_robot is robot:
        return robot
    if not isinstance(plant_robot, Robot):
        plant_robot = load_robot(plant_robot, gravity=robot.gravity)  # the same world
    same_tree(robot, plant_robot, what)
    if plant_robot.tip != robot.tip:
        plant_robot = Robot(plant_robot.name, plant_robot.urdf, plant_robot.model, plant_robot.model.getFrameId(robot.tip),
                            plant_robot.note, parameterization=plant_robot.parameterization, drive=plant_robot.drive)
    return plant_robot

