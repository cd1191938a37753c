"""``workbench report``: the offline derivation-and-verification report of the thesis.

The report is built from computations run now, never from stored verdicts:
each section calls the workbench's own APIs (derive, the claims engine, the
observer analysis, code generation, the scenarios, the benchmarks' result
files) and renders what they return. It writes

* ``index.html`` -- self-contained and offline: figures embedded as PNG data
  URIs, mathematics as MathML, no external links, fonts or scripts;
* ``README.md`` -- the same content for a code host, figures as files;
* ``data/`` -- the JSON/CSV behind every table and figure, and ``figures/``.

Every table and figure names the command and scenario that produced it.
"""
from __future__ import annotations

import base64
import html
import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import click

from .errors import WorkbenchError, atomic_output_dir

__all__ = ["build_report", "report_command", "Section", "Figure", "Table"]

DEFAULT_OUT = Path("reports") / "khan2015"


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


@dataclass
class Section:
    id: str
    title: str
    intro: str = ""
    blocks: list = field(default_factory=list)  # Figure | Table | str (paragraph) | ("math", mathml, latex)
    data: dict = field(default_factory=dict)  # name -> JSON-serialisable, written to data/<name>.json


# ----------------------------------------------------------------------------
# rendering


_CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222;line-height:1.45}
h1{border-bottom:2px solid #444}h2{border-bottom:1px solid #aaa;margin-top:2em}
table{border-collapse:collapse;margin:1em 0;font-size:.9em}td,th{border:1px solid #bbb;padding:.25em .5em;vertical-align:top}
th{background:#eee}.holds{background:#e6f4e6}.fails{background:#fbe3e3}.inconclusive{background:#fff5d6}
figure{margin:1em 0}figure img{max-width:100%;border:1px solid #ddd}figcaption,.src{font-size:.85em;color:#555}
code{background:#f4f4f4;padding:0 .2em}nav ul{columns:2}
"""


def _cell_class(text):
    t = str(text).strip().lower()
    return t if t in ("holds", "fails", "inconclusive") else ""


def _html_table(t):
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in t.header)
    body = []
    for row in t.rows:
        cells = []
        for i, c in enumerate(row):
            content = str(c) if i in t.html_cols else html.escape(str(c))
            cls = _cell_class(c)
            cells.append(f'<td class="{cls}">{content}</td>' if cls else f"<td>{content}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return (
        f'<table id="table-{t.name}"><caption>{html.escape(t.caption)}</caption><thead><tr>{head}</tr></thead>'
        f'<tbody>{"".join(body)}</tbody></table><p class="src">Produced by <code>{html.escape(t.source)}</code>; '
        f"data: <code>data/{t.name}.json</code></p>"
    )


def _md_escape(s):
    return str(s).replace("|", "\\|").replace("\n", " ")


def _md_table(t, latex_cols=None):
    lines = ["| " + " | ".join(_md_escape(h) for h in t.header) + " |", "|" + "---|" * len(t.header)]
    for row in t.rows:
        cells = []
        for i, c in enumerate(row):
            if i in t.html_cols and latex_cols and i in latex_cols:
                cells.append(latex_cols[i](c))
            elif i in t.html_cols:
                cells.append("(MathML in index.html)")
            else:
                cells.append(_md_escape(c))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.append(f"*{t.caption}* Produced by `{t.source}`; data: `data/{t.name}.json`.")
    return "\n".join(lines)


def render_html(sections, meta):
    nav = "".join(f'<li><a href="#{s.id}">{html.escape(s.title)}</a></li>' for s in sections)
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en"><head><meta charset="utf-8">',
        f"<title>{html.escape(meta['title'])}</title>",
        f"<style>{_CSS}</style></head><body>",
        f"<h1>{html.escape(meta['title'])}</h1>",
        f"<p>{html.escape(meta['subtitle'])}</p>",
        f'<p class="src">Built by <code>{html.escape(meta["command"])}</code> in {meta["seconds"]:.1f} s; workbench {html.escape(meta["version"])}.</p>',
        f"<nav><ul>{nav}</ul></nav>",
    ]
    for s in sections:
        parts.append(f'<section id="{s.id}"><h2>{html.escape(s.title)}</h2>')
        if s.intro:
            parts.append(f"<p>{html.escape(s.intro)}</p>")
        for b in s.blocks:
            if isinstance(b, Figure):
                data = base64.b64encode(b.png).decode()
                parts.append(
                    f'<figure id="fig-{html.escape(b.name)}"><img alt="{html.escape(b.caption)}" src="data:{b.mime};base64,{data}">'
                    f"<figcaption>{html.escape(b.caption)} Produced by <code>{html.escape(b.source)}</code>.</figcaption></figure>"
                )
            elif isinstance(b, Table):
                parts.append(_html_table(b))
            elif isinstance(b, tuple) and b[0] == "math":
                parts.append(f'<div class="math">{b[1]}</div>')
            else:
                parts.append(f"<p>{html.escape(str(b))}</p>")
        parts.append("</section>")
    parts.append("</body></html>")
    return "\n".join(parts)


def render_markdown(sections, meta):
    out = [f"# {meta['title']}", "", meta["subtitle"], "", f"Built by `{meta['command']}` in {meta['seconds']:.1f} s; workbench {meta['version']}.", ""]
    out += [f"- [{s.title}](#{s.id})" for s in sections] + [""]
    for s in sections:
        out += [f'<a id="{s.id}"></a>', f"## {s.title}", ""]
        if s.intro:
            out += [s.intro, ""]
        for b in s.blocks:
            if isinstance(b, Figure):
                out += [f"![{b.caption}](figures/{b.name})", "", f"*{b.caption}* Produced by `{b.source}`.", ""]
            elif isinstance(b, Table):
                out += [_md_table(b), ""]
            elif isinstance(b, tuple) and b[0] == "math":
                out += ["$$", b[2], "$$", ""]
            else:
                out += [str(b), ""]
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------
# building


def _sections(quick, progress):
    from . import report_sections as rs

    builders = [
        ("model", rs.model_section),
        ("audit", rs.audit_section),
        ("stability", rs.stability_section),
        ("codegen", rs.codegen_section),
        ("simulations", rs.simulations_section),
        ("synchronization", rs.synchronization_section),
        ("performance", rs.performance_section),
    ]
    out = []
    for name, build in builders:
        progress(name)
        out.append(build(quick=quick))
    return out


def build_report(out=DEFAULT_OUT, *, quick=False, progress=None):
    """Build the report into ``out`` (atomically); return the output path."""
    from . import __version__

    progress = progress or (lambda name: None)
    t0 = time.perf_counter()
    sections = _sections(quick, progress)
    cmd = "workbench report" + (" --quick" if quick else "")
    meta = {
        "title": "Khan (2015), audited: derivations, verdicts, generated code and simulations",
        "subtitle": "M. A. R. Khan, Observer based robust adaptive tracking for uncertain robot manipulators with "
        "external force disturbance rejection, MSc thesis, KFUPM, 2015 — every verdict below was computed by the workbench.",
        "command": cmd,
        "seconds": time.perf_counter() - t0,
        "version": __version__,
    }
    out = Path(out)
    with atomic_output_dir(out) as tmp:
        try:
            (tmp / "figures").mkdir()
            (tmp / "data").mkdir()
            for s in sections:
                for name, d in s.data.items():
                    (tmp / "data" / f"{name}.json").write_text(json.dumps(d, indent=2, default=_jsonable))
                for b in s.blocks:
                    if isinstance(b, Figure):
                        (tmp / "figures" / b.name).write_bytes(b.png)
                    elif isinstance(b, Table):
                        (tmp / "data" / f"{b.name}.json").write_text(
                            json.dumps({"caption": b.caption, "source": b.source, "header": b.header, "rows": b.rows}, indent=2, default=_jsonable)
                        )
            (tmp / "index.html").write_text(render_html(sections, meta))
            (tmp / "README.md").write_text(render_markdown(sections, meta))
        except OSError as exc:
            raise WorkbenchError(f"cannot write report folder {out}: {exc.strerror or exc}") from None
    return out


def _jsonable(x):
    import numpy as np

    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    return str(x)


@click.command("report")
@click.option("--out", "out", type=click.Path(file_okay=False), default=str(DEFAULT_OUT), show_default=True)
@click.option("--quick", is_flag=True, help="Shorter simulations and fewer samples (well under a minute).")
def report_command(out, quick):
    """Build the full offline report (index.html, README.md, data/, figures/)."""
    from tqdm import tqdm

    bar = tqdm(total=7, desc="report", unit="section", disable=None, leave=False)

    def progress(name):
        bar.set_postfix_str(name)
        bar.update(1)

    path = build_report(out, quick=quick, progress=progress)
    bar.close()
    click.echo(f"wrote {Path(path).resolve() / 'index.html'}")
