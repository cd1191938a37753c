"""Issue 19, part 4: the khan2015 section "Running the observers at a real rate" and the design
report's deployment figure.

Every number the section prints is recomputed here by an independent route: a fresh design of
the scenario, a direct ``design.rate_limits`` and direct ``wb.simulate`` runs (sampled and
continuous) with the same settings. Diverged runs must be shown as diverged (status, no numbers),
and the design report must carry the deployment figure and its one-line table.
"""
from __future__ import annotations

import io
import math
import re
import shutil
import warnings

import numpy as np
import pytest

import workbench as wb
from workbench.loop import scenarios as scn
from workbench.loop.designs import design_from_scenario
from workbench.sim.sampled_parts import WARNING_SAMPLES

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="needs gcc (compiled controller_step)")


def _deployment():
    from workbench.io.files import load_module, project_root

    return load_module(project_root() / "derivations" / "khan2015" / "deployment.py")


def _fresh(name):
    return design_from_scenario(scn.validate(scn.load_scenario(name)))


@pytest.fixture(scope="module")
def section():
    from workbench.report import study_module

    rs = study_module("khan2015")
    return rs, rs.rates_section(quick=True)


def _table(sec, name):
    from workbench.report import Table

    return next(b for b in sec.blocks if isinstance(b, Table) and b.name == name)


def _num(cell):
    return math.inf if cell == "inf" else float(cell)


def test_section_is_declared_and_named_after_the_equations(section):
    rs, sec = section
    assert "rates" in rs.SECTION_NAMES and "rates" in rs.ORDER
    assert rs.ORDER.index("rates") == rs.ORDER.index("simulations") + 1
    assert sec.title == "Running the observers at a real rate"
    heads = [b for b in sec.blocks if isinstance(b, tuple) and b[0] == "heading"]
    assert ("heading", "rates-5.28-5.29", "What this means for (5.28)-(5.29) as printed") in heads
    text = " ".join(b for b in sec.blocks if isinstance(b, str))
    assert "(5.28)-(5.29)" in text and "(5.40)" in text


def test_limits_equal_a_direct_rate_limits_call(section):
    """The table's periods and noise gains against design.rate_limits of a fresh design (same samples)."""
    rs, sec = section
    t = _table(sec, "rates-limits")
    data = sec.data["observer-rates"]
    samples = data["settings"]["rate_limit_samples"]
    rate = data["settings"]["rates"][0]
    assert [r[1] for r in t.rows] == ["ch5-chgo-case4", "ch5-tvhgo-case4", "ch5-hgo-case4"]
    for row in t.rows:
        lim = _fresh(row[1]).rate_limits(rate=rate, samples=samples)
        want = [lim["observer"][m] for m in ("euler", "rk4", "zoh")] + [lim["closed_loop"][m] for m in ("euler", "rk4", "zoh")]
        want.append(lim["noise_gain"]["rk4"])
        got = [_num(c) for c in row[2:9]]
        for g, w in zip(got, want):
            if math.isinf(w):
                assert math.isinf(g), (row[1], got, want)
            else:
                assert g == pytest.approx(w, rel=6e-4), (row[1], got, want)  # 4 digits printed


def test_chgo_limit_is_the_l4_eigenvalue(section):
    """(5.29)'s L4 = 1 + 100^4 read from the scenario file: Euler limit 2/L4 to the printed digits, and the text says so."""
    _, sec = section
    d = _fresh("ch5-chgo-case4")
    L4 = float(d.closed_loop().block_values("observer", d.parameter_values())["L4"][0])
    assert L4 == pytest.approx(1 + 100.0 ** 4)
    row = _table(sec, "rates-limits").rows[0]
    assert _num(row[2]) == pytest.approx(2.0 / L4, rel=1e-3)
    text = next(b for b in sec.blocks if isinstance(b, str) and b.startswith("(5.28)-(5.29) as printed"))
    assert f"L4 = {L4:.10g}" in text and f"dt < {2.0 / L4:.4g} s" in text and "50 MHz" in text


