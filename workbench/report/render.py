"""Sections, figures and tables, and their rendering: a self-contained ``index.html`` and a ``README.md``.

:class:`Section` holds blocks (a :class:`Figure`, a :class:`Table`, a paragraph, display
mathematics, a sub-heading, raw HTML with its Markdown); :func:`render_html` writes them as
one offline page (figures as PNG data URIs, mathematics as MathML, no external links, fonts
or scripts) and :func:`render_markdown` as Markdown for a code host (figures as files).
"""
from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field

__all__ = ["Figure", "Table", "Section", "render_html", "render_markdown", "strip_tags"]


@dataclass
class Figure:
    """A PNG figure with its caption and provenance."""

    name: str  # file name under figures/
    png: bytes  # the image bytes (PNG, or GIF for animations: see ``mime``)
    caption: str
    source: str  # the command/scenario that produced it
    mime: str = "image/png"


@dataclass
class Table:
    """A table with its provenance; ``rows`` are lists of strings (or MathML for ``math_cols``)."""

    name: str
    header: list
    rows: list
    caption: str
    source: str
    html_cols: tuple = ()  # columns whose cells are trusted HTML (MathML)
    cell_classes: dict = field(default_factory=dict)  # (row, col) -> CSS class (e.g. "off": outside 0.8-1.25)
    row_ids: list = field(default_factory=list)  # HTML id of each row (links into the table)


@dataclass
class Section:
    id: str
    title: str
    intro: str = ""
    # Figure | Table | str (paragraph) | ("math", mathml, latex) | ("heading", id, title) | ("html", html, markdown)
    blocks: list = field(default_factory=list)
    data: dict = field(default_factory=dict)  # name -> JSON-serialisable, written to data/<name>.json
    files: dict = field(default_factory=dict)  # relative path -> text, written as is (e.g. robust/worst_case.urdf)


# ----------------------------------------------------------------------------
# rendering


