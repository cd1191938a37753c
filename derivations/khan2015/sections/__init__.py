"""The sections of the khan2015 report, one module per section of the page.

``report_sections.py`` (the study's entry for ``workbench report``) declares their order and
imports one builder ``<name>_section(quick=...)`` from each module here:

- :mod:`.audit` -- "Verdicts at a glance" (``summary``) and "The audit" (``audit``);
- :mod:`.model` -- "The model (chapter 3)";
- :mod:`.stability` -- "Stability analysis (observers)";
- :mod:`.codegen` -- "Generated code";
- :mod:`.simulations` -- "Simulations (chapter 5)";
- :mod:`.rates` -- "Running the observers at a real rate";
- :mod:`.reproduction` -- "What reproduces the thesis's figures";
- :mod:`.synchronization` -- "Synchronization (chapter 6)";
- :mod:`.performance` -- "Performance";
- :mod:`.common` -- the thesis's figure values and the ratio band the sections share.

What is not about the thesis (claims tables, typeset statements, figure bytes, table cells)
is in the library: :mod:`workbench.report.claims_table`, :mod:`workbench.report.statements`,
:mod:`workbench.report.blocks`.
"""
