"""Architecture: the core package ``workbench/`` names no study.

A study (``derivations/<name>/``) is a client of the public API; the core's code, defaults,
messages, comments and docstrings are generic. A literature reference may stay only inside a
numpydoc ``References`` section of a docstring (a ``References`` line underlined by dashes,
up to the next section header or the end of the docstring).
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CORE = ROOT / "workbench"

#: "thesis", "Thesis_arm", "khan2015", ... but not "hypothesis".
PATTERN = re.compile(r"(?<![a-z])(thesis|khan)", re.IGNORECASE)

#: Files exempt from the check: none (the check covers the whole core).
ALLOWED = set()


def _is_header(lines, i):
    return i + 1 < len(lines) and lines[i].strip() and set(lines[i + 1].strip()) == {"-"} and len(lines[i + 1].strip()) >= 3


def reference_lines(source):
    """1-based line numbers inside a ``References`` section of some docstring of ``source``."""
    lines = source.splitlines()
    tree = ast.parse(source)
    out = set()
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)):
            continue
        body = getattr(node, "body", [])
        if not body or not isinstance(body[0], ast.Expr) or not isinstance(getattr(body[0], "value", None), ast.Constant):
            continue
        if not isinstance(body[0].value.value, str):
            continue
        first, last = body[0].lineno, body[0].end_lineno  # 1-based, inclusive
        inside = False
        for i in range(first - 1, last):
            if _is_header(lines, i):
                inside = lines[i].strip() == "References"
            if inside:
                out.add(i + 1)
    return out


def offenders(source, rel):
    """``["rel:line: text", ...]`` for every mention outside a References section."""
    allowed = reference_lines(source)
    return [
        f"{rel}:{k}: {line.strip()}"
        for k, line in enumerate(source.splitlines(), start=1)
        if PATTERN.search(line) and k not in allowed
    ]


def test_core_names_no_study():
    files = sorted(CORE.rglob("*.py"))
    assert len(files) > 20, f"found only {len(files)} files under {CORE.name}/"
    bad = []
    for f in files:
        rel = f.relative_to(ROOT).as_posix()
        if rel in ALLOWED:
            continue
        bad += offenders(f.read_text(encoding="utf-8"), rel)
    assert not bad, "the core package names a study outside a References section:\n" + "\n".join(bad)


def test_allow_list_names_existing_files():
    missing = sorted(rel for rel in ALLOWED if not (ROOT / rel).is_file())
    assert not missing, f"allow-list entries without a file (remove them): {missing}"


def test_the_detector_is_not_vacuous():
    src = '''"""Module about a Khan (2015) result.

References
----------
M. A. R. Khan, MSc thesis, KFUPM, 2015.

Notes
-----
the thesis arm
"""
THESIS_G = 9.8  # ok?


def f():
    """Doc.

    References
    ----------
    Khan 2015 (allowed here).
    """
    return "thesis-arm"  # a hypothesis is fine
'''
    got = [o.split(":")[1] for o in offenders(src, "x.py")]
    assert got == ["1", "9", "11", "21"], got


def test_model_modules_keep_their_old_names():
    """``workbench.model`` holds the model layer; the old flat names are the same module objects."""
    import importlib

    for name in ("robots", "spatial", "dynamics", "symbolic", "regressor", "properties", "closed_form", "point_masses"):
        assert importlib.import_module(f"workbench.{name}") is importlib.import_module(f"workbench.model.{name}"), name
    assert not any((CORE / f"{n}.py").exists() for n in ("robots", "dynamics", "symbolic")), "model modules at top level"
