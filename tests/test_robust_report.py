"""The design report's section "Robustness over the identified set" (issue 30, part 5).

A design file whose design has an identified region as its ``uncertainty`` gets the section; every
number in it is recomputed here by the public API (the sweep's share, the worst case, the claims,
the rate limits) and the worst robot written in the folder is re-simulated as a ``plant_robot``.
Bad options are one line, before any work, with nothing written.

The identification: the double pendulum of example-robot-data, its truth changed by a seeded factor
(synthetic.perturbed_urdf, seed SEED, a 0.2 kg payload), run on MuJoCo (a few seconds)."""
from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

import workbench as wb
from workbench.errors import WorkbenchError
from workbench.ident import synthetic
from workbench.io.files import load_module
from workbench.report.design import build_design_report
from workbench.report.robust import default_claim, robustness_options, robustness_section
from workbench.sim.sweep_runner import metric_value

SEED = 0
DRIVE = {"armature": 0.01, "damping": 0.05, "frictionloss": 0.05}
OPTS = {"samples": 6, "seed": SEED, "budget": 6, "rate_draws": 3, "rate_samples": 5}
DESIGN_FILE = '''import casadi as ca
import workbench as wb
from workbench.claims import Domain, Inequality

REGION = None  # set by the test (the identification of its fixture)


def design():
    return wb.Design("double_pendulum", wb.controllers.pd_gravity(Kp=20.0, Kd=4.0), uncertainty=REGION,
                     horizon=0.5, name="dp_robust")


def robustness():
    return {opts!r}


def claims():
    d = Domain("fixed configuration")
    b = d.region("beta", REGION)
    g = REGION.dynamics().g(ca.DM([0.3, -0.2]), b)[0]
    return [Inequality("region/g1", "g_1(q0; beta) <= 5 over the region", g, 5.0, d)]
'''


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("robust_report")
    r = wb.load_robot("double_pendulum")
    true = wb.load_robot(synthetic.perturbed_urdf(r, tmp / "true.urdf", seed=SEED, payload=0.2))
    log = synthetic.mujoco_log(r, true, wb.ident.random_excitation(r, seed=SEED), DRIVE, seed=SEED + 1)
    region = wb.identify(r, log).region(0.95)
    path = tmp / "dp_robust.py"
    path.write_text(DESIGN_FILE.format(opts=OPTS))
    load_module(path, what="design file").REGION = region  # the report loads the same (cached) module
    design = wb.load_design(path)
    # a bound between the drawn robots' RMS errors, so that the share is neither 0 nor 1
    sw = wb.sweep(design, uncertainty=region, samples=OPTS["samples"], seed=SEED, workers=1, worst=0)
    rms = np.array([metric_value(row, "rms_tracking_error") for row in sw.table.to_dict("records")])
    bound = float(np.median(rms))
    out = tmp / "report"
    build_design_report(path, out, robustness={"tracking_bound": bound})
    data = {p.stem: json.loads(p.read_text()) for p in (out / "data").glob("robustness-*.json")}
    return SimpleNamespace(robot=r, region=region, path=path, design=design, sweep=sw, rms=rms, bound=bound, out=out,
                           data=data, tmp=tmp)


def test_section_exists(case):
    md = (case.out / "README.md").read_text()
    html = (case.out / "index.html").read_text()
    assert "## Robustness over the identified set" in md and "Robustness over the identified set" in html
    assert set(case.data) == {"robustness-tracking", "robustness-worst-case", "robustness-claims", "robustness-rate-limits"}
    for t in ("tracking", "worst", "claims", "rates"):
        assert (case.out / "data" / f"design-robust-{t}.json").is_file(), t
    assert (case.out / "robust" / "worst_case.urdf").is_file()


def test_share_equals_the_recomputed_sweep(case):
    d = case.data["robustness-tracking"]
    assert d["bound"] == pytest.approx(case.bound, rel=1e-11) and d["metric"] == "rms_tracking_error" and d["draws"] == OPTS["samples"]
    assert np.allclose(d["values"], case.rms, rtol=1e-6, atol=0), f"seed {SEED}"
    met = int(np.sum(case.rms <= case.bound))
    assert d["met"] == met and d["share"] == met / OPTS["samples"], (d["met"], met, f"seed {SEED}")
    assert 0 < met < OPTS["samples"], (met, f"seed {SEED}")
    rows = json.loads((case.out / "data" / "design-robust-tracking.json").read_text())["rows"]
    assert [f"{met} of {OPTS['samples']} ({met / OPTS['samples']:.0%})"] == [r[1] for r in rows if r[0].startswith("share")]


