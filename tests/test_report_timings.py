"""timings.json of a report: every section's wall time and the total (was: total 0.0, no sections)."""
from __future__ import annotations

import json
import time

import pytest

from workbench.report import design as design_report
from workbench.report import Section, Table, write_report

DESIGN = '''
import workbench as wb


def design():
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=50.0, Kd=10.0), horizon=1.0, name="arm_pd")
'''

#: Each fake section sleeps this long, so a recorded time below it is wrong.
NAP_S = 0.05


def _fake(name):
    def build(*args, **kwargs):
        time.sleep(NAP_S)
        s = Section(name, name.title(), f"fake {name} section")
        s.blocks.append(Table(f"t-{name}", ["a"], [["1"]], "caption", "test"))
        return s

    return build


def test_design_report_timings_per_section(tmp_path, monkeypatch):
    for name in ("model", "claims", "simulation", "codegen"):
        monkeypatch.setattr(design_report, f"{name}_section", _fake(name))
    monkeypatch.setattr(design_report, "start_codegen", lambda design: None)  # no C bundle here
    f = tmp_path / "arm_pd.py"
    f.write_text(DESIGN)
    out = design_report.build_design_report(f, tmp_path / "rep")
    html = (out / "index.html").read_text()
    assert [html.index(f">{n.title()}<") for n in ("model", "claims", "simulation", "codegen")] == sorted(
        html.index(f">{n.title()}<") for n in ("model", "claims", "simulation", "codegen")), "sections out of order"
    t = json.loads((out / "timings.json").read_text())
    assert t["command"] == "workbench report --design arm_pd.py"
    secs = t["sections"]
    assert {"model", "claims", "simulation", "codegen"} <= set(secs), secs
    for name in ("model", "claims", "simulation", "codegen"):
        assert secs[name] >= NAP_S * 0.9, (name, secs[name])
    assert t["total_seconds"] > 0 and t["total_seconds"] >= sum(secs.values()) - 1e-3, t
    assert t["write_seconds"] is not None and t["write_seconds"] >= 0


def test_write_report_total_from_start(tmp_path):
    s = Section("one", "One", "intro")
    s.blocks.append(Table("t-one", ["a"], [["1"]], "caption", "test"))
    started = time.perf_counter() - 2.0  # the build began 2 s ago
    write_report(tmp_path / "r", [s], {"title": "t", "command": "workbench report"},
                 section_seconds={"one": 1.5}, started=started)
    t = json.loads((tmp_path / "r" / "timings.json").read_text())
    assert t["sections"] == {"one": 1.5}
    assert 2.0 <= t["total_seconds"] < 60.0, t


@pytest.mark.parametrize("given", [None, {"one": 0.25}])
def test_write_report_total_without_start(tmp_path, given):
    s = Section("one", "One", "intro")
    write_report(tmp_path / "r", [s], {"title": "t", "command": "workbench report"}, section_seconds=given)
    t = json.loads((tmp_path / "r" / "timings.json").read_text())
    assert t["sections"] == (given or {})
    assert t["total_seconds"] >= (0.25 if given else 0.0) and t["total_seconds"] > 0, t
