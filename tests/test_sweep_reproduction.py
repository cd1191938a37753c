"""The thesis reproduction search: its verdicts come from the runs (re-simulated here through
run_scenario with the draw's values), the same draw is used in every case, and its output files."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from workbench.files import load_module
from workbench.simulation import run_scenario
from workbench.scenarios import SCENARIO_DIR


@pytest.fixture(scope="module")
def repro():
    return load_module(SCENARIO_DIR.parent / "reproduction.py", what="study module")


def test_draws_seeded_and_in_the_box(repro):
    a, b = repro.draw_choices(20, seed=4), repro.draw_choices(20, seed=4)
    assert a == b, "seed 4"
    for c in a:
        for k, spec in repro.BOX.items():
            if "choices" in spec:
                assert c[k] in spec["choices"]
            else:
                lo, hi = spec["range"]
                assert lo <= c[k] <= hi, (k, c[k], "seed 4")


def test_verdicts_from_the_runs(repro, tmp_path):
    seed = 3
    cases = ["ch5-tvhgo-case4", "ch5-chgo-case1"]
    res = repro.search(3, seed, cases=cases, workers=1, refine=3)
    choices = repro.draw_choices(3, seed)
    assert res["choices"] == choices
    c4 = res["cases"]["ch5-tvhgo-case4"]
    cl = c4["closest"]
    ch = choices[cl["draw"]]
    # re-simulate the closest run through the scenario route with the draw's values
    A = repro.AXIS[4]
    ph = repro.PHASES[ch["waveform"]]
    m = ch["initial_error"]
    q0 = {"plant": [0.5, 0.0], "observer": [0.0, 0.5], "plant and observer": [0.5, 0.0]}[m]
    off = {"plant": [0.0, 0.0], "observer": [0.5, -0.5], "plant and observer": [-0.5, 0.5]}[m]
    qdoff = [0.5, 0.0] if ch["velocity_error"] == "observer" else [0.0, 0.0]
    r = run_scenario("ch5-tvhgo-case4", controller={"gamma_eta": ch["gamma_eta"]}, observer={"varsigma": ch["varsigma"]},
                     disturbance={"amplitude": [ch["force_fraction_F1"] * A, 0.0, ch["force_fraction_F2"] * A],
                                  "phase": [ph[0], 0.0, ph[1]], "omega": ch["omega"]},
                     initial={"q": q0, "qhat_offset": off, "qdhat_offset": qdoff, "etahat": ch["etahat0"]})
    peak = max(r.summary["peak_abs_tau"])
    vel = max(r.summary["max_abs_velocity_estimation_error"])
    assert abs(peak - cl["peak_tau"]) < 1e-9 * peak, f"seed {seed}"
    assert abs(vel - cl["vel_err"]) < 1e-9 * max(1, vel), f"seed {seed}"
    tgt = repro.TARGETS["ch5-tvhgo-case4"]
    ok = abs(peak - tgt["peak_tau"]) <= repro.TORQUE_TOL * tgt["peak_tau"] and tgt["vel_err"][0] <= vel <= tgt["vel_err"][1]
    assert (cl["draw"] in c4["reproducing_draws"]) == ok
    assert c4["verdict"].startswith("reproduced") == (bool(c4["reproducing_draws"]) or c4.get("refined", {}).get("reproduces", False))
    if "refined" in c4:
        assert c4["refined"]["distance"] >= 0 and c4["refined"]["evaluations"] == 3
    # the joint statement counts the same draw across cases
    j = res["joint"]
    assert j["cases_matched"] == sum(j["best_draw"] in res["cases"][c]["reproducing_draws"] for c in cases)
    out = repro.write(res, tmp_path / "r")
    data = json.loads((out / "reproduction.json").read_text())
    assert set(data["cases"]) == set(cases) and "(5.5) printed reading" in data["not_searched"]
    md = (out / "reproduction.md").read_text()
    assert "ch5-tvhgo-case4" in md and "Not searched" in md


def test_distance_zero_inside_the_tolerances(repro):
    row = {"peak_abs_tau[0]": 80.0 * (1 + 0.5 * repro.TORQUE_TOL), "peak_abs_tau[1]": 1.0,
           "max_abs_velocity_estimation_error[0]": 2.0, "max_abs_velocity_estimation_error[1]": -3.0}
    assert repro._distance("ch5-tvhgo-case4", row) == 0.0
    row["max_abs_velocity_estimation_error[0]"] = 60.0
    assert math.isclose(repro._distance("ch5-tvhgo-case4", row), 1.0)
    assert np.isfinite(repro._distance("ch5-chgo-case2", row))
