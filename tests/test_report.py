"""The study's report rendered in headless Chromium (issue 6, item 4), and its contents.

The page is loaded from disk with the network closed to it, the browser console
must stay free of errors, every section and every figure must be displayed with
a non-zero size (figures decoded: naturalWidth > 0), and the screenshot of the
rendered page must not be blank. Needs Debian's chromium and chromium-driver:
where they are missing the browser tests are skipped with that reason, unless
WORKBENCH_REQUIRE_BROWSER=1 (set by .ci/run, which installs them) makes them fail.

The report read here is the committed one, ``reports/khan2015`` (the full build, every case),
not a rebuild: that it is what the code builds is checked by ``workbench report --check`` and by
the rebuild under another BLAS kernel in ``.ci/run`` (issue 28 part 3: the study rebuild runs
once, in the CI step that rebuilds the report, instead of once more in the tests). The progress
protocol of a build is tested on a small study of three sections.
"""
import io
import json
import re
import sys
import types
from pathlib import Path

import pytest

from browser import chromium_driver

ROOT = Path(__file__).resolve().parent.parent
SECTIONS = ["summary", "model", "audit", "stability", "codegen", "simulations", "rates", "reproduction", "synchronization",
            "robustness", "performance"]
COMMITTED = ROOT / "reports" / "khan2015"


@pytest.fixture(scope="module")
def report():
    if not (COMMITTED / "index.html").is_file():
        pytest.fail(f"no committed report at {COMMITTED}: run `workbench report`")
    return COMMITTED


def test_the_study_declares_the_sections_the_page_shows():
    from khan2015_study import report_sections as rs

    assert sorted(rs.ORDER) == sorted(SECTIONS) and sorted(rs.SECTION_NAMES) == sorted(SECTIONS)
    for name in rs.SECTION_NAMES:
        assert callable(getattr(rs, f"{name}_section")), name


def _tiny_study():
    """A study of three sections (the protocol of :mod:`workbench.report.document`), one with progress."""
    from workbench.report import Section, Table

    def section(name):
        def build(quick=False, progress=None):
            if progress is not None:
                progress(0.5, "half way")
            return Section(name, name.title(), blocks=[Table(f"{name}-t", ["a", "b"], [[1, 2.5]], caption="c",
                                                            source="test")])
        return build

    rs = types.SimpleNamespace(SECTION_NAMES=("alpha", "beta", "gamma"), ORDER=("gamma", "alpha", "beta"),
                               PROGRESS_SECTIONS=("beta",), META={"title": "T", "subtitle": "S"})
    for n in rs.SECTION_NAMES:
        setattr(rs, f"{n}_section", section(n))
    return rs


def test_progress_without_a_terminal_is_one_line_per_section(tmp_path, monkeypatch):
    from click.testing import CliRunner

    from workbench.cli import cli
    from workbench.report import command, document

    rs = _tiny_study()
    monkeypatch.setattr(command, "study_module", lambda name: rs)
    monkeypatch.setattr(document, "study_module", lambda name: rs)
    out = tmp_path / "tiny"
    res = CliRunner().invoke(cli, ["report", "--study", "tiny", "--out", str(out)])
    assert res.exit_code == 0, res.output
    lines = [x for x in res.stderr.splitlines() if x.startswith("report: [")]
    got = [re.match(r"report: \[(\d+)/(\d+)\] (\S+) \(", x).groups() for x in lines]
    assert got == [("1", "3", "alpha"), ("2", "3", "beta"), ("3", "3", "gamma")], res.stderr
    assert "\r" not in res.stderr  # no bar redraws in a log
    html = (out / "index.html").read_text()
    assert html.index('<section id="gamma">') < html.index('<section id="alpha">') < html.index('<section id="beta">')
    assert (out / "timings.json").is_file()  # the one machine-dependent file (ignored by git)
    assert '"wall_time_s"' not in (out / "data" / "alpha-t.json").read_text()


