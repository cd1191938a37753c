"""Every Function of the symbolic layer of every known robot equals Pinocchio's numerics.

Per robot: 200 seeded random states (q on the manifold); M, h, g, C, Mdot, J,
tau, Y and Ysl against Pinocchio to a relative error of 1e-10, Mdot also against
central differences of ``crba`` on the manifold (1e-6).
"""
from __future__ import annotations

import numpy as np
import pinocchio as pin
from reference_models import KNOWN, ModelVsPinocchio

import workbench as wb


class TestKnownRobots(ModelVsPinocchio):
    REFERENCES = KNOWN


def test_registry_covers_known_robots():
    assert sorted(r.source for r in KNOWN) == wb.known_robots()
    assert len({r.seed for r in KNOWN}) == len(KNOWN), "states of two robots share a seed"
    assert all(r.nstates >= 200 for r in KNOWN)


def test_oracle_detects_a_perturbation(loaded):
    """The comparison is not vacuous: a 1e-8 change of one mass is caught."""
    from reference_models import _reference_values, _symbolic_values, rel_errors

    ref = next(r for r in KNOWN if r.name == "ur5")
    robot, sym, S = loaded(ref)
    model = robot.model.copy()
    inert = model.inertias[3]
    model.inertias[3] = pin.Inertia(inert.mass * (1 + 1e-8), inert.lever, inert.inertia)
    other = wb.Robot(robot.name, robot.urdf, model, robot.tip_id)
    got = _symbolic_values(sym, "tau", S)
    want = _reference_values(other, other.symbolic(), "tau", S)
    assert np.max(rel_errors(got, want)) > 1e-10, f"perturbed model not detected (seed {S.seed})"