def test_worst_case_recomputed_and_its_robot(case):
    d = case.data["robustness-worst-case"]
    wc = wb.worst_case(case.design, over=case.region, metric="rms_tracking_error", bound=case.bound, start=case.sweep,
                       starts=1, budget=OPTS["budget"], seed=SEED)
    assert d["value"] == pytest.approx(wc.value, rel=1e-6) and d["verdict"] == wc.verdict, f"seed {SEED}"
    assert wc.value >= case.rms.max() - 1e-9 * case.rms.max(), (wc.value, case.rms.max())  # started from the sweep's worst
    assert d["verdict"] == ("fails" if d["value"] > case.bound else "holds")
    # the written robot: its URDF's inertias are the reported standard parameters; re-simulated as the plant
    # (its URDF's damping and friction, the armature of its standard parameters) it gives the value
    urdf = case.out / "robust" / "worst_case.urdf"
    rob = wb.load_robot(urdf)
    nv = case.robot.nv
    x = np.array(list(d["standard"].values()))
    pi = np.asarray(rob.symbolic().pi, float).ravel()[:10 * nv]
    assert np.allclose(pi, x[:10 * nv], rtol=1e-9, atol=1e-12)
    assert case.region.contains(np.array(list(d["base"].values())))
    ia = x[10 * nv + case.region.columns.terms.index("Ia") * nv:][:nv]
    plain = wb.Design(case.robot, wb.controllers.pd_gravity(Kp=20.0, Kd=4.0), horizon=0.5,
                      plant_robot=wb.load_robot(urdf, drive={"armature": ia.tolist()}))
    rms = max(wb.simulate(plain).summary["rms_tracking_error"])
    assert rms == pytest.approx(d["value"], rel=1e-5), (rms, d["value"], f"seed {SEED}")


def test_claims_are_the_design_files_region_claims(case):
    d = case.data["robustness-claims"]
    assert d["how"].startswith("the design file's claims") and [c["id"] for c in d["claims"]] == ["region/g1"]
    mod = load_module(case.path, what="design file")
    v = mod.claims()[0].evaluate()
    assert d["claims"][0]["verdict"] == v.verdict == "holds" and v.proven


def test_rate_limits_recomputed(case):
    d = case.data["robustness-rate-limits"]
    res = case.design.rate_limits(over=case.region, draws=OPTS["rate_draws"], seed=SEED, samples=OPTS["rate_samples"])
    for part in ("observer", "closed_loop"):
        for m in ("euler", "rk4", "zoh"):
            w, got = res["worst"][part][m], d["worst"][part][m]
            assert got["draw"] == w["draw"], (part, m, f"seed {SEED}")
            assert (got["value"] == "inf") if w["value"] == np.inf else got["value"] == w["value"], (part, m)
            assert (got["nominal"] == "inf") if w["nominal"] == np.inf else got["nominal"] == w["nominal"], (part, m)
    rows = json.loads((case.out / "data" / "design-robust-rates.json").read_text())["rows"]
    cl = [r for r in rows if r[0] == "closed loop" and r[1] == "euler"][0]
    assert cl[2] == f"{res['closed_loop']['euler']:.6g}" and cl[3] == str(res["worst"]["closed_loop"]["euler"]["draw"])


def test_default_claim_without_region_claims(case):
    opts = robustness_options(case.design, {"samples": 2, "budget": 2, "rate_draws": 1, "rate_samples": 2})
    assert opts["tracking_bound"] is None
    s = robustness_section(case.design, opts, pairs=[])
    claims = s.data["robustness-claims"]
    assert claims["how"].startswith("the default claim")
    v = default_claim(case.design, case.region).evaluate()
    assert [c["verdict"] for c in claims["claims"]] == [v.verdict] == ["holds"] and v.proven
    assert s.data["robustness-tracking"]["met"] is None  # no bound: no share
    # a design without a region has no section
    assert robustness_section(case.design.with_changes(uncertainty=None), opts) is None


def test_bad_options_one_line_nothing_written(case):
    for given, msg in (({"tracking_bound": -1.0}, "tracking_bound must be a number > 0"),
                       ({"tracking_bound": float("nan")}, "tracking_bound must be a number > 0"),
                       ({"samples": 0}, "samples must be a whole number >= 1"),
                       ({"tracking": "max"}, "tracking must be one of rms, peak"),
                       ({"nonsense": 1}, "unknown robustness option")):
        out = case.tmp / "bad_report"
        with pytest.raises(WorkbenchError, match=msg):
            build_design_report(case.path, out, robustness=given)
        assert not out.exists(), given
    other = wb.Design("thesis-arm", wb.controllers.pd_gravity(), horizon=0.5)
    with pytest.raises(WorkbenchError, match="the region is of robot"):
        robustness_options(other, {"region": case.region})
    # the CLI: one line on stderr, exit 2, no folder
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "report", "--tracking-bound", "0.1"], cwd=case.tmp,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "--tracking-bound is for --design" in r.stderr
    assert not (case.tmp / "reports").exists()
    r = subprocess.run([sys.executable, "-m", "workbench.cli", "report", "--design", case.path.name, "--tracking-bound", "-1",
                        "--out", "cli_report"], cwd=case.tmp, capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "tracking_bound must be" in r.stderr, r.stderr
    assert not (case.tmp / "cli_report").exists()
