"""Random kinematic trees: the symbolic layer equals Pinocchio on >= 100 seeded trees.

The URDFs come from :func:`random_trees.random_tree` (written to temporary files,
then ``workbench.load_robot(path)``); each tree runs the same abstract test class
as the known robots, with 20 states, plus base-parameter checks at fresh states.
"""
from __future__ import annotations

import numpy as np
import pytest
from random_trees import TREE_SEEDS, random_tree
from reference_models import ModelVsPinocchio, Reference

TREES = {s: random_tree(s) for s in TREE_SEEDS}
REFS = [
    Reference(f"tree{s}", t.urdf, nstates=20, seed=s + 100000, urdf=True, load_kw=t.load_kw)
    for s, t in TREES.items()
]


class TestRandomTrees(ModelVsPinocchio):
    REFERENCES = REFS
    BASE_STATES = 10

    def test_structure(self, loaded, ref):
        """Pinocchio merged the fixed joints; continuous joints have nq = 2; axes as drawn."""
        robot, sym, _ = loaded(ref)
        tree = TREES[ref.seed - 100000]
        model = robot.model
        assert model.njoints - 1 == len(tree.moving), f"tree seed {tree.seed}: joints {list(model.names)}"
        ncont = sum(1 for m in tree.moving if m[1] == "continuous")
        assert model.nq == len(tree.moving) + ncont and model.nv == len(tree.moving), f"tree seed {tree.seed}"
        built = {j.name: j for j in sym.kinematics.joints}  # Pinocchio orders joints depth-first
        assert sorted(built) == sorted(m[0] for m in tree.moving), f"tree seed {tree.seed}"
        for name, jtype, axis, _ in tree.moving:
            j = built[name]
            assert j.kind == jtype, f"tree seed {tree.seed}: {name} is {j.kind}, drawn {jtype}"
            np.testing.assert_allclose(j.axis, axis, atol=1e-12, err_msg=f"tree seed {tree.seed}, joint {name}")
        if "tip" in ref.load_kw:
            assert robot.tip == ref.load_kw["tip"], f"tree seed {tree.seed}"
        if "gravity" in ref.load_kw:
            np.testing.assert_array_equal(robot.gravity, ref.load_kw["gravity"], err_msg=f"tree seed {tree.seed}")
        else:
            np.testing.assert_array_equal(robot.gravity, [0, 0, -9.81], err_msg=f"tree seed {tree.seed}")


def test_generator_covers_the_cases():
    """The seeded trees contain every feature the generator promises."""
    assert len(TREES) >= 100
    moving = [m for t in TREES.values() for m in t.moving]
    kinds = {m[1] for m in moving}
    assert kinds == {"revolute", "continuous", "prismatic"}
    aligned = [m for m in moving if np.sum(np.abs(m[2]) == 1.0) == 1]
    unaligned = [m for m in moving if np.sum(np.abs(m[2]) == 1.0) == 0]
    assert len(aligned) >= 20 and len(unaligned) >= 20
    for kind in kinds:  # each kind with both axis families
        assert any(m[1] == kind for m in aligned) and any(m[1] == kind for m in unaligned), kind
    sizes = {len(t.moving) for t in TREES.values()}
    assert sizes == {1, 2, 3, 4, 5, 6}
    assert sum(t.branched for t in TREES.values()) >= 10
    assert sum(bool(t.fixed) for t in TREES.values()) >= 20
    assert sum("tip" in t.load_kw for t in TREES.values()) >= 10
    assert sum("gravity" in t.load_kw for t in TREES.values()) >= 10


def test_generator_is_seeded():
    assert random_tree(TREE_SEEDS[3]).urdf == TREES[TREE_SEEDS[3]].urdf
    assert random_tree(TREE_SEEDS[3]).urdf != random_tree(TREE_SEEDS[4]).urdf


@pytest.mark.parametrize("seed", TREE_SEEDS[:20])
def test_inertias_physical(seed):
    """Drawn inertias are physically valid: Pinocchio's body inertias are PD and satisfy the triangle inequality."""
    import tempfile
    from pathlib import Path

    import workbench as wb

    t = TREES[seed]
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "t.urdf"
        p.write_text(t.urdf)
        model = wb.load_robot(str(p), **t.load_kw).model
    for i in range(1, model.njoints):
        I = model.inertias[i]
        e = np.sort(np.linalg.eigvalsh(I.inertia))
        assert I.mass > 0 and e[0] > 0 and e[0] + e[1] >= e[2] * (1 - 1e-12), f"tree seed {seed}, body {i}: {e}"
