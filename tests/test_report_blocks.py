"""The generic pieces of report sections: figure bytes, table cells, number formats, typeset
statements and claims tables (workbench.report.blocks, .statements, .claims_table)."""
from __future__ import annotations

import io
import re

import numpy as np
import pytest

from workbench.claims import Cond, Condition, Domain, Identity
from workbench.report import Table
from workbench.report.blocks import anchored_paragraph, fmt_period, fmt_value, goal_met, png_bytes, ratio_cell
from workbench.report.claims_table import (
    CLAIMS_HEADER,
    check_with_progress,
    claim_anchor,
    claim_group,
    claims_table,
    format_certificate,
    format_counterexample,
    format_point,
    is_probabilistic,
    verdict_text,
)
from workbench.report.statements import pretty_statement


def test_png_bytes_is_a_png_without_a_software_stamp_and_closes_the_figure():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    fig, ax = plt.subplots(figsize=(2, 1))
    ax.plot([0, 1], [0, 1])
    n0 = len(plt.get_fignums())
    b = png_bytes(fig, dpi=50)
    assert b[:8] == b"\x89PNG\r\n\x1a\n"
    assert b"Software" not in b and b"matplotlib" not in b.lower()
    assert len(plt.get_fignums()) == n0 - 1
    im = Image.open(io.BytesIO(b))
    assert 2 * 50 - 30 < im.size[0] <= 2 * 50 + 15 and 50 - 30 < im.size[1] <= 50 + 15, im.size  # dpi 50, tight box


def test_png_bytes_is_deterministic():
    import matplotlib.pyplot as plt

    def draw():
        fig, ax = plt.subplots(figsize=(2, 1))
        ax.plot([0, 1, 2], [1, 0, 1])
        return png_bytes(fig)

    assert draw() == draw()


@pytest.mark.parametrize("ours, ref, text, cls", [
    (1.0, 1.0, "1.00", ""),
    (0.8, 1.0, "0.80", ""),
    (1.25, 1.0, "1.25", ""),
    (2.0, 1.0, "2.00", "off"),
    (0.001, 1.0, "1.0e-03", "off"),
    (0.5, 1.0, "0.50", "off"),
])
def test_ratio_cell_flags_outside_the_band_and_links(ours, ref, text, cls):
    cell, c = ratio_cell(ours, ref, "why", (0.8, 1.25))
    assert c == cls
    assert re.sub(r"<[^>]+>", "", cell) == text
    assert ('href="#why"' in cell) == bool(cls)


def test_ratio_cell_without_a_reference_and_with_another_band():
    assert ratio_cell(3.0, None, "a") == ("", "")
    assert ratio_cell(3.0, 0, "a") == ("", "")
    assert ratio_cell(1.9, 1.0, "a", (0.5, 2.0)) == ("1.90", "")
    assert ratio_cell(1.9, 1.0, "a", (0.5, 1.5))[1] == "off"


def test_anchored_paragraph_escapes_and_bolds():
    kind, html, md = anchored_paragraph("p1", "a < b & c", bold="Why")
    assert kind == "html"
    assert html == '<p id="p1"><b>Why</b> a &lt; b &amp; c</p>'
    assert md == "**Why** a < b & c"
    assert anchored_paragraph("p2", "x")[1:] == ('<p id="p2">x</p>', "x")


def test_number_formats():
    assert fmt_value(1.23456789) == "1.235"
    assert fmt_value(12) == "12" and fmt_value("abc") == "abc"
    assert fmt_period(None) == "inf" and fmt_period(float("inf")) == "inf"
    assert fmt_period(0.000123456) == "0.0001235"


@pytest.mark.parametrize("value, goal, want", [
    ("1.5", "<= 2", "yes"), ("2.5", "<= 2", "no"), ("3", ">= 2", "yes"), ("1", ">= 2", "no"),
    (2.0, "<= 2", "yes"), ("1e-3 s", "<= 0.01", "yes"), ("abc", "<= 2", ""), ("1", "polynomial", ""),
    ("1", "", ""), ("1 / 2", "<= 1", "yes"),
])
def test_goal_met(value, goal, want):
    assert goal_met(value, goal) == want


def test_pretty_statement_typesets_symbols_and_keeps_words():
    s = pretty_statement("Vdot <= -e^T K e for lambda1 > 0 and ||S||")
    assert s.startswith('<span class="stmt">') and s.endswith("</span>")
    assert "<i>V\u0307</i>" in s  # Vdot
    assert "\u2264" in s and "\u2212" in s  # <=, unary minus
    assert '<sup><span class="stmt"><i>T</i></span></sup>' in s
    assert "<i>\u03bb</i><sub>1</sub>" in s
    assert "\u2016" in s  # ||
    assert " for " in s and " and " in s  # English words unchanged
    assert "<" not in re.sub(r"</?(span|i|sub|sup)[^>]*>", "", s)  # everything else escaped


def test_pretty_statement_escapes_html():
    s = pretty_statement("a < b & 'c'")
    assert "&lt;" in s and "&amp;" in s and "<script" not in pretty_statement("<script>")


def test_claim_anchor_and_group():
    assert claim_anchor("5.23-corrected") == "claim-5.23-corrected"
    assert claim_anchor("T5.1/sufficiency (a)") == "claim-T5.1_sufficiency__a_"
    assert [claim_group(i) for i in ("5.17", "T5.1", "R6.5", "3.3-corrected", "misc")] == ["5", "5", "6", "3", "other"]


def test_format_point():
    assert format_point({"q": [0.123456, 1.0], "t": 2.0 / 3.0}) == "q = [0.1235, 1.0], t = 0.6667"