def test_runs_equal_direct_simulations(section):
    """Statuses and errors of the sampled and continuous runs against wb.simulate called here."""
    _, sec = section
    data = sec.data["observer-rates"]
    st = data["settings"]
    rows = _table(sec, "rates-runs").rows
    for key, scenario in (("chgo", "ch5-chgo-case4"), ("hgo", "ch5-hgo-case4")):
        d = _fresh(scenario)
        label = data["observers"][key]["label"]
        mine = [r for r in rows if r[0] == label]
        cont = wb.simulate(d, horizon=st["horizon"])
        assert mine[0][1] == "continuous (CVODES)"
        assert mine[0][2] == ", ".join(f"{v:.4g}" for v in cont.summary["rms_tracking_error"])
        for rate in st["rates"]:
            for skey, sensor in st["sensors"].items():
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    res = wb.simulate(d, horizon=st["horizon"], sampling={"rate": rate, "method": st["method"]}, sensor=dict(sensor))
                row = next(r for r in mine if r[1].startswith(f"{rate / 1000:g} kHz") and
                           (("encoders" in r[1]) == (skey == "encoders")))
                status = res.summary["status"]
                assert row[6] == status.split(":", 1)[0]  # the reason is in the caption
                if ":" in status:
                    assert status.split(":", 1)[1].strip() in _table(sec, "rates-runs").caption, status
                if status == "ok":
                    assert row[2] == ", ".join(f"{v:.4g}" for v in res.summary["rms_tracking_error"])
                    assert float(row[5]) == pytest.approx(max(res.summary["max_abs_velocity_estimation_error"]), rel=6e-3)
                    e = np.column_stack([np.interp(cont.t, res.t, res.x["e"][:, j]) for j in range(2)])
                    assert float(row[3]) == pytest.approx(float(np.max(np.abs(e - cont.x["e"]))), rel=6e-3)


def test_diverged_runs_are_reported_as_diverged(section):
    _, sec = section
    t = _table(sec, "rates-runs")
    data = sec.data["observer-rates"]["observers"]
    for key in ("chgo", "tvhgo"):
        label = data[key]["label"]
        sampled = [(i, r) for i, r in enumerate(t.rows) if r[0] == label and r[1] != "continuous (CVODES)"]
        assert sampled
        for i, r in sampled:
            assert re.match(r"diverged at t = [0-9.e+-]+ s$", r[6]), r  # the reason is in the caption
            assert "(diverged: " in t.caption, t.caption
            assert r[2:6] == ["-"] * 4, r  # no numbers for a diverged run
            assert t.cell_classes.get((i, 6)) == "fails"
    hgo = [r for r in t.rows if r[0] == data["hgo"]["label"]]
    assert all(r[6] == "ok" for r in hgo) and all(r[2] != "-" for r in hgo)
    text = next(b for b in sec.blocks if isinstance(b, str) and b.startswith("(5.28)-(5.29) as printed"))
    n = sum(1 for r in data["chgo"]["runs"] if r["rate"] is not None)
    assert f"{n} of {n} sampled CHGO runs diverge" in text


def test_run_record_of_a_diverged_summary():
    """The record keeps the status and drops the numbers (a fake result, so the branch is exercised alone)."""
    from types import SimpleNamespace

    dp = _deployment()

    res = SimpleNamespace(summary={"status": "diverged at t = 0.0123 s: the torque is beyond 1e+10",
                                   "rms_tracking_error": [np.nan, np.nan],
                                   "max_abs_position_estimation_error": [np.nan, np.nan],
                                   "max_abs_velocity_estimation_error": [np.nan, np.nan]})
    rec = dp._run_record(res, 1000.0, "encoders", {"encoder_counts": 2 ** 17})
    assert rec["diverged_at"] == 0.0123 and rec["rms_tracking_error"] is None
    assert rec["sensor_label"] == "17-bit encoders"
    ok = SimpleNamespace(summary={"status": "ok", "rms_tracking_error": [0.123456789, 2.0],
                                  "max_abs_position_estimation_error": [1e-17, 3e-17],
                                  "max_abs_velocity_estimation_error": [0.5, 0.25]})
    rec = dp._run_record(ok, None, "continuous", None)
    assert rec["rms_tracking_error"] == [0.1235, 2.0]
    assert rec["max_abs_position_estimation_error"] == "< 1e-12" and rec["max_abs_velocity_estimation_error"] == 0.5


