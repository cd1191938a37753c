"""Reports: the offline study report, a design's report, a robot's derivation, notebook displays.

- :mod:`.render`: sections, figures and tables rendered to HTML and Markdown;
- :mod:`.blocks`, :mod:`.claims_table`, :mod:`.statements`: pieces a study's sections are built from
  (figure bytes, table cells, claims tables, claim statements as mathematics);
- :mod:`.document`: a study's report, built now, written and compared (``--check``);
- :mod:`.command`: ``workbench report``;
- :mod:`.design`: ``workbench report --design FILE``;
- :mod:`.derive`: ``workbench derive``, the derivation of one robot;
- :mod:`.display`: the HTML and LaTeX the objects show in Jupyter.

``workbench.report`` was a module before this package: its public names stay importable from here.
"""
from .document import (
    Figure,
    Section,
    Table,
    build_report,
    compare_reports,
    default_study,
    render_html,
    render_markdown,
    study_module,
    write_report,
)
from .command import report_command

__all__ = ["build_report", "write_report", "compare_reports", "report_command", "render_html", "render_markdown", "Section", "Figure", "Table", "default_study", "study_module"]
