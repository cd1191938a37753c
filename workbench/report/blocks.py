"""Small pieces of report sections: figure bytes, table cells, anchored paragraphs, number formats.

- :func:`png_bytes`: a Matplotlib figure as deterministic PNG bytes (no software stamp), for a
  :class:`~workbench.report.render.Figure`;
- :func:`ratio_cell`: a computed / reference ratio, flagged and linked when outside a band;
- :func:`anchored_paragraph`: a paragraph block with an HTML id (a link target) and a bold lead;
- :func:`fmt_value`, :func:`fmt_period`: numbers as a table shows them;
- :func:`goal_met`: ``"yes"`` / ``"no"`` for a value against a goal written ``"<= x"`` or ``">= x"``.
"""
from __future__ import annotations

import html
import io
import re

__all__ = ["png_bytes", "ratio_cell", "anchored_paragraph", "fmt_value", "fmt_period", "goal_met"]


def png_bytes(fig, dpi=90):
    """The PNG bytes of a Matplotlib figure (tight bounding box, no metadata stamp); the figure is closed.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    dpi : float
        Resolution of the image.

    Returns
    -------
    bytes
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, bbox_inches="tight", metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def ratio_cell(ours, ref, anchor, band=(0.8, 1.25)):
    """A table cell with the ratio ``ours / ref``, and its CSS class.

    .. math::

        r = \\frac{\\text{ours}}{\\text{ref}}, \\qquad r \\notin [b_0, b_1] \\Rightarrow \\text{flagged}

    Parameters
    ----------
    ours, ref : float
        The computed value and the reference (``None`` or 0: no ratio).
    anchor : str
        The HTML id a flagged ratio links to (its explanation).
    band : (float, float)
        Ratios inside are plain.

    Returns
    -------
    (str, str)
        The cell (``f"{r:.2f}"``, or ``f"{r:.1e}"`` below 0.01; HTML link when flagged) and its
        class: ``""``, or ``"off"`` outside the band; ``("", "")`` without a reference.
    """
    if ref in (None, 0):
        return "", ""
    r = ours / ref
    txt = f"{r:.2f}" if r >= 0.01 else f"{r:.1e}"
    if band[0] <= r <= band[1]:
        return txt, ""
    return f'<a href="#{anchor}" title="outside {band[0]}-{band[1]}: why">{txt}</a>', "off"


def anchored_paragraph(anchor, text, bold=""):
    """A ``("html", html, markdown)`` block: ``<p id=anchor>`` with an optional bold lead (text escaped)."""
    lead = f"<b>{html.escape(bold)}</b> " if bold else ""
    return ("html", f'<p id="{anchor}">{lead}{html.escape(text)}</p>', (f"**{bold}** " if bold else "") + text)


def fmt_value(x):
    """A float to 4 significant digits; anything else as ``str``."""
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def fmt_period(v):
    """A period (s) to 4 significant digits; ``"inf"`` for ``None`` or infinity (stable at every period)."""
    return "inf" if v is None or v == float("inf") else f"{v:.4g}"


def goal_met(value, goal):
    """``"yes"`` / ``"no"``: whether ``value`` (a number, or text starting with one) meets ``goal``.

    Parameters
    ----------
    value : str or float
    goal : str
        ``"<= x"`` or ``">= x"``; any other goal gives ``""``.

    Returns
    -------
    str
        ``"yes"``, ``"no"`` or ``""`` (no numeric goal, or no number in ``value``).
    """
    m = re.fullmatch(r"(<=|>=)\s*([-+0-9.eE]+)", str(goal).strip())
    v = re.match(r"\s*([-+0-9.eE]+)", str(value))
    if not (m and v):
        return ""
    try:
        x, g = float(v.group(1)), float(m.group(2))
    except ValueError:
        return ""
    return "yes" if (x <= g if m.group(1) == "<=" else x >= g) else "no"
