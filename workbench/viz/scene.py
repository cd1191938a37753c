"""The bodies of a robot drawn in an animation: the URDF's meshes (visual first, collision as
fallback), its boxes, cylinders and spheres, and rods and spheres for links that have no geometry.

Each body is a :class:`Shape` fixed to one joint of the Pinocchio model (``joint``) at a constant
placement in that joint's frame, so its pose at a configuration ``q`` is
``data.oMi[joint] * placement`` after ``pinocchio.forwardKinematics`` -- the pose the page shows.

The URDF is read here (``<visual>`` / ``<collision>`` with ``<origin>`` and ``<geometry>``), not through
``pinocchio.buildGeomFromUrdf``: that would load every mesh through assimp, and a missing mesh would
fail the whole robot. A mesh named ``package://PKG/path`` is looked for under the URDF's folder and its
parents and under example-robot-data's ``share`` folder (its cmeel prefix); ``file://`` and relative
names are relative to the URDF. A mesh that is not found, or of a format the viewer cannot read (it
reads STL, Collada ``.dae`` and Wavefront ``.obj``), is drawn as a box, with one warning line
(:class:`AnimationWarning`).

A link with no geometry at all -- the point-mass arms of the study -- is drawn as a rod from its joint
to each child joint (or to the tip frame) and a sphere at its centre of mass, the radius growing with
the cube root of the mass.
"""
from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

__all__ = ["AnimationWarning", "Shape", "robot_shapes", "MESH_FORMATS", "MISSING_BOX"]

#: Mesh file suffixes the viewer reads, and the loader each goes to.
MESH_FORMATS = {".stl": "stl", ".dae": "dae", ".obj": "obj"}
#: Edge (m) of the box drawn for a link whose mesh is missing.
MISSING_BOX = 0.05


class AnimationWarning(UserWarning):
    """A body drawn otherwise than the URDF asks (a missing mesh drawn as a box), or a run animated
    only up to its divergence."""


@dataclass
class Shape:
    """One body of the scene, fixed to a joint.

    Attributes
    ----------
    name : str
        Unique within the robot (``link/visual0``, ``link/rod1``, ...): the node's name on the page.
    joint : int
        Index of the Pinocchio joint the body moves with (0: the world).
    placement : numpy.ndarray
        4 x 4 homogeneous placement in that joint's frame.
    kind : {"mesh", "box", "cylinder", "sphere"}
    size : tuple of float
        Box edges (x, y, z); cylinder (radius, length) along its z axis; sphere (radius,).
    mesh : str or None
        Key of the mesh in the mesh table (its resolved path) for ``kind == "mesh"``.
    scale : tuple of float
        The URDF's mesh scale.
    """

    name: str
    joint: int
    placement: np.ndarray
    kind: str
    size: tuple = ()
    mesh: str = None
    scale: tuple = (1.0, 1.0, 1.0)
    link: str = ""
    note: str = field(default="", repr=False)


def _floats(text, n, default):
    if text is None:
        return np.array(default, dtype=float)
    v = np.array([float(x) for x in text.split()], dtype=float)
    return v if v.size == n else np.array(default, dtype=float)


def _origin(el):
    """The 4 x 4 transform of a URDF ``<origin xyz rpy>`` (identity if absent)."""
    import pinocchio as pin

    o = el.find("origin") if el is not None else None
    xyz = _floats(o.get("xyz") if o is not None else None, 3, [0, 0, 0])
    rpy = _floats(o.get("rpy") if o is not None else None, 3, [0, 0, 0])
    T = np.eye(4)
    T[:3, :3] = pin.rpy.rpyToMatrix(*rpy)
    T[:3, 3] = xyz
    return T