def test_no_machine_path_and_no_wall_time_in_committed_files(report):
    root = str(ROOT)
    for f in [report / "index.html", report / "README.md", *sorted((report / "data").glob("*.json"))]:
        text = f.read_text()
        assert root not in text and str(Path.home()) + "/" not in text, f"machine path in {f.name}"
        if not f.name.startswith("bench-"):
            assert '"wall_time_s"' not in text, f"wall time in {f.name}"


def _tables(report):
    return {f.stem: json.loads(f.read_text()) for f in (report / "data").glob("*.json")
            if isinstance(json.loads(f.read_text()), dict) and "rows" in json.loads(f.read_text())}


def test_audit_cells_say_where_and_never_repeat_the_point(report):
    tables = _tables(report)
    audit = {k: v for k, v in tables.items() if k.startswith(("audit-ch", "model-printed"))}
    assert audit
    for name, t in audit.items():
        h = t["header"]
        ev, cx = h.index("evidence"), h.index("counterexample (re-evaluated)")
        for row in t["rows"]:
            for c in row:
                assert not str(c).lstrip().startswith(";"), (name, row[0], c)
            if row[cx]:
                assert "lhs=" not in row[ev] and " at " not in row[ev], (name, row[0], row[ev])
                assert row[cx].startswith(("at ", "fails ")) or ":" in row[cx], (name, row[0], row[cx])
            if row[h.index("verdict")] == "fails":
                assert row[cx], (name, row[0])


def test_chapter_3_rows_shown_once(report):
    html = (report / "index.html").read_text()
    ids = re.findall(r'<tr id="(claim-3\.[^"]+)"', html)
    assert ids, "no chapter 3 rows"
    for i in set(ids):
        assert ids.count(i) == 1, i


def test_thesis_comparison_flags_ratios_and_names_an_existing_file(report):
    from khan2015_study import report_sections

    RATIO_BAND = report_sections.RATIO_BAND

    html = (report / "index.html").read_text()
    t = _tables(report)["simulations-vs-thesis"]
    assert all(h.endswith(")") or h in ("scenario", "observer", "backend", "ratio") for h in t["header"]), t["header"]
    for path in re.findall(r"[\w/.-]+\.(?:toml|py|md)", t["caption"]):
        assert (ROOT / path).is_file(), f"caption names {path}, which is not in the repository"
    ratio_cols = [i for i, h in enumerate(t["header"]) if h == "ratio"]
    assert len(ratio_cols) == 2
    rows = re.search(r'<table id="table-simulations-vs-thesis">.*?</table>', html, re.S).group()
    body = re.findall(r"<tr>(.*?)</tr>", rows.split("<tbody>")[1], re.S)
    assert len(body) == len(t["rows"])
    for row, cells_html in zip(t["rows"], body):
        cells = re.findall(r"<td( class=\"[^\"]*\")?>(.*?)</td>", cells_html, re.S)
        for i in ratio_cols:
            if not row[i]:
                continue
            r = float(re.sub(r"<[^>]+>", "", row[i]))
            flagged = "off" in (cells[i][0] or "")
            assert flagged == (not RATIO_BAND[0] <= r <= RATIO_BAND[1]), (row[0], r)
            if flagged:
                target = re.search(r'href="#([^"]+)"', cells[i][1]).group(1)
                assert f'id="{target}"' in html, target
    for row in t["rows"]:  # every run of the thesis has its thesis values
        if row[0].startswith(("ch5-chgo-case", "ch5-tvhgo-case")):
            for i, h in enumerate(t["header"]):
                if h.startswith("thesis"):
                    assert row[i], f"blank thesis value: {row[0]}, {h}"