def test_counterexample_cells():
    assert format_counterexample({}) == ""
    r = {"counterexample": {"point": {"x": 1.0}, "lhs": 2.0, "rhs": 1.0}}
    assert format_counterexample(r) == "at x = 1: lhs = 2, rhs = 1"
    r = {"counterexample": {"lhs": 2.0, "rhs": 1.0, "condition": "c1"}}
    assert format_counterexample(r) == "c1: lhs = 2, rhs = 1"
    r = {"counterexample": {"lhs": 2.0, "rhs": 1.0}}
    assert format_counterexample(r) == "at the stated values: lhs = 2, rhs = 1"
    r = {"counterexample": {"lhs": 1.0, "rhs": 0.0},
         "evidence": {"conditions": [{"condition": "a < 0", "verdict": "fails", "lhs": 1.0, "rhs": 0.0, "reading": "r"},
                                     {"condition": "b < 0", "verdict": "holds", "lhs": -1.0, "rhs": 0.0}]}}
    assert format_counterexample(r) == "fails at the stated values: a < 0: lhs = 1, rhs = 0 (r)"


def test_certificates_and_verdicts():
    prob = {"method": "identity-test", "probabilistic": True, "data": {}}
    nested = {"method": "items", "data": {"certificates": [{"method": "x"}, prob]}}
    assert is_probabilistic(prob) and is_probabilistic(nested)
    assert not is_probabilistic({"method": "sympy", "data": {}}) and not is_probabilistic(None)
    r = {"verdict": "holds", "proven": True, "certificate": {"method": "routh-hurwitz", "data": {"matrices": [1, 2], "size": 3}}}
    assert format_certificate(r) == "routh-hurwitz (size 3); deterministic proof"
    assert verdict_text(r) == "holds (proven)"
    assert verdict_text({"verdict": "holds", "proven": True, "certificate": nested}) == "holds (proven, probabilistic)"
    assert verdict_text({"verdict": "holds"}) == "holds (unrefuted)"
    assert verdict_text({"verdict": "fails", "proven": False}) == "fails"
    assert format_certificate({"verdict": "holds", "method": "sampling"}) == \
        "sampling: no certificate (sampling + IPOPT found no violation)"
    assert format_certificate({"verdict": "fails", "method": "sampling"}) == "sampling"


def _pairs():
    d = Domain("x in [-1, 1]")
    x = d.var("x", 1, -1, 1)
    good = Identity("E.1", "(x + 1)^2 == x^2 + 2 x + 1", (x + 1) ** 2, x**2 + 2 * x + 1, d)
    bad = Identity("E.2", "x^2 == x", x**2, x, d)
    hurwitz = Condition("E.3", "A is Hurwitz", [Cond("A stable", -1.0, "<", 0.0, hurwitz=np.array([[-1.0]]))])
    return [(c, c.evaluate()) for c in (good, bad, hurwitz)]


def test_claims_table_rows_match_the_verdicts():
    pairs = _pairs()
    t, recs = claims_table("t-claims", pairs, "caption", "workbench check --source x")
    assert isinstance(t, Table) and t.header == CLAIMS_HEADER and t.html_cols == (1,)
    assert [r["id"] for r in recs] == ["E.1", "E.2", "E.3"]
    assert t.row_ids == ["claim-E.1", "claim-E.2", "claim-E.3"]
    verdicts = [row[CLAIMS_HEADER.index("verdict")] for row in t.rows]
    assert verdicts[0].startswith("holds") and verdicts[1] == "fails" and verdicts[2] == "holds (proven)"
    cex = t.rows[1][CLAIMS_HEADER.index("counterexample (re-evaluated)")]
    assert cex.startswith("at x = "), cex  # where x^2 != x, with both sides
    x = float(re.match(r"at x = ([-0-9.e]+)", cex).group(1))
    assert abs(x * x - x) > 1e-6, cex
    assert t.rows[0][1].startswith('<span class="stmt">')


def test_check_with_progress_returns_the_pairs_and_reports(tmp_path):
    f = tmp_path / "few_claims.py"
    f.write_text(
        "from workbench.claims import Domain, Identity\n\n"
        "def claims():\n"
        "    d = Domain('x')\n"
        "    x = d.var('x', 1, -1, 1)\n"
        "    return [Identity('F.1', 'x + x == 2 x', x + x, 2 * x, d)]\n"
    )
    seen = []
    pairs = check_with_progress(str(f), expected_seconds=1e-3, progress=lambda fr, label: seen.append((fr, label)))
    assert [c.id for c, _ in pairs] == ["F.1"] and pairs[0][1].verdict == "holds"
    assert all(0 <= fr <= 0.95 and label.startswith("checking claims") for fr, label in seen)


def test_check_with_progress_reraises_in_the_caller(tmp_path):
    from workbench.errors import WorkbenchError

    with pytest.raises(WorkbenchError):
        check_with_progress(str(tmp_path / "missing.py"))


def test_poles_and_lyapunov_conds_agree_with_the_exact_decision():
    from workbench.claims.linear_conds import lyapunov_cond, poles_cond

    stable = np.array([[-1.0, 1.0], [0.0, -2.0]])
    unstable = np.array([[0.5, 1.0], [0.0, -2.0]])
    for A, want in ((stable, "holds"), (unstable, "fails")):
        v = Condition("L.1", "A is Hurwitz", [poles_cond("poles", A), lyapunov_cond("lyap", A)]).evaluate()
        assert v.verdict == want, (A.tolist(), v.verdict)
    val, ev = poles_cond("p", stable).lhs()
    assert val == pytest.approx(-1.0) and ev["poles"] == pytest.approx([-2.0, -1.0])
    val, ev = lyapunov_cond("l", stable).lhs()
    assert val > 0 and ev["residual |A^T P + P A + I|"] < 1e-12