def _package_roots(urdf):
    """Folders a ``package://`` name may be under: the URDF's folder and its parents, example-robot-data's."""
    roots = list(Path(urdf).resolve().parents)
    try:
        from ..model.robots import example_robot_data_dir

        erd = example_robot_data_dir()  # .../share/example-robot-data/robots
        roots += [erd.parent.parent, erd.parent, erd]
    except Exception:  # noqa: BLE001 - without example-robot-data only the URDF's folders are searched
        pass
    return roots


def resolve_mesh(name, urdf):
    """The file of a URDF mesh name, or None when it is not found."""
    urdf = Path(urdf)
    if name.startswith("package://"):
        rest = name[len("package://"):]
        for root in _package_roots(urdf):
            cand = root / rest
            if cand.is_file():
                return cand.resolve()
            tail = Path(*Path(rest).parts[1:]) if len(Path(rest).parts) > 1 else None  # package folder renamed
            if tail is not None and (root / tail).is_file():
                return (root / tail).resolve()
        return None
    if name.startswith("file://"):
        name = name[len("file://"):]
    p = Path(name)
    p = p if p.is_absolute() else urdf.parent / p
    return p.resolve() if p.is_file() else None


def _link_frames(model):
    """``{link name: (parent joint, 4 x 4 placement in it)}`` from the model's body frames."""
    import pinocchio as pin

    out = {}
    for f in model.frames:
        if f.type == pin.FrameType.BODY and f.name not in out:
            out[f.name] = (int(f.parentJoint), f.placement.homogeneous.copy())
    return out


def _geometry(el, urdf, where, meshes, problems):
    """``(kind, size, mesh key, scale)`` of a URDF ``<geometry>``; a missing mesh as a box."""
    g = el.find("geometry")
    if g is None or len(g) == 0:
        return None
    child = g[0]
    if child.tag == "box":
        return "box", tuple(_floats(child.get("size"), 3, [MISSING_BOX] * 3)), None, (1.0, 1.0, 1.0)
    if child.tag == "cylinder":
        return "cylinder", (float(child.get("radius", 0.02)), float(child.get("length", 0.1))), None, (1.0, 1.0, 1.0)
    if child.tag == "sphere":
        return "sphere", (float(child.get("radius", 0.02)),), None, (1.0, 1.0, 1.0)
    if child.tag == "capsule":  # drawn as its cylinder
        return "cylinder", (float(child.get("radius", 0.02)), float(child.get("length", 0.1))), None, (1.0, 1.0, 1.0)
    if child.tag == "mesh":
        name = child.get("filename", "")
        scale = tuple(_floats(child.get("scale"), 3, [1, 1, 1]))
        path = resolve_mesh(name, urdf)
        fmt = MESH_FORMATS.get(Path(name).suffix.lower())
        if path is None or fmt is None:
            why = "not found" if path is None else f"format {Path(name).suffix or '?'} not drawn (STL, DAE, OBJ are)"
            problems.append(f"{where}: mesh {name} {why}; drawn as a {MISSING_BOX:g} m box")
            return "box", (MISSING_BOX,) * 3, None, (1.0, 1.0, 1.0)
        key = str(path)
        if key not in meshes:
            meshes[key] = {"format": fmt, "path": path}
        return "mesh", (), key, scale
    problems.append(f"{where}: geometry <{child.tag}> not drawn; drawn as a {MISSING_BOX:g} m box")
    return "box", (MISSING_BOX,) * 3, None, (1.0, 1.0, 1.0)