def test_every_closed_form_the_report_shows_parses_back(report):
    """The MathML of index.html and the LaTeX of README.md, read back, equal the CasADi Functions."""
    import workbench as wb
    from test_report_closed_forms import check_against_function, parse_latex_matrix
    from workbench.model.closed_form import mathml_to_sympy

    sym = wb.load_robot("thesis-arm").symbolic("point-masses")
    html = (report / "index.html").read_text()
    blocks = re.findall(r'<div class="math">(.*?)</div>', html, re.S)
    assert len(blocks) >= 5
    for b in blocks:
        name = re.search(r"<mi>(\w+)</mi><mo>=</mo>", b).group(1)
        check_against_function(mathml_to_sympy(b), getattr(sym, name), f"index.html MathML of {name}")
    md = (report / "README.md").read_text()
    tex = re.findall(r"\$\$\n(.*?)\n\$\$", md, re.S)
    assert len(tex) == len(blocks)
    for b in tex:
        name = b.split("=")[0].strip()
        check_against_function(parse_latex_matrix(b), getattr(sym, name), f"README.md LaTeX of {name}")


def test_report_files_are_self_contained(report):
    html = (report / "index.html").read_text()
    assert (report / "README.md").stat().st_size > 0
    # offline: no external links, scripts or fonts
    assert not re.search(r"""(src|href)\s*=\s*["'](https?:)?//""", html), "external resource in index.html"
    assert "<script" not in html.lower()
    assert "<math" in html  # MathML
    for sid in SECTIONS:
        assert f'<section id="{sid}">' in html, sid
    data = list((report / "data").glob("*.json"))
    assert data, "no data files"
    for f in data:
        json.loads(f.read_text())


def _driver(width=1280, height=2000):
    return chromium_driver(width, height, args=("--hide-scrollbars",))


def test_report_renders_in_headless_chromium(report, tmp_path):
    from PIL import Image
    from selenium.webdriver.common.by import By

    d = _driver()
    try:
        d.get((report / "index.html").as_uri())
        d.execute_script("return document.readyState")
        errors = [e for e in d.get_log("browser") if e.get("level") in ("SEVERE", "ERROR")]
        assert not errors, errors
        for sid in SECTIONS:
            el = d.find_element(By.ID, sid)
            assert el.is_displayed() and el.size["height"] > 0, sid
        imgs = d.find_elements(By.CSS_SELECTOR, "figure img")
        assert imgs, "no figures"
        for img in imgs:
            d.execute_script("arguments[0].scrollIntoView()", img)
            w = d.execute_script("return arguments[0].complete && arguments[0].naturalWidth", img)
            assert w and w > 0, img.get_attribute("alt")
            assert img.size["width"] > 0 and img.size["height"] > 0
        d.execute_script("window.scrollTo(0, 0)")
        png = d.get_screenshot_as_png()
        (tmp_path / "report.png").write_bytes(png)
        im = Image.open(io.BytesIO(png)).convert("L")
        lo, hi = im.getextrema()
        assert hi - lo > 100, "screenshot looks blank"
        hist = im.histogram()
        assert max(hist) < 0.995 * sum(hist), "screenshot is almost one colour"
    finally:
        d.quit()


def test_every_table_names_its_source_and_caption(report):
    """Every table of the report names the command that produced it and has a caption. (That two
    builds give the same tables is the rebuild of ``.ci/run``: byte for byte under another BLAS
    kernel and CPU feature set.)"""
    tables = _tables(report)
    assert len(tables) >= 20
    for name, t in tables.items():
        assert t.get("source") and t.get("caption"), name


