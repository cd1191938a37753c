"""FMI 2.0 FMUs of a design's controller and plant: :func:`export_fmu` (``workbench fmu``).

See :mod:`workbench.fmu.export` (what the two FMUs hold and how they time their steps) and
:mod:`workbench.fmu.model_description` (the one variable table behind ``modelDescription.xml``
and ``config.h``). The C glue and model files are in ``workbench/fmu/c/``.
"""
from .export import export_fmu

__all__ = ["export_fmu"]