_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:0;color:#222;line-height:1.45}
.layout{display:grid;grid-template-columns:16em minmax(0,1fr);gap:1.5em;max-width:1400px;margin:0 auto;padding:0 1em}
nav.toc{position:sticky;top:0;align-self:start;max-height:100vh;overflow-y:auto;font-size:.85em;padding:.5em 0;border-right:1px solid #ddd}
nav.toc ul{list-style:none;padding-left:.8em;margin:.2em 0}nav.toc>ul{padding-left:0}nav.toc a{text-decoration:none}
nav.toc summary{font-weight:bold;cursor:pointer}
main{min-width:0}
nav.bar{display:none}
@media (max-width:1000px){.layout{display:block}nav.toc{position:static;max-height:none;border-right:0;border-bottom:1px solid #ddd}nav.bar{display:block;position:sticky;top:0;z-index:2;background:#fff;border-bottom:1px solid #ccc;padding:.3em 0;font-size:.85em}nav.bar a{margin-right:.9em;text-decoration:none;white-space:nowrap}}
h1{border-bottom:2px solid #444}h2{border-bottom:1px solid #aaa;margin-top:2em}h3{margin-top:1.6em}
h2 .top,h3 .top{font-size:.6em;font-weight:normal;margin-left:.8em}
table{border-collapse:collapse;margin:1em 0;font-size:.85em;max-width:100%}
td,th{border:1px solid #bbb;padding:.25em .45em;vertical-align:top;overflow-wrap:anywhere}td.nw{white-space:nowrap;overflow-wrap:normal}
th{background:#eee}td.holds,td.fails,td.inconclusive{white-space:nowrap}td:first-child{min-width:6.5em;overflow-wrap:break-word}
.holds{background:#e6f4e6}.fails{background:#fbe3e3}.inconclusive{background:#fff5d6}
.off{background:#ffd9a8;font-weight:bold}.proven{background:#cdebd0}
caption{caption-side:top;text-align:left;font-size:.9em;color:#444;padding:.2em 0}
.figs{display:grid;grid-template-columns:repeat(2,minmax(0,1fr));gap:1em}
@media (max-width:700px){.figs{grid-template-columns:minmax(0,1fr)}}
figure{margin:0}figure img{width:100%;height:auto;border:1px solid #ddd}figcaption,.src{font-size:.85em;color:#555}
code{background:#f4f4f4;padding:0 .2em;overflow-wrap:anywhere}
.math{overflow-x:auto}
.stmt i{font-family:'Times New Roman',serif}
math mtable.wb-bmatrix{padding:0 .45em;border-left:1.5px solid currentColor;border-right:1.5px solid currentColor;
background:linear-gradient(currentColor,currentColor) left top/.35em 1.5px no-repeat,
linear-gradient(currentColor,currentColor) left bottom/.35em 1.5px no-repeat,
linear-gradient(currentColor,currentColor) right top/.35em 1.5px no-repeat,
linear-gradient(currentColor,currentColor) right bottom/.35em 1.5px no-repeat}
"""


def _cell_class(text):
    t = str(text).strip().lower()
    return t if t in ("holds", "fails", "inconclusive") else ""


def _html_table(t):
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in t.header)
    body = []
    for r, row in enumerate(t.rows):
        cells = []
        for i, c in enumerate(row):
            content = str(c) if i in t.html_cols else html.escape(str(c))
            plain = strip_tags(c) if i in t.html_cols else str(c)
            short = len(plain) <= 12 and not any(ch.isspace() for ch in plain) and not plain.lstrip().startswith("<math")
            cls = " ".join(x for x in (_cell_class(c), t.cell_classes.get((r, i), ""), "nw" if short else "") if x)
            cells.append(f'<td class="{cls}">{content}</td>' if cls else f"<td>{content}</td>")
        rid = t.row_ids[r] if r < len(t.row_ids) and t.row_ids[r] else None
        body.append((f'<tr id="{html.escape(rid)}">' if rid else "<tr>") + "".join(cells) + "</tr>")
    return (
        f'<table id="table-{t.name}"><caption>{html.escape(t.caption)}</caption><thead><tr>{head}</tr></thead>'
        f'<tbody>{"".join(body)}</tbody></table><p class="src">Produced by <code>{html.escape(t.source)}</code>; '
        f"data: <code>data/{t.name}.json</code></p>"
    )


def _md_escape(s):
    return str(s).replace("|", "\\|").replace("\n", " ")


def strip_tags(s):
    """``s`` without its HTML tags, entities decoded (the plain text of a cell)."""
    return html.unescape(re.sub(r"<[^>]+>", "", str(s)))


def _md_table(t, latex_cols=None):
    lines = ["| " + " | ".join(_md_escape(h) for h in t.header) + " |", "|" + "---|" * len(t.header)]
    for row in t.rows:
        cells = []
        for i, c in enumerate(row):
            if i in t.html_cols and latex_cols and i in latex_cols:
                cells.append(latex_cols[i](c))
            elif i in t.html_cols and str(c).lstrip().startswith("<math"):
                cells.append("(MathML in index.html)")
            elif i in t.html_cols:
                cells.append(_md_escape(strip_tags(c)))
            else:
                cells.append(_md_escape(c))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"*{t.caption}* Produced by `{t.source}`; data: `data/{t.name}.json`.")
    return "\n".join(lines)


def _headings(s):
    return [(b[1], b[2]) for b in s.blocks if isinstance(b, tuple) and b[0] == "heading"]


_TOP = '<a class="top" href="#top">&uarr; top</a>'


def render_html(sections, meta):
    """The self-contained page: sticky contents, one heading per section and sub-heading, figures in a grid."""
    nav = []
    for s in sections:
        subs = "".join(f'<li><a href="#{hid}">{html.escape(ht)}</a></li>' for hid, ht in _headings(s))
        nav.append(f'<li><a href="#{s.id}">{html.escape(s.title)}</a>' + (f"<ul>{subs}</ul>" if subs else "") + "</li>")
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8"><meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>{html.escape(meta['title'])}</title>",
        f"<style>{_CSS}</style></head><body>",
        '<div class="layout">',
        f'<nav class="toc"><details open><summary>Contents</summary><ul>{"".join(nav)}</ul></details></nav>',
        '<main id="top">',
        '<nav class="bar">' + " ".join(f'<a href="#{s.id}">{html.escape(s.title.split(" (")[0])}</a>' for s in sections)
        + ' <a href="#top">&uarr; top</a></nav>',
        f"<h1>{html.escape(meta['title'])}</h1>",
        f"<p>{html.escape(meta['subtitle'])}</p>",
        f'<p class="src">Built by <code>{html.escape(meta["command"])}</code>; workbench {html.escape(meta["version"])}.</p>',
    ]
    for s in sections:
        parts.append(f'<section id="{s.id}"><h2>{html.escape(s.title)}{_TOP}</h2>')
        if s.intro:
            parts.append(f"<p>{html.escape(s.intro)}</p>")
        figs = []

        def flush():
            if figs:
                parts.append('<div class="figs">' + "".join(figs) + "</div>")
                figs.clear()

        for b in s.blocks:
            if isinstance(b, Figure):
                data = base64.b64encode(b.png).decode()
                figs.append(
                    f'<figure id="fig-{html.escape(b.name)}"><img alt="{html.escape(b.caption)}" src="data:{b.mime};base64,{data}">'
                    f"<figcaption>{html.escape(b.caption)} Produced by <code>{html.escape(b.source)}</code>.</figcaption></figure>"
                )
                continue
            flush()
            if isinstance(b, Table):
                parts.append(_html_table(b))
            elif isinstance(b, tuple) and b[0] == "math":
                parts.append(f'<div class="math">{b[1]}</div>')
            elif isinstance(b, tuple) and b[0] == "heading":
                parts.append(f'<h3 id="{html.escape(b[1])}">{html.escape(b[2])}{_TOP}</h3>')
            elif isinstance(b, tuple) and b[0] == "html":
                parts.append(b[1])
            else:
                parts.append(f"<p>{html.escape(str(b))}</p>")
        flush()
        parts.append("</section>")
    parts.append("</main></div></body></html>")
    return "\n".join(parts)


def render_markdown(sections, meta):
    """The same content for a code host: figures as files, LaTeX for the mathematics."""
    out = [f"# {meta['title']}", "", meta["subtitle"], "", f"Built by `{meta['command']}`; workbench {meta['version']}.", ""]
    for s in sections:
        out.append(f"- [{s.title}](#{s.id})")
        out += [f"  - [{ht}](#{hid})" for hid, ht in _headings(s)]
    out.append("")
    top = "[↑ top](#top)"
    out.insert(0, '<a id="top"></a>')
    for s in sections:
        out += [f'<a id="{s.id}"></a>', f"## {s.title}", "", top, ""]
        if s.intro:
            out += [s.intro, ""]
        for b in s.blocks:
            if isinstance(b, Figure):
                out += [f"![{b.caption}](figures/{b.name})", "", f"*{b.caption}* Produced by `{b.source}`.", ""]
            elif isinstance(b, Table):
                out += [_md_table(b), ""]
            elif isinstance(b, tuple) and b[0] == "math":
                out += ["$$", b[2], "$$", ""]
            elif isinstance(b, tuple) and b[0] == "heading":
                out += [f'<a id="{b[1]}"></a>', f"### {b[2]}", "", top, ""]
            elif isinstance(b, tuple) and b[0] == "html":
                out += [b[2], ""]
            else:
                out += [str(b), ""]
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------
# building