def test_report_navigation_and_width(report):
    """Sticky contents, a heading per audit chapter and scenario, back-to-top links, no horizontal scroll at 900 px."""
    from selenium.webdriver.common.by import By

    html = (report / "index.html").read_text()
    for hid in ("audit-ch3", "audit-ch5", "audit-ch6"):
        assert f'id="{hid}"' in html, hid
    sims = json.loads((report / "data" / "simulations.json").read_text())
    for name in sims:
        assert f'<h3 id="sim-{name}">' in html, name
    d = _driver(1280, 1000)
    try:
        d.get((report / "index.html").as_uri())
        heads = d.find_elements(By.CSS_SELECTOR, "main h2, main h3")
        assert len(heads) >= 8 + 3 + len(sims)
        for h in heads:
            top = h.find_elements(By.CSS_SELECTOR, "a.top")
            assert top and top[0].get_attribute("href").endswith("#top"), h.text
        toc = d.find_element(By.CSS_SELECTOR, "nav.toc")
        links = toc.find_elements(By.CSS_SELECTOR, "a")
        assert len(links) >= len(heads)
        for a in links:  # every contents entry points at a heading that exists
            target = a.get_attribute("href").split("#", 1)[1]
            assert d.find_elements(By.ID, target), target
        d.execute_script("window.scrollTo(0, document.body.scrollHeight / 2)")
        y = d.execute_script("return arguments[0].getBoundingClientRect().top", toc)
        assert abs(y) <= 1 and toc.is_displayed(), f"contents not sticky: top at {y}px after scrolling"
        summary = d.find_element(By.ID, "table-summary-theorems")
        for tid in ("T5.1", "T5.2", "T5.3", "T6.1"):
            assert tid in summary.text, tid
        d.set_window_size(900, 1000)
        sw, cw = d.execute_script("return [document.documentElement.scrollWidth, document.documentElement.clientWidth]")
        assert sw <= cw, f"horizontal scroll at 900 px: scrollWidth {sw} > clientWidth {cw}"
        bar = d.find_element(By.CSS_SELECTOR, "nav.bar")  # narrow screens: a sticky bar of the sections
        d.execute_script("window.scrollTo(0, document.body.scrollHeight / 3)")
        y = d.execute_script("return arguments[0].getBoundingClientRect().top", bar)
        assert bar.is_displayed() and abs(y) <= 1, f"section bar not sticky at 900 px: top at {y}px"
        assert len(bar.find_elements(By.CSS_SELECTOR, "a")) == len(SECTIONS) + 1
    finally:
        d.quit()


def test_matrix_brackets_stretch_over_the_rows(report):
    """Screenshot measurement: the dark vertical run at each matrix's left and right edge spans its rows."""
    from PIL import Image
    from selenium.webdriver.common.by import By

    d = _driver(1280, 1400)
    try:
        d.get((report / "index.html").as_uri())
        tables = d.find_elements(By.CSS_SELECTOR, "div.math mtable")
        assert len(tables) >= 5
        line = d.execute_script("return parseFloat(getComputedStyle(document.querySelector('div.math')).fontSize)")
        measured = 0
        for tb in tables:
            rows = len(tb.find_elements(By.CSS_SELECTOR, "mtr"))
            d.execute_script("arguments[0].scrollIntoView({block: 'center'})", tb)
            r = d.execute_script("const r = arguments[0].getBoundingClientRect(); return [r.left, r.top, r.width, r.height]", tb)
            shot = Image.open(io.BytesIO(d.get_screenshot_as_png())).convert("L")
            left, top, w, h = (int(round(v)) for v in r)
            if rows >= 2:
                assert h >= 1.6 * line, f"{rows}-row matrix only {h}px high"
            if rows < 2:
                continue
            pad = int(1.2 * line)  # a fence drawn by a stretchy <mo> sits beside the table, a CSS one on its edge
            for lo, hi in ((left - pad, left + 4), (left + w - 4, left + w + pad)):
                best = 0
                for x in range(max(lo, 0), min(hi, shot.width)):
                    run = cur = 0
                    for y in range(max(top - 2, 0), min(top + h + 2, shot.height)):
                        cur = cur + 1 if shot.getpixel((x, y)) < 110 else 0
                        run = max(run, cur)
                    best = max(best, run)
                assert best >= 0.9 * h, f"bracket near x={lo}..{hi} spans {best}px of a {h}px, {rows}-row matrix"
            measured += 1
        assert measured >= 5
    finally:
        d.quit()