def test_section_data_are_rounded(section):
    """Every float of the section's data at its stated digits (nothing left at round-off precision)."""
    _, sec = section

    def floats(x):
        if isinstance(x, dict):
            for v in x.values():
                yield from floats(v)
        elif isinstance(x, list):
            for v in x:
                yield from floats(v)
        elif isinstance(x, float):
            yield x

    for key, e in sec.data["observer-rates"]["observers"].items():
        for part in ("observer", "closed_loop", "runs", "noise_gain"):
            for v in floats(e[part]):
                assert float(f"{v:.4g}") == v, (key, part, v)


# ---------------------------------------------------------------------------
# the design report
DESIGN_OK = dict(eps=0.01)
DESIGN_BAD = dict(eps=2e-4)  # error poles at -5000 1/s: no 1 kHz step is stable


def _design(eps):
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=50.0, Kd=10.0), observer=wb.observers.high_gain(eps=eps),
                     horizon=1.0, name=f"arm_hgo_{eps:g}")


@pytest.mark.parametrize("eps", [DESIGN_OK["eps"], DESIGN_BAD["eps"]])
def test_design_report_has_the_deployment_figure(eps, tmp_path):
    from PIL import Image

    from workbench.report import design as dr
    from workbench.report import Figure, Table

    design = _design(eps)
    s = dr.simulation_section(design, quick=True)
    figs = [b for b in s.blocks if isinstance(b, Figure) and b.name == f"{design.name}-deployment.png"]
    assert len(figs) == 1
    w, h = Image.open(io.BytesIO(figs[0].png)).size
    assert w > 200 and h > 200
    t = next(b for b in s.blocks if isinstance(b, Table) and b.name == "design-deployment")
    assert len(t.rows) == 1
    row = t.rows[0]
    # independent route: a fresh design, the limits over the run's horizon, and the sampled run itself
    fresh = _design(eps)
    T = min(fresh.horizon, dr.DEPLOY_HORIZON)
    lim = fresh.with_changes(horizon=T).rate_limits(samples=WARNING_SAMPLES)
    want = [lim["observer"][m] for m in ("euler", "rk4", "zoh")] + [lim["closed_loop"][m] for m in ("euler", "rk4", "zoh")]
    for g, w_ in zip(row[2:8], want):
        assert (math.isinf(w_) and g == "inf") or float(g) == pytest.approx(w_, rel=6e-4), (row, want)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = wb.simulate(fresh, horizon=T, sampling={"rate": 1000.0, "method": dr.DEPLOY_METHOD},
                          sensor={"encoder_counts": 2 ** 17})
    from workbench.codegen.discrete import DEFAULT_METHOD

    assert row[1] == dr.DEPLOY_METHOD == DEFAULT_METHOD  # the deployment run steps as a bundle does by default
    status = res.summary["status"]
    assert row[-1] == status and s.data["design-deployment-run"]["status"] == status
    # written: the figure file, the table's data and the run's data side by side (no name shared)
    import json

    from workbench.report import write_report

    out = write_report(tmp_path / "rep", [s], {"title": "t", "command": "test"})
    assert (out / "figures" / f"{design.name}-deployment.png").is_file()
    assert json.loads((out / "data" / "design-deployment.json").read_text())["rows"] == [row]
    run = json.loads((out / "data" / "design-deployment-run.json").read_text())
    assert run["status"] == status and set(run["closed_loop"]) == {"euler", "rk4", "zoh"}
    assert f'id="fig-{design.name}-deployment.png"' in (out / "index.html").read_text()
    if eps == DESIGN_BAD["eps"]:
        assert status.startswith("diverged at t = ") and row[-2] == "-"
        assert "diverged" in figs[0].caption
        assert 1e-3 > lim["observer"][dr.DEPLOY_METHOD]  # the limits say why
    else:
        assert status == "ok" and 1e-3 < lim["closed_loop"][dr.DEPLOY_METHOD]
        cont = wb.simulate(fresh)
        keep = cont.t <= T + 1e-12
        e = np.column_stack([np.interp(cont.t[keep], res.t, res.x["e"][:, j]) for j in range(2)])
        assert float(row[-2]) == pytest.approx(float(np.max(np.abs(e - cont.x["e"][keep]))), rel=6e-3)
