"""The Khan (2015) chapter-5 closed loops through the generic component pipeline stay the
loops of the pre-components code (commit 0829409, data in tests/data/khan2015_regression.npz,
written by that code):

* the right-hand side at 50 seeded (t, x) points per scenario, to 1e-12 relative;
* the trajectories at tight tolerance (CVODES abstol 1e-13, reltol 1e-12, 6 s), to 1e-9.

At the scenarios' own tolerances (reltol 1e-7) CVODES's step choices react to the last bits of
the Jacobian's rounding, which any reordering of the same operations changes; the tight-tolerance
runs show the solution itself is unchanged.
"""
from pathlib import Path

import numpy as np
import pytest

import workbench as wb
from workbench.loop import scenarios as scn
from workbench.loop.designs import design_from_scenario
from workbench.sim.simulation import resolve_scenario as _resolve

DATA = np.load(Path(__file__).parent / "data" / "khan2015_regression.npz")
NAMES = sorted({k.split("/")[0] for k in DATA.files})
TIGHT = {"horizon": 6.0, "grid_step": 0.05, "solver": {"abstol": 1e-13, "reltol": 1e-12, "max_num_steps": 5000000}}


@pytest.mark.parametrize("name", NAMES)
def test_rhs_unchanged(name):
    d = design_from_scenario(_resolve(scn.load_scenario(name), TIGHT))
    cl, p = d.closed_loop(), d.parameter_values()
    T, X, ref = DATA[f"{name}/t"], DATA[f"{name}/x"], DATA[f"{name}/xdot"]
    got = np.array([np.array(cl.rhs(T[i], X[i], p)).ravel() for i in range(len(T))])
    err = np.abs(got - ref) / (1 + np.abs(ref))
    assert err.max() <= 1e-12, f"{name}: rhs differs by {err.max():.3g} (seeded points of tests/data)"


@pytest.mark.parametrize("name", ["ch5-chgo-case4", "ch5-tvhgo-case2", "ch5-hgo-case4"])
def test_tight_trajectories_unchanged(name):
    r = wb.run_scenario(name, **TIGHT)
    assert np.allclose(r.t, DATA[f"{name}/grid"])
    for k in ("q", "qd", "qhat", "qdhat", "tau"):
        ref = DATA[f"{name}/{k}"]
        err = np.abs(r.x[k] - ref).max() / max(1.0, np.abs(ref).max())
        assert err <= 1e-9, f"{name}: {k} differs by {err:.3g} from the pre-components trajectory"