def _skeleton(model, tip_id, shapes_of):
    """Rods and spheres for the joints whose links have no geometry (``shapes_of[joint]`` empty)."""
    out = []
    masses = [float(model.inertias[j].mass) for j in range(1, model.njoints)]
    mref = max([m for m in masses if m > 0], default=1.0)
    reach = max([np.linalg.norm(model.jointPlacements[j].translation) for j in range(1, model.njoints)] + [0.1])
    rod_r = 0.04 * reach
    for j in range(1, model.njoints):
        if shapes_of.get(j):
            continue
        ends = [model.jointPlacements[c].translation.copy() for c in range(j + 1, model.njoints) if model.parents[c] == j]
        if model.frames[tip_id].parentJoint == j:
            ends.append(model.frames[tip_id].placement.translation.copy())
        inert = model.inertias[j]
        if not ends and inert.mass > 0 and np.linalg.norm(inert.lever) > 1e-9:
            ends.append(inert.lever.copy())
        name = model.names[j]
        for k, p in enumerate(ends):
            L = float(np.linalg.norm(p))
            if L < 1e-9:
                continue
            T = np.eye(4)
            T[:3, :3] = _z_to(p / L)
            T[:3, 3] = p / 2
            out.append(Shape(f"{name}/rod{k}", j, T, "cylinder", (rod_r, L), link=name))
        if inert.mass > 0:
            T = np.eye(4)
            T[:3, 3] = inert.lever
            r = 2.2 * rod_r * (inert.mass / mref) ** (1 / 3)
            out.append(Shape(f"{name}/mass", j, T, "sphere", (max(r, 1.2 * rod_r),), link=name))
        out.append(Shape(f"{name}/joint", j, np.eye(4), "sphere", (1.3 * rod_r,), link=name))
    return out


def _z_to(d):
    """A rotation taking the z axis to the unit vector ``d``."""
    z = np.array([0.0, 0.0, 1.0])
    v = np.cross(z, d)
    c = float(np.dot(z, d))
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


def robot_shapes(robot, geometry="visual", *, warn=True):
    """The bodies of ``robot`` (a :class:`workbench.Robot`) and the mesh files they use.

    Parameters
    ----------
    robot : workbench.Robot
    geometry : {"visual", "collision", "skeleton"}
        Which URDF elements a link is drawn from first; the other one is its fallback, and a link
        with neither gets rods and spheres. ``"skeleton"``: rods and spheres for every link.
    warn : bool
        Emit each problem (a missing mesh) as an :class:`AnimationWarning`.

    Returns
    -------
    shapes : list of Shape
    meshes : dict
        ``{key: {"format": "stl" | "dae" | "obj", "path": Path}}``, each file once however many
        bodies use it.
    problems : list of str
        One line per body drawn otherwise than its URDF asks.
    """
    from ..errors import WorkbenchError

    if geometry not in ("visual", "collision", "skeleton"):
        raise WorkbenchError(f"geometry must be 'visual', 'collision' or 'skeleton', got {geometry!r}")
    model, urdf = robot.model, Path(str(robot.urdf))
    frames = _link_frames(model)
    shapes, meshes, problems, shapes_of = [], {}, [], {}
    if geometry != "skeleton":
        try:
            root = ET.parse(urdf).getroot()
        except (OSError, ET.ParseError) as exc:
            raise WorkbenchError(f"cannot read the URDF {urdf} for its geometry: {exc}") from None
        order = (geometry, "collision" if geometry == "visual" else "visual")
        for link in root.findall("link"):
            name = link.get("name")
            if name not in frames:
                continue
            joint, Tl = frames[name]
            for tag in order:
                els = link.findall(tag)
                found = []
                for k, el in enumerate(els):
                    g = _geometry(el, urdf, f"link {name} {tag} {k}", meshes, problems)
                    if g is not None:
                        kind, size, key, scale = g
                        found.append(Shape(f"{name}/{tag}{k}", joint, Tl @ _origin(el), kind, size, key, scale, link=name))
                if found:
                    shapes += found
                    shapes_of.setdefault(joint, []).extend(found)
                    break
        meshes = {k: v for k, v in meshes.items() if any(s.mesh == k for s in shapes)}
    shapes += _skeleton(model, robot.tip_id, {} if geometry == "skeleton" else shapes_of)
    if warn:
        for p in problems:
            warnings.warn(p, AnimationWarning, stacklevel=3)
    return shapes, meshes, problems
