"""Seeded generator of random kinematic trees as URDF text.

:func:`random_tree` draws, from one seed:

* 1-6 moving joints, each attached to the last link (a chain) or, with
  probability 0.35, to a random earlier link (a branch);
* joint types revolute (with limits), continuous (``nq = 2`` in Pinocchio:
  ``cos, sin``) and prismatic, with axis-aligned (``+-x, +-y, +-z``) or random
  unit axes;
* fixed joints (merged by Pinocchio into their parent body, leaving a frame),
  as leaves or between moving joints;
* random joint placements (``xyz`` and ``rpy``);
* physically valid inertias: positive mass, principal moments
  ``I_x = s_y + s_z`` (cyclic) from positive second moments ``s`` (so the triangle
  inequalities hold), rotated by a random rotation, with a random COM offset and
  inertial ``rpy``;
* sometimes an explicit tip frame and a random gravity vector.

Floats are written with ``repr``, so the parsed model has exactly the drawn values.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Tree", "random_tree", "TREE_SEEDS"]

#: Seeds of the trees in ``test_random_trees.py`` (>= 100 trees).
TREE_SEEDS = list(range(9000, 9120))

_ALIGNED = [np.array(a, dtype=float) for a in ((1, 0, 0), (0, 1, 0), (0, 0, 1), (-1, 0, 0), (0, -1, 0), (0, 0, -1))]


@dataclass
class Tree:
    """A generated tree: URDF text and what was drawn."""

    seed: int
    urdf: str
    moving: list  # (name, type, axis, parent link) of the moving joints
    fixed: list  # names of the fixed joints
    parents: dict  # link -> parent link
    load_kw: dict = field(default_factory=dict)

    @property
    def branched(self):
        """Whether some link has two or more moving children."""
        count = {}
        for name, _, _, parent in self.moving:
            count[parent] = count.get(parent, 0) + 1
        return any(c > 1 for c in count.values())


def _f(x):
    return " ".join(repr(float(v)) for v in np.atleast_1d(x))


def _rotation(rng):
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q @ np.diag(np.sign(np.diag(R)))
    if np.linalg.det(Q) < 0:
        Q[:, 0] = -Q[:, 0]
    return Q


def _inertial(rng):
    m = rng.uniform(0.1, 5.0)
    s = rng.uniform(0.002, 0.05, 3)  # second moments of the mass distribution / m
    principal = m * np.array([s[1] + s[2], s[0] + s[2], s[0] + s[1]])
    R = _rotation(rng)
    I = R @ np.diag(principal) @ R.T
    com = rng.uniform(-0.3, 0.3, 3)
    rpy = rng.uniform(-np.pi, np.pi, 3)
    return (
        "    <inertial>\n"
        f'      <origin xyz="{_f(com)}" rpy="{_f(rpy)}"/>\n'
        f'      <mass value="{_f(m)}"/>\n'
        f'      <inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" '
        f'iyy="{_f(I[1, 1])}" iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>\n'
        "    </inertial>\n"
    )


def _axis(rng):
    if rng.random() < 0.5:
        return _ALIGNED[rng.integers(len(_ALIGNED))]
    a = rng.normal(size=3)
    return a / np.linalg.norm(a)


def random_tree(seed):
    """The :class:`Tree` of ``seed``."""
    rng = np.random.default_rng(seed)
    nmoving = int(rng.integers(1, 7))
    nfixed = int(rng.integers(0, 3))
    kinds = ["moving"] * nmoving + ["fixed"] * nfixed
    rng.shuffle(kinds)
    links = ["base_link"]
    parts = []
    if rng.random() < 0.3:
        parts.append(f'  <link name="base_link">\n{_inertial(rng)}  </link>\n')
    else:
        parts.append('  <link name="base_link"/>\n')
    moving, fixed, parents = [], [], {}
    for i, kind in enumerate(kinds):
        parent = links[-1] if (rng.random() > 0.35 or len(links) == 1) else links[rng.integers(len(links))]
        child = f"link{i + 1}"
        jname = f"joint{i + 1}"
        xyz = rng.uniform(-0.5, 0.5, 3)
        rpy = rng.uniform(-np.pi, np.pi, 3) if rng.random() < 0.7 else np.zeros(3)
        if kind == "moving":
            jtype = ["revolute", "continuous", "prismatic"][rng.integers(3)]
            axis = _axis(rng)
            body = (
                f'    <origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>\n'
                f'    <axis xyz="{_f(axis)}"/>\n'
            )
            if jtype != "continuous":
                body += '    <limit lower="-4.0" upper="4.0" effort="100" velocity="10"/>\n'
            moving.append((jname, jtype, axis, parent))
        else:
            jtype = "fixed"
            body = f'    <origin xyz="{_f(xyz)}" rpy="{_f(rpy)}"/>\n'
            fixed.append(jname)
        parts.append(
            f'  <joint name="{jname}" type="{jtype}">\n'
            f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n{body}  </joint>\n'
        )
        # every moving body carries mass; a fixed child is sometimes massless (a pure frame)
        if kind == "moving" or rng.random() < 0.6:
            parts.append(f'  <link name="{child}">\n{_inertial(rng)}  </link>\n')
        else:
            parts.append(f'  <link name="{child}"/>\n')
        parents[child] = parent
        links.append(child)
    load_kw = {}
    if rng.random() < 0.3:
        load_kw["tip"] = links[1 + rng.integers(len(links) - 1)]
    if rng.random() < 0.3:
        load_kw["gravity"] = rng.uniform(-10, 10, 3)
    urdf = f'<?xml version="1.0"?>\n<robot name="tree_{seed}">\n' + "".join(parts) + "</robot>\n"
    return Tree(seed, urdf, moving, fixed, parents, load_kw)
