"""Run by the first, hidden cell of every executed guide page (docs/guide/*.md).

myst-nb executes a page in a temporary folder (``nb_execution_in_temp``). This links the
repository's ``derivations/``, ``urdf/``, ``reports/`` and ``bench/`` into it, so that the snippets read the example files
by the paths a reader types at the repository's root, while everything they write stays in the
temporary folder.

It also replaces IPython's ``%%bash`` cell magic by one that prints the command's whole output
at once: the stock magic streams it in chunks, and myst-nb's stream merging
(``nb_merge_streams``) strips and re-joins chunks with newlines, which breaks lines. As with the
stock magic, a non-zero exit status raises, so a failing command fails the documentation build.
"""
import os
import pathlib
import subprocess
import sys

import workbench
from IPython.core.magic import register_cell_magic

_ROOT = pathlib.Path(workbench.__file__).resolve().parents[1]
for _name in ("derivations", "urdf", "reports", "bench"):
    if not os.path.exists(_name):
        os.symlink(_ROOT / _name, _name)


@register_cell_magic
def bash(line, cell):
    """Run the cell with ``bash -e``; print its stdout, then its stderr; raise on failure."""
    r = subprocess.run(["bash", "-e", "-c", cell], capture_output=True, text=True)
    if r.stdout:
        print(r.stdout, end="", flush=True)
    if r.stderr:
        print(r.stderr, end="", file=sys.stderr, flush=True)
    if r.returncode:
        raise subprocess.CalledProcessError(r.returncode, cell)
