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


# ---------------------------------------------------------------------------
# The layout (issue 21, part 3): no import circles, no private names across modules,
# modules of a reviewable size; no old import paths (issue 28: they were never released).

#: Lines per module, at most (a few modules may be slightly above "about 600").
MAX_LINES = 650


def _module_name(path, root=ROOT):
    rel = path.relative_to(root).with_suffix("")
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


def _known_modules(core=CORE, root=ROOT):
    return {_module_name(f, root): f for f in core.rglob("*.py")}


def _dynamic_imports(tree, mod, is_pkg, known):
    """``[(module, line)]`` imported by name at run time: the constant argument of any
    ``import_module("...")`` call, and every string naming a known module inside a module-level
    ``__getattr__`` (lazy attributes) or in a module-level constant that ``__getattr__`` reads."""
    out = []

    def named(value):
        if not isinstance(value, str):
            return None
        if value.startswith("."):
            level = len(value) - len(value.lstrip("."))
            value = _resolve(mod, is_pkg, level, value.lstrip("."))
        return value if value in known else None

    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant):
            f = node.func
            fname = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", None)
            if fname == "import_module" and named(node.args[0].value):
                out.append((named(node.args[0].value), node.lineno))
    getattrs = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "__getattr__"]
    for g in getattrs:
        read = {n.id for n in ast.walk(g) if isinstance(n, ast.Name)}
        scopes = [g] + [n for n in tree.body if isinstance(n, (ast.Assign, ast.AnnAssign))
                        and any(isinstance(t, ast.Name) and t.id in read
                                for t in (n.targets if isinstance(n, ast.Assign) else [n.target]))]
        for scope in scopes:
            for n in ast.walk(scope):
                if isinstance(n, ast.Constant) and named(n.value):
                    out.append((named(n.value), n.lineno))
    return out


def imports_of(path, known, top_level_only=False, root=ROOT):
    """``[(target module, [names], line, private names)]`` of the workbench imports in ``path``.

    ``from X import a`` where ``X.a`` is itself a module counts as an import of ``X.a``.
    With ``top_level_only``, imports inside functions (lazy imports) are left out; otherwise
    the modules imported by name at run time count too (:func:`_dynamic_imports`: a lazy
    module-level ``__getattr__``, ``importlib.import_module("...")``).
    """
    src = path.read_text(encoding="utf-8")
    tree = ast.parse(src)
    mod, is_pkg = _module_name(path, root), _is_package(path)
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    out = []

    def canon(name):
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
    if not top_level_only:
        out += [(t, [], line, []) for t, line in _dynamic_imports(tree, mod, is_pkg, known)]
    return out


def test_no_private_names_across_modules():
    known = _known_modules()
    bad = []
    for name, f in sorted(known.items()):
        for target, _, line, private in imports_of(f, known):
            if private and target != name:
                bad.append(f"{f.relative_to(ROOT)}:{line}: imports {', '.join(private)} from {target}")
    assert not bad, "private names imported across modules (make them public where they live, or move them):\n" + "\n".join(bad)


def _graph(top_level_only, core=CORE, root=ROOT):
    known = _known_modules(core, root)
    g = {name: set() for name in known}
    for name, f in known.items():
        for target, _, _, _ in imports_of(f, known, top_level_only=top_level_only, root=root):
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


def test_the_circle_detector_sees_lazy_getattr_imports(tmp_path):
    """A circle closed only by a module-level ``__getattr__`` (``import_module`` of a name, or of a
    name kept in a module constant) is a circle: the shape of the old ``errors`` <-> ``io.output``."""
    pkg = tmp_path / "workbench"
    (pkg / "io").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "io" / "__init__.py").write_text("")
    (pkg / "io" / "output.py").write_text("from ..errors import WorkbenchError\n")
    errors = pkg / "errors.py"
    for body in ('def __getattr__(name):\n    import importlib\n    return importlib.import_module("workbench.io.output").x\n',
                 'LAZY = {"x": "workbench.io.output"}\n\n\ndef __getattr__(name):\n    import importlib\n'
                 '    return importlib.import_module(LAZY[name])\n',
                 'def __getattr__(name):\n    import importlib\n    return importlib.import_module(".io.output", __package__)\n'):
        errors.write_text("class WorkbenchError(Exception):\n    pass\n\n\n" + body)
        cyc = _cycles(_graph(top_level_only=False, core=pkg, root=tmp_path))
        assert cyc == [["workbench.errors", "workbench.io.output"]], (body, cyc)
    errors.write_text("class WorkbenchError(Exception):\n    pass\n")
    assert _cycles(_graph(top_level_only=False, core=pkg, root=tmp_path)) == []


def test_modules_are_a_reviewable_size():
    big = sorted((len(f.read_text(encoding="utf-8").splitlines()), f.relative_to(ROOT).as_posix()) for f in CORE.rglob("*.py"))
    over = [f"{p}: {n} lines" for n, p in big if n > MAX_LINES]
    assert not over, f"modules over {MAX_LINES} lines (split them by job):\n" + "\n".join(over)


def test_top_level_is_the_pipeline():
    """``workbench/`` holds subpackages named after the pipeline, and only two modules."""
    mods = sorted(p.name for p in CORE.glob("*.py"))
    assert mods == ["__init__.py", "errors.py"], mods
    for pkg in ("model", "components", "loop", "analysis", "claims", "codegen", "sim", "report", "cli", "io"):
        assert (CORE / pkg / "__init__.py").is_file(), pkg


