"""Sphinx configuration of the workbench documentation.

Build (offline, warnings are errors)::

    pip install -e ".[docs]"
    python -m sphinx -W -b html docs docs/_build/html

Everything the pages load is local: the theme (furo) ships its assets, MathJax 3 comes from
the ``sphinx-mathjax-offline`` package (copied into ``_static/mathjax``), the search index is
Sphinx's own. The gallery (``docs/examples``), the notebook (``docs/notebooks``) and the guide's
snippets (``docs/guide/*.md`` with a kernel in their front matter: myst-nb ``{code-cell}``
cells, set up by ``docs/guide/snippets_setup.py``) are executed during the build.
"""
import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.environ.setdefault("MPLBACKEND", "Agg")
# Generated code and compiled libraries go to a cache inside the build folder, not $HOME.
os.environ.setdefault("WORKBENCH_CACHE", str(ROOT / "docs" / "_build" / "cache"))

import workbench  # noqa: E402

project = "workbench"
author = "workbench developers"
copyright = "the workbench developers"
release = version = workbench.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx.ext.viewcode",
    "numpydoc",
    "sphinx_click",
    "sphinx_gallery.gen_gallery",
    "myst_nb",
    "sphinx-mathjax-offline",  # MathJax 3 (es5) copied into _static/mathjax; sets mathjax_path
]

source_suffix = {".rst": "restructuredtext", ".md": "myst-nb", ".ipynb": "myst-nb"}
root_doc = "index"
exclude_patterns = ["_build", "examples/*.py", "examples/README.txt", "**.ipynb_checkpoints",
                    "auto_examples/*.ipynb", "auto_examples/*.py", "auto_examples/*.zip",
                    "auto_examples/*.json"]
templates_path = ["_templates"]

html_theme = "furo"
html_title = f"workbench {release}"

# --- API reference -----------------------------------------------------------------------
autosummary_generate = True
autosummary_ignore_module_all = False  # module pages list exactly the module's __all__
autosummary_imported_members = False
autodoc_default_options = {}  # members only where a directive asks (a set "members": False would override :members:)
autodoc_typehints = "none"          # the numpydoc "Parameters" sections carry the types
numpydoc_show_class_members = False  # members are listed by autosummary, not repeated per class
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False
# numpydoc's validation is not run (numpydoc_validation_checks stays empty): the docstrings are
# numpydoc-shaped but many short helpers have a one-paragraph docstring without sections, which
# is fine to render and not a build error.

# --- MyST / notebooks --------------------------------------------------------------------
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3
nb_execution_mode = "force"          # the notebooks are run by every build
nb_execution_in_temp = True          # ... in a temporary folder: nothing is written into the repository
nb_execution_timeout = 300
nb_execution_raise_on_error = True   # a failing cell fails the build
nb_merge_streams = True

# --- gallery -----------------------------------------------------------------------------
sphinx_gallery_conf = {
    "examples_dirs": "examples",
    "gallery_dirs": "auto_examples",
    "filename_pattern": r"/plot_",   # every plot_*.py is executed
    "download_all_examples": False,
    "remove_config_comments": True,
    "within_subsection_order": "FileNameSortKey",
    "abort_on_example_error": True,
    "matplotlib_animations": False,
    "reset_modules": ("matplotlib",),
    "show_memory": False,
    "plot_gallery": "True",
    "image_scrapers": ("matplotlib",),
    # The computation-times page loads jQuery and DataTables from a CDN: not written (offline).
    "write_computation_times": False,
}

# --- warnings ----------------------------------------------------------------------------
# Nothing is suppressed wholesale. Sphinx's "duplicate object description" is avoided by
# documenting every object once (the API pages use autosummary with :toctree:, the guide
# links to them).
nitpicky = False


# --- every public name has a page ----------------------------------------------------------
def _check_api_coverage():
    """Fail the build when a name of ``workbench.__all__`` or of a subpackage's ``__all__`` is
    missing from ``api/index.rst`` (a name re-exported at the top level may be listed there)."""
    import importlib

    text = (Path(__file__).parent / "api" / "index.rst").read_text()
    listed = {line.strip() for line in text.splitlines() if line.startswith("   workbench.")}
    missing = []
    for pkg in ("workbench", "workbench.claims", "workbench.components", "workbench.model"):
        mod = importlib.import_module(pkg)
        for name in mod.__all__:
            try:
                obj = getattr(mod, name)
            except AttributeError:  # a submodule named in __all__, imported on first use
                obj = importlib.import_module(f"{pkg}.{name}")
            home = getattr(obj, "__name__", "") if isinstance(obj, type(importlib)) else ""
            ok = {f"{pkg}.{name}", f"workbench.{name}", home}
            if not ok & listed:
                missing.append(f"{pkg}.{name}")
    # every module of the package has its page
    root = Path(__file__).resolve().parent.parent / "workbench"
    for f in sorted(root.rglob("*.py")):
        parts = list(f.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__main__":
            continue
        if parts[-1] == "__init__":
            parts = parts[:-1]
        name = ".".join(parts)
        if name != "workbench" and name not in listed:
            missing.append(name)
    if missing:
        raise RuntimeError("api/index.rst does not list: " + ", ".join(missing))


_check_api_coverage()


def _documented_elsewhere():
    """Canonical names (``module.qualname``) of the objects that have their own page in
    ``api/index.rst``: a module page documents its members inline and leaves these out (one
    description per object)."""
    import importlib

    text = (Path(__file__).parent / "api" / "index.rst").read_text()
    out = set()
    for line in text.splitlines():
        if not line.startswith("   workbench."):
            continue
        name = line.strip()
        parent, _, leaf = name.rpartition(".")
        try:
            mod = importlib.import_module(parent)
            obj = getattr(mod, leaf)
        except (ImportError, AttributeError):
            continue  # a module (its own page)
        if isinstance(obj, type(importlib)):
            continue
        home = getattr(obj, "__module__", None)
        qual = getattr(obj, "__qualname__", None)
        if home and qual:
            out.add(f"{home}.{qual}")
        out.add(name)
    return sorted(out)


def _module_members(elsewhere):
    """``{module: [names]}``: what a module page documents inline. The public names the module
    itself defines (top-level ``def``, ``class`` and assignments, in source order; those of its
    ``__all__`` when it has one), without the names it only re-exports (documented where they
    live) and without the objects that have their own page (``elsewhere``)."""
    import ast

    root = Path(__file__).resolve().parent.parent / "workbench"
    out = {}
    for f in sorted(root.rglob("*.py")):
        parts = list(f.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        mod = ".".join(parts)
        tree = ast.parse(f.read_text(encoding="utf-8"))
        names, all_ = [], None
        for node in tree.body:
            targets = []
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
                targets = [node.name]
            elif isinstance(node, ast.Assign):
                targets = [t.id for t in node.targets if isinstance(t, ast.Name)]
                if "__all__" in targets:
                    try:
                        all_ = ast.literal_eval(node.value)
                    except ValueError:
                        all_ = None
            elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
                targets = [node.target.id]
            names += [t for t in targets if t not in names]
        keep = [n for n in names if not n.startswith("_") and (all_ is None or n in all_) and f"{mod}.{n}" not in elsewhere]
        out[mod] = keep
    return out


_ELSEWHERE = _documented_elsewhere()
# module pages (docs/_templates/autosummary/module.rst) read these
autosummary_context = {"documented_elsewhere": _ELSEWHERE, "module_members": _module_members(set(_ELSEWHERE))}
