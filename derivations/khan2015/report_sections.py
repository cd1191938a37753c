"""The sections of ``workbench report`` for this study (the entry :mod:`workbench.report.document` loads).

The report's protocol: :data:`SECTION_NAMES` (build order), :data:`ORDER` (page order),
:data:`META` (title, subtitle), :data:`PROGRESS_SECTIONS` and one ``<name>_section(quick=...)``
per section, each built from computations run now and returning a
:class:`~workbench.report.Section`. The builders live in :mod:`.sections`, one module per
section: model, audit (and the summary), stability, generated code, simulations, rates (the
observers at a real rate: :mod:`.deployment`), reproduction, synchronization, performance.
"""
from __future__ import annotations

from workbench.report.statements import pretty_statement

from .sections.audit import QUICK_CLAIMS, THEOREMS, audit_pairs, audit_section, summary_section
from .sections.codegen import codegen_section
from .sections.common import RATIO_BAND, THESIS_VALUES, thesis_values
from .sections.model import model_section
from .sections.performance import performance_section
from .sections.rates import rates_section
from .sections.reproduction import reproduction_section
from .sections.robustness import robustness_section
from .sections.simulations import simulations_section
from .sections.stability import stability_section
from .sections.synchronization import synchronization_section

__all__ = [
    "SECTION_NAMES",
    "ORDER",
    "META",
    "PROGRESS_SECTIONS",
    "summary_section",
    "model_section",
    "audit_section",
    "stability_section",
    "codegen_section",
    "simulations_section",
    "rates_section",
    "reproduction_section",
    "synchronization_section",
    "robustness_section",
    "performance_section",
    "audit_pairs",
    "pretty_statement",
    "thesis_values",
    "QUICK_CLAIMS",
    "THEOREMS",
    "RATIO_BAND",
    "THESIS_VALUES",
]

#: Sections whose builders take ``progress(fraction, label)``.
PROGRESS_SECTIONS = ("audit", "simulations")

#: Section builders in build order (the summary is built last: it reads the audit's verdicts),
#: and the order on the page; the report's title (the study protocol of workbench.report).
SECTION_NAMES = ("audit", "model", "stability", "codegen", "simulations", "rates", "reproduction", "synchronization",
                 "robustness", "performance", "summary")
ORDER = ("summary", "model", "audit", "stability", "codegen", "simulations", "rates", "reproduction", "synchronization",
         "robustness", "performance")
META = {
    "title": "Khan (2015), audited: derivations, verdicts, generated code and simulations",
    "subtitle": "M. A. R. Khan, Observer based robust adaptive tracking for uncertain robot manipulators with "
    "external force disturbance rejection, MSc thesis, KFUPM, 2015 — every verdict below was computed by the workbench.",
}
