"""The user guide's snippets are executed or tested (docs/guide/*.md).

- Python snippets are myst-nb ``{code-cell}`` cells, executed by every documentation build
  (``nb_execution_mode = "force"``, a failing cell fails the build): a page may not show a plain
  ```` ```python ```` block, which nothing would run, and a page with cells declares its kernel.
- Command lines in ```` ```console ```` / ```` ```bash ```` blocks are checked here: each is valid
  shell (``bash -n``) and each ``workbench ...`` line parses with the real CLI (its subcommand,
  options, choices and required options), without running it.
- Each page runs at least one snippet and keeps the prose above its "Reference" section in
  paragraphs of at most 100 words.
"""
import re
import shlex
import subprocess
from pathlib import Path

import click
import pytest

from workbench.cli.main import cli

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "guide"
PAGES = sorted(GUIDE.glob("*.md"))
FENCE = re.compile(r"^(```+)\s*(\{code-cell\}|[A-Za-z0-9_-]*)[^\n]*\n(.*?)^\1\s*$", re.S | re.M)


def _blocks(page):
    return [(m.group(2), m.group(3)) for m in FENCE.finditer(page.read_text(encoding="utf-8"))]


def _command_lines(page):
    """Shell command lines of a page's console and bash blocks (continuations joined)."""
    out = []
    for lang, body in _blocks(page):
        if lang not in ("console", "bash", "sh", "shell"):
            continue
        text = body.replace("\\\n", " ")
        for line in text.splitlines():
            line = line.strip()
            if lang == "console":
                if not line.startswith("$ "):
                    continue  # output
                line = line[2:]
            if line and not line.startswith("#"):
                out.append(line)
    return out


def test_pages_found():
    assert len(PAGES) >= 10, f"guide pages not found under {GUIDE}"


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.stem)
def test_python_snippets_are_executed_cells(page):
    blocks = _blocks(page)
    plain = [body.splitlines()[0] if body else "" for lang, body in blocks if lang in ("python", "py", "python3", "ipython")]
    assert not plain, f"{page.name}: plain python blocks nothing executes (make them {{code-cell}} python): {plain}"
    if any(lang == "{code-cell}" for lang, _ in blocks):
        head = page.read_text(encoding="utf-8").split("\n---\n", 1)[0]
        assert head.startswith("---\n") and "kernelspec:" in head and "file_format: mystnb" in head, (
            f"{page.name}: code cells without the front matter that makes myst-nb execute them")


def _check_workbench_line(words):
    """Parse ``workbench ARGS`` with the real command tree; raise click.UsageError when it does not."""
    group, ctx = cli, cli.make_context("workbench", [], resilient_parsing=True)
    args = list(words[1:])
    while isinstance(group, click.Group):
        assert args, f"a subcommand is missing: {shlex.join(words)}"
        sub = group.get_command(ctx, args[0])
        assert sub is not None, f"unknown subcommand {args[0]!r}: {shlex.join(words)}"
        name, args = args.pop(0), args
        if isinstance(sub, click.Group):
            ctx = sub.make_context(name, [], parent=ctx, resilient_parsing=True)
        group = sub
    # a real parse: unknown options, bad choices and missing required options raise
    group.make_context(group.name, args, parent=ctx)


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.stem)
def test_command_lines_parse(page, monkeypatch):
    monkeypatch.chdir(GUIDE.parents[1])  # the lines run from the repository's root
    lines = _command_lines(page)
    for line in lines:
        syntax = subprocess.run(["bash", "-n", "-c", line], capture_output=True, text=True)
        assert syntax.returncode == 0, f"{page.name}: not valid shell: {line}\n{syntax.stderr}"
        for part in re.split(r"&&|\|\||;|\|", line):
            words = shlex.split(part, comments=True)
            words = [w for w in words if not w.startswith(">")]
            if "=" in (words[0] if words else "") and not words[0].startswith("-"):
                words = words[1:]  # an environment assignment: WB_PD_ROBOT=ur5 workbench ...
            if not words or words[0] != "workbench":
                continue
            if words[1:] in (["--help"], ["--version"]) or "--help" in words:
                continue
            try:
                _check_workbench_line(words)
            except click.ClickException as exc:
                pytest.fail(f"{page.name}: `{line}` does not parse: {exc.format_message()}")


def test_the_checker_can_fail(monkeypatch):
    """An unknown option, a bad choice and a missing required option are each caught."""
    monkeypatch.chdir(GUIDE.parents[1])
    for bad in (["workbench", "codegen", "--design", "derivations/examples/ur5_computed_torque.py"],  # no --out
                ["workbench", "simulate", "--no-such-flag"],
                ["workbench", "simulate", "--step-method", "euler2"],
                ["workbench", "design", "rate", "--rate"]):
        with pytest.raises(click.ClickException):
            _check_workbench_line(bad)
    _check_workbench_line(["workbench", "design", "rate", "--design", "derivations/examples/ur5_computed_torque.py", "--rate", "1000"])


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.stem)
def test_pages_read_as_guides(page):
    """Each page runs at least one snippet, and the prose above its "Reference" section (the
    part a reader follows) is in short paragraphs: the exhaustive contracts go below it."""
    text = page.read_text(encoding="utf-8")
    assert "```{code-cell}" in text, f"{page.name}: no executed snippet"
    guide = FENCE.sub("", text).split("\n## Reference\n")[0]
    for para in re.split(r"\n\s*\n", guide):
        para = para.strip()
        if not para or para.startswith(("|", "#", "---", "- ", "1. ", "(")):
            continue  # tables, headings, front matter, lists, labels
        words = len(para.split())
        assert words <= 100, f"{page.name}: a {words}-word paragraph above the Reference: {para[:80]}..."


def test_the_guide_checks_can_fail(tmp_path):
    """A long paragraph above the Reference, a page without a snippet and a plain python block
    are each caught."""
    long_para = tmp_path / "long.md"
    long_para.write_text("# T\n\n```{code-cell} python\n1\n```\n\n" + "word " * 120 + "\n\n## Reference\n\n" + "w " * 300)
    with pytest.raises(AssertionError, match="120-word paragraph"):
        test_pages_read_as_guides(long_para)
    no_cell = tmp_path / "nocell.md"
    no_cell.write_text("# T\n\nshort\n")
    with pytest.raises(AssertionError, match="no executed snippet"):
        test_pages_read_as_guides(no_cell)
    plain = tmp_path / "plain.md"
    plain.write_text("# T\n\n```python\nimport workbench\n```\n")
    with pytest.raises(AssertionError, match="plain python blocks"):
        test_python_snippets_are_executed_cells(plain)
