"""The studies under derivations/ read like clients of the library: short modules, and a report
entry whose sections are declared and built by the study's own modules.

(That the core package ``workbench/`` names no study is tests/test_architecture.py's
``test_core_names_no_study``.)
"""
from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DERIVATIONS = ROOT / "derivations"

#: Lines per study module, at most (issue 28: "every study module under ~450 lines").
STUDY_MAX_LINES = 460


def long_modules(folder, limit):
    """``["rel/path.py: N lines", ...]`` of the Python files under ``folder`` (any depth) over ``limit`` lines."""
    folder = Path(folder)
    return [f"{f.relative_to(folder).as_posix()}: {n} lines" for f in sorted(folder.rglob("*.py"))
            if (n := len(f.read_text(encoding="utf-8").splitlines())) > limit]


def test_study_modules_are_short():
    assert len(list(DERIVATIONS.rglob("*.py"))) > 10, "derivations/ holds almost no modules"
    over = long_modules(DERIVATIONS, STUDY_MAX_LINES)
    assert not over, f"study modules over {STUDY_MAX_LINES} lines (split them along their seams):\n" + "\n".join(over)


def test_the_line_check_sees_a_long_module(tmp_path):
    (tmp_path / "pkg").mkdir()
    (tmp_path / "pkg" / "long.py").write_text("x = 1\n" * 11)
    (tmp_path / "short.py").write_text("x = 1\n" * 10)
    assert long_modules(tmp_path, 10) == ["pkg/long.py: 11 lines"]


def test_every_declared_section_has_a_builder_in_the_sections_package():
    from workbench.report import study_module

    for entry in sorted(DERIVATIONS.glob("*/report_sections.py")):
        rs = study_module(entry.parent.name)
        assert set(rs.ORDER) == set(rs.SECTION_NAMES), entry
        assert set(rs.PROGRESS_SECTIONS) <= set(rs.SECTION_NAMES), entry
        for name in rs.SECTION_NAMES:
            build = getattr(rs, f"{name}_section")
            assert callable(build), (entry, name)
            if (entry.parent / "sections").is_dir():
                assert build.__module__.split(".")[-2] == "sections", (entry, name, build.__module__)
