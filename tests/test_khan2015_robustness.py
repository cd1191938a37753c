"""The khan2015 study's section "Robustness over an identified set" (derivations/khan2015/sections/robustness.py),
without its closed-loop run: the thesis arm identified from a seeded MuJoCo truth, the model-error
constants over its region, the spectral bound proven over the ellipsoid (about 15 s)."""
from __future__ import annotations

import casadi as ca
import numpy as np

from derivations.khan2015.sections import robustness as rb


def test_bounds_over_the_identified_region():
    r = rb.robustness_numbers(seed=rb.SEED, simulate=False)
    assert r["base_parameters"] >= 6, r
    for k, v in r["bounds"].items():
        assert np.isfinite(v["value"]) and v["value"] > 0, (rb.SEED, k, v)
    # the thesis's own Theta explains the masses' +20 %: far less mismatch left than with Theta = 0
    assert r["bounds"]["a3 (Theta = thesis)"]["value"] < 0.25 * r["bounds"]["a3"]["value"], (rb.SEED, r["bounds"])
    assert all(c["verdict"] == "holds (proven: region-support)" for c in r["claims"]), (rb.SEED, r["claims"])


def test_the_largest_mismatch_is_attained_by_a_robot_of_the_region():
    robot, truth, ident, region = rb.identified_region(rb.SEED)
    q, qd, beta, X = rb.mismatch(region, robot)
    lo, hi = np.full(2, rb.BOX["q"][0]), np.full(2, rb.BOX["q"][1])
    value, y, W, b = rb.sup_norm(X["MD"], q, beta, region, lo, hi, rb.SEED, samples=100, refine=2)
    assert region.contains(b), (rb.SEED, region.mahalanobis2(b))
    MD = np.asarray(ca.Function("MD", [q, beta], [X["MD"]])(y, b))
    # <W, MD> at the returned robot is the value reported, and the Frobenius norm is at least that
    assert abs(float(W @ MD.ravel(order="F")) - value) <= 1e-9 * max(1.0, value), (rb.SEED, value)
    assert np.linalg.norm(MD) >= value - 1e-9, (rb.SEED, value, np.linalg.norm(MD))
