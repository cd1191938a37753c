"""Offline 3D playback of simulation runs (issue 33).

Modules::

    animation.py   animate() / res.animate(): the runs' poses by Pinocchio, the Animation page
    scene.py       the robot's bodies from its URDF: meshes, shapes, rods and spheres
    player.py      the page: MeshCat's viewer embedded, the player (play/pause, scrubber, speed)

The viewer is MeshCat (meshcat-python ships its built ``main.min.js``; Pinocchio's and Drake's
3D viewer): it reads STL, Collada and OBJ meshes, and the whole page is one file with no network.
"""
from .animation import Animation, animate
from .scene import AnimationWarning

__all__ = ["Animation", "animate", "AnimationWarning"]
