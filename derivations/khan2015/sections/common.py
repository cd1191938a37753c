"""What several sections of the khan2015 report share: the repository root and the values read off
the thesis's figures, with the band outside which a computed / thesis ratio is flagged."""
from __future__ import annotations

from workbench.io.files import project_root
from workbench.report.blocks import ratio_cell

__all__ = ["ROOT", "THESIS_VALUES", "RATIO_BAND", "thesis_values", "thesis_ratio"]

ROOT = project_root()
#: Where the values read off the thesis's figures live (with the figure each is read from).
THESIS_VALUES = "derivations/khan2015/thesis_values.toml"
#: A computed / thesis ratio outside this band is flagged and linked to its explanation.
RATIO_BAND = (0.8, 1.25)


def thesis_values():
    """The values read off the thesis figures (``derivations/khan2015/thesis_values.toml``)."""
    import tomllib

    return tomllib.loads((ROOT / THESIS_VALUES).read_text())


def thesis_ratio(ours, ref, anchor):
    """``(html, css class)`` of ``ours / ref``, flagged and linked to ``anchor`` outside :data:`RATIO_BAND`
    (:func:`workbench.report.blocks.ratio_cell`)."""
    return ratio_cell(ours, ref, anchor, RATIO_BAND)