#: Import paths of modules that sat at the top of ``workbench/`` before the subpackages (never
#: released, so not kept): each now fails, its module importable only from its subpackage.
OLD_PATHS = {"simulation": "sim.simulation", "sampled": "sim.sampled", "designs": "loop.designs",
             "closed_loop": "loop.closed_loop", "robots": "model.robots", "design": "analysis.observer_design",
             "codegen_step": "codegen.step", "files": "io.files", "output": "io.output", "check": "claims.run"}


def test_old_top_level_paths_are_gone():
    import importlib

    import pytest

    import workbench

    for old, new in OLD_PATHS.items():
        importlib.import_module(f"workbench.{new}")
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(f"workbench.{old}")
        assert not hasattr(workbench, old) or old in workbench.__all__, f"workbench.{old} still resolves"
    assert not (CORE / "compat.py").exists()
    assert callable(workbench.sweep) and workbench.sweep.__name__ == "workbench.sim.sweep"
    assert workbench.worst_case.__name__ == "workbench.sim.worst_case"


# ---------------------------------------------------------------------------
# No private attribute of another module's objects (issue 28 part 4): caches through
# ClosedLoop.cached / Design.cached, not ``cl._compiled`` or ``cl.__dict__.setdefault(...)``.

#: ``(file, attribute)``: private attributes of third-party objects read on purpose.
PRIVATE_ATTRIBUTE_ALLOWED = {
    # mujoco.MjModel / MjData: ``_address`` is the bindings' address of the C struct (mjModel*, mjData*),
    # the only way to hand them to the compiled C loop through ctypes (mujoco has no public accessor).
    ("workbench/sim/mujoco_loop.py", "_address"),
    # os._exit: the documented way for a forked child to end without running the parent's
    # cleanup (atexit, buffered output, the output folder's handlers); the drawing children of
    # workbench.sim.figure_pool.
    ("workbench/sim/figure_pool.py", "_exit"),
}


def _owned_attributes(tree):
    """Private attributes a module owns: defined in one of its class bodies (methods, class
    attributes, ``__slots__``) or assigned on ``self``/``cls`` in it."""
    own = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.ClassDef):
            for b in node.body:
                if isinstance(b, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    own.add(b.name)
                targets = b.targets if isinstance(b, ast.Assign) else [b.target] if isinstance(b, ast.AnnAssign) else []
                for t in targets:
                    if isinstance(t, ast.Name):
                        own.add(t.id)
                        if t.id == "__slots__":
                            try:
                                own.update(ast.literal_eval(b.value))
                            except ValueError:
                                pass
        if isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store) and _is_self(node.value):
            own.add(node.attr)
    return own


def _is_self(node):
    return isinstance(node, ast.Name) and node.id in ("self", "cls")


def _is_private(name):
    return isinstance(name, str) and name.startswith("_") and not name.startswith("__")


def private_attribute_uses(source, rel):
    """``["rel:line: expr", ...]``: ``<expr>._name`` (``<expr>`` not ``self``/``cls``) for a
    ``_name`` this module does not own, ``<expr>.__dict__``, and ``getattr``/``setattr``/
    ``hasattr``/``delattr(<expr>, "_name")``.

    An attribute owned here (:func:`_owned_attributes`) may be used on other objects of this
    module's classes (a class's own function, a sibling instance); what another module's
    object holds privately is read through its public API."""
    tree = ast.parse(source)
    own = _owned_attributes(tree)
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and not _is_self(node.value):
            if node.attr == "__dict__" or (_is_private(node.attr) and node.attr not in own):
                if (rel, node.attr) not in PRIVATE_ATTRIBUTE_ALLOWED:
                    bad.append(f"{rel}:{node.lineno}: {ast.unparse(node)}")
        elif (isinstance(node, ast.Call) and isinstance(node.func, ast.Name)
              and node.func.id in ("getattr", "setattr", "hasattr", "delattr") and len(node.args) >= 2
              and not _is_self(node.args[0]) and isinstance(node.args[1], ast.Constant)
              and _is_private(node.args[1].value) and node.args[1].value not in own):
            if (rel, node.args[1].value) not in PRIVATE_ATTRIBUTE_ALLOWED:
                bad.append(f"{rel}:{node.lineno}: {ast.unparse(node)}")
    return bad


def test_no_private_attributes_across_modules():
    bad = []
    for f in sorted(CORE.rglob("*.py")):
        rel = f.relative_to(ROOT).as_posix()
        bad += private_attribute_uses(f.read_text(encoding="utf-8"), rel)
    assert not bad, ("private attributes of another module's objects (use their public API, e.g. "
                     "ClosedLoop.cached / Design.cached):\n" + "\n".join(bad))


def test_private_attribute_allow_list_is_used():
    used = {(rel, a) for rel, a in PRIVATE_ATTRIBUTE_ALLOWED
            if (ROOT / rel).is_file() and re.search(rf"\.{a}\b", (ROOT / rel).read_text(encoding="utf-8"))}
    assert used == PRIVATE_ATTRIBUTE_ALLOWED, f"allow-list entries no longer needed: {PRIVATE_ATTRIBUTE_ALLOWED - used}"


def test_the_private_attribute_detector_is_not_vacuous():
    src = """class A:
    _kind = 1

    def __init__(self):
        self._x = 0

    def same(self, other):
        return other._x + other._kind + self._y


def f(cl, design):
    cl._compiled = 1
    y = design._cl
    d = cl.__dict__.setdefault("_runners", {})
    z = getattr(cl, "_sampled", None)
    w = getattr(cl, "_x", None)
    return A()._x, self.__dict__
"""
    got = sorted((int(b.split(":")[1]) for b in private_attribute_uses(src, "x.py")))
    assert got == [12, 13, 14, 15], got
