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


# ---------------------------------------------------------------------------
# The layout (issue 21, part 3): no import circles, no private names across modules,
# modules of a reviewable size, every old import path an alias of the moved module.

#: Lines per module, at most (a few modules may be slightly above "about 600").
MAX_LINES = 650


def _module_name(path):
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _is_package(path):
    return path.name == "__init__.py"


def _resolve(modname, is_pkg, level, target):
    """Absolute name of ``from <level dots><target> import ...`` inside ``modname``."""
    if level == 0:
        return target
    base = modname.split(".") if is_pkg else modname.split(".")[:-1]
    base = base[: len(base) - (level - 1)] if level > 1 else base
    return ".".join(base + ([target] if target else []))


def _known_modules():
    return {_module_name(f): f for f in CORE.rglob("*.py")}


def imports_of(path, known, top_level_only=False):
    """``[(target module, [names], line, private names)]`` of the workbench imports in ``path``.

    ``from X import a`` where ``X.a`` is itself a module counts as an import of ``X.a``.
    With ``top_level_only``, imports inside functions (lazy imports) are left out.
    """
    from workbench.compat import MOVED

    src = path.read_text(encoding="utf-8")
    tree = ast.parse(src)
    mod, is_pkg = _module_name(path), _is_package(path)
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    out = []

    def canon(name):
        parts = name.split(".")
        if len(parts) >= 2 and parts[0] == "workbench" and parts[1] in MOVED:
            return ".".join(["workbench"] + MOVED[parts[1]].split(".") + parts[2:])
        return name

    for node in nodes:
        if isinstance(node, ast.ImportFrom):
            target = canon(_resolve(mod, is_pkg, node.level, node.module or ""))
            if not target.startswith("workbench"):
                continue
            names = [a.name for a in node.names]
            for nm in names:
                sub = canon(f"{target}.{nm}")
                if sub in known:
                    out.append((sub, [], node.lineno, []))
            plain = [nm for nm in names if canon(f"{target}.{nm}") not in known]
            if target in known and (plain or not names):
                out.append((target, plain, node.lineno, [nm for nm in plain if nm.startswith("_") and not nm.startswith("__")]))
        elif isinstance(node, ast.Import):
            for a in node.names:
                t = canon(a.name)
                if t in known:
                    out.append((t, [], node.lineno, []))
    return out


def test_no_private_names_across_modules():
    known = _known_modules()
    bad = []
    for name, f in sorted(known.items()):
        for target, _, line, private in imports_of(f, known):
            if private and target != name:
                bad.append(f"{f.relative_to(ROOT)}:{line}: imports {', '.join(private)} from {target}")
    assert not bad, "private names imported across modules (make them public where they live, or move them):\n" + "\n".join(bad)


def _graph(top_level_only):
    known = _known_modules()
    g = {name: set() for name in known}
    for name, f in known.items():
        for target, _, _, _ in imports_of(f, known, top_level_only=top_level_only):
            if target != name and not name.startswith(target + ".") :
                g[name].add(target)
    return g


def _cycles(g):
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    import sys

    sys.setrecursionlimit(10000)

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in g[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles_between_modules():
    """No circle among the modules' imports, lazy (in-function) imports included.

    A package's ``__init__`` re-exporting its own modules is not a circle: edges from a
    module to the package that contains it are left out."""
    cyc = _cycles(_graph(top_level_only=False))
    assert not cyc, "import circles:\n" + "\n".join(" <-> ".join(c) for c in cyc)


def test_the_circle_detector_finds_a_circle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert _cycles(g) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_modules_are_a_reviewable_size():
    big = sorted((len(f.read_text(encoding="utf-8").splitlines()), f.relative_to(ROOT).as_posix()) for f in CORE.rglob("*.py"))
    over = [f"{p}: {n} lines" for n, p in big if n > MAX_LINES]
    assert not over, f"modules over {MAX_LINES} lines (split them by job):\n" + "\n".join(over)


def test_top_level_is_the_pipeline():
    """``workbench/`` holds subpackages named after the pipeline, and only a few modules."""
    mods = sorted(p.name for p in CORE.glob("*.py"))
    assert mods == ["__init__.py", "compat.py", "errors.py"], mods
    for pkg in ("model", "components", "loop", "analysis", "claims", "codegen", "sim", "report", "cli", "io"):
        assert (CORE / pkg / "__init__.py").is_file(), pkg


def test_every_old_path_is_the_moved_module():
    import importlib

    from workbench.compat import MOVED

    for old, new in MOVED.items():
        a = importlib.import_module(f"workbench.{old}")
        b = importlib.import_module(f"workbench.{new}")
        assert a is b, f"workbench.{old} is not workbench.{new}"
        assert not (CORE / f"{old}.py").exists(), f"workbench/{old}.py still exists next to its alias"
