"""Output folders never destroy a user's files (workbench.io.output), for every writing command.

One registry of writers (the CLI commands and the study's scripts), one set of cases run
over each: an existing file as ``--out``, a non-empty folder of someone else's, ``.``
holding other files, a folder written before with a user's file added, and a kill in the
middle of writing. The independent route is the file system itself: the bytes and the
listing of every path before and after.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

import workbench
from workbench.cli import cli
from workbench.errors import WorkbenchError
from workbench.io.output import MANIFEST, output_dir, read_manifest

ROOT = Path(workbench.__file__).resolve().parent.parent

DESIGN = '''
import workbench as wb

def design():
    return wb.Design("thesis-arm", wb.controllers.pd_gravity(Kp=[40.0, 30.0], Kd=8.0),
                     reference=wb.references.sinusoid(0.4, 1.0), uncertainty=0.2, horizon=1.0, q0=[0.3, 0.2])
'''


def _fake_bench(out_dir):
    res = {"benchmark": "fake", "summary": {"x": 1}}
    (Path(out_dir) / "fake.json").write_text(json.dumps(res) + "\n")
    return res


#: writer -> (argv given the design file and OUT, whether a real run is cheap enough for the tests)
WRITERS = {
    "derive": (lambda d, o: ["derive", "--robot", "thesis-arm", "--no-closed-forms", "--out", o], True),
    "codegen": (lambda d, o: ["codegen", "--robot", "thesis-arm", "--out", o], True),
    "fmu": (lambda d, o: ["fmu", "--design", d, "--out", o, "--rate", "500"], True),
    "simulate": (lambda d, o: ["simulate", "--design", d, "--out", o], True),
    "sweep": (lambda d, o: ["sweep", "--scenario", d, "--grid", "controller.Kd=6,8", "--workers", "1", "--out", o], True),
    "design": (lambda d, o: ["design", "observer", "--robot", "thesis-arm", "--method", "hgo", "--out", o], True),
    "bench": (lambda d, o: ["bench", "--only", "fake", "--out", o], True),
    "report": (lambda d, o: ["report", "--out", o], False),
    "report-design": (lambda d, o: ["report", "--design", d, "--out", o], False),
    "reproduction.py": (lambda d, o: ["script:reproduction", "--n", "1", "--out", o], False),
}


@pytest.fixture
def design_file(tmp_path):
    f = tmp_path / "design_src" / "my_design.py"
    f.parent.mkdir()
    f.write_text(DESIGN)
    return str(f)


@pytest.fixture(autouse=True)
def _fake_benchmark(monkeypatch):
    from workbench.cli import bench

    monkeypatch.setitem(bench.BENCHMARKS, "fake", _fake_bench)


def _run(argv):
    """Run a writer in this process: (exit code, stderr lines)."""
    if argv[0].startswith("script:"):
        import io
        from contextlib import redirect_stderr

        from workbench.io.files import load_module

        reproduction = load_module(ROOT / "derivations" / "khan2015" / "reproduction.py")

        buf = io.StringIO()
        with redirect_stderr(buf):
            rc = reproduction.main(argv[1:])
        return rc, [ln for ln in buf.getvalue().splitlines() if ln.strip()]
    res = CliRunner().invoke(cli, argv)
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return res.exit_code, [ln for ln in res.stderr.splitlines() if ln.strip()]


def _snapshot(folder):
    """Every path under ``folder`` (hidden ones too) with its bytes."""
    folder = Path(folder)
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder).as_posix()
        out[rel] = p.read_bytes() if p.is_file() else None
    return out


# ------------------------------------------------------------------ refusals: nothing touched
@pytest.mark.parametrize("writer", list(WRITERS))
def test_existing_file_is_refused(writer, tmp_path, design_file):
    f = tmp_path / "thesis.tex"
    f.write_text("\\documentclass{article}\n")
    rc, err = _run(WRITERS[writer][0](design_file, str(f)))
    assert rc == 2 and len(err) == 1, (writer, rc, err)
    assert "existing file" in err[0] and "thesis.tex" in err[0], err
    assert f.read_text() == "\\documentclass{article}\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["design_src", "thesis.tex"]  # no temporary folder


@pytest.mark.parametrize("writer", list(WRITERS))
def test_foreign_folder_is_refused(writer, tmp_path, design_file):
    mine = tmp_path / "mine"
    (mine / "data").mkdir(parents=True)
    (mine / "notes.md").write_text("my notes")
    (mine / "data" / "run.csv").write_text("1,2\n")
    before = _snapshot(mine)
    rc, err = _run(WRITERS[writer][0](design_file, str(mine)))
    assert rc == 2 and len(err) == 1, (writer, rc, err)
    assert "did not write" in err[0] and "notes.md" in err[0] and "data" in err[0], err
    assert _snapshot(mine) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["design_src", "mine"]


@pytest.mark.parametrize("writer", list(WRITERS))
def test_dot_with_other_files_is_refused(writer, tmp_path, design_file, monkeypatch):
    here = tmp_path / "draft"
    (here / "figures").mkdir(parents=True)
    (here / "thesis.tex").write_text("draft")
    (here / "figures" / "a.png").write_bytes(b"\x89PNG")
    before = _snapshot(here)
    monkeypatch.chdir(here)
    rc, err = _run(WRITERS[writer][0](design_file, "."))
    assert rc == 2 and len(err) == 1, (writer, rc, err)
    assert "thesis.tex" in err[0] and "figures" in err[0], err
    assert _snapshot(here) == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["design_src", "draft"]


# ------------------------------------------------------------------ rebuilds keep a user's files
@pytest.mark.parametrize("writer", [w for w, (_, cheap) in WRITERS.items() if cheap])
def test_rebuild_keeps_users_files(writer, tmp_path, design_file):
    out = tmp_path / "out"
    argv = WRITERS[writer][0](design_file, str(out))
    rc, err = _run(argv)
    assert rc == 0, (writer, err)
    m = read_manifest(out)
    assert m["written_by"] == "workbench" and m["version"] == workbench.__version__
    assert m["command"].startswith("workbench " + argv[0])
    listed = set(m["files"])
    on_disk = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.name != MANIFEST}
    assert listed == on_disk, (writer, listed ^ on_disk)
    # a user's files, at the top and inside a folder the workbench wrote
    (out / "my_notes.txt").write_text("keep me")
    sub = next((p for p in out.iterdir() if p.is_dir()), None)
    if sub is not None:
        (sub / "mine.dat").write_text("keep me too")
    rc, err = _run(argv)
    assert rc == 0, (writer, err)
    assert (out / "my_notes.txt").read_text() == "keep me"
    if sub is not None:
        assert (sub / "mine.dat").read_text() == "keep me too"
    assert set(read_manifest(out)["files"]) == listed  # the user's files are not claimed
    assert not [p for p in out.rglob(".workbench-tmp-*")]
    # a user's file where the workbench wants to write: refused, nothing moved
    victim = sorted(listed)[0]
    m2 = json.loads((out / MANIFEST).read_text())
    m2["files"] = [f for f in m2["files"] if f != victim]
    (out / MANIFEST).write_text(json.dumps(m2))
    before = _snapshot(out)
    rc, err = _run(argv)
    assert rc == 2 and len(err) == 1 and victim in err[0], (writer, err)
    assert _snapshot(out) == before


def test_bench_merges_results(tmp_path, monkeypatch):
    """``workbench bench --only A`` then ``--only B``: both results stay, in one manifest."""
    from workbench.cli import bench

    def other(out_dir):
        (Path(out_dir) / "other.json").write_text("{}\n")
        return {}

    monkeypatch.setitem(bench.BENCHMARKS, "other", other)
    out = tmp_path / "res"
    assert _run(["bench", "--only", "fake", "--out", str(out)])[0] == 0
    assert _run(["bench", "--only", "other", "--out", str(out)])[0] == 0
    assert read_manifest(out)["files"] == ["fake.json", "other.json"]
    assert {p.name for p in out.iterdir()} == {"fake.json", "other.json", MANIFEST}


def test_committed_outputs_have_manifests():
    for folder, cmd in ((ROOT / "reports" / "khan2015", "workbench report"), (ROOT / "bench" / "results", "workbench bench")):
        m = read_manifest(folder)
        assert m is not None and m["command"].startswith(cmd), folder
        tracked = {p.relative_to(folder).as_posix() for p in folder.rglob("*") if p.is_file() and p.name != MANIFEST}
        assert tracked <= set(m["files"]) | {"timings.json"}, tracked - set(m["files"])


def test_report_rebuild_keeps_users_files(tmp_path):
    """The report writer (study and design reports) on a folder it wrote, with a user's file added."""
    from workbench.report import Figure, Section, write_report

    out = tmp_path / "rep"
    s = Section("one", "One", blocks=[Figure("f.png", b"\x89PNG", "a figure", "test")], data={"numbers": {"x": 1.5}})
    write_report(out, [s], {"title": "t", "command": "workbench report"})
    (out / "figures" / "my_figure.png").write_bytes(b"mine")
    (out / "annotations.md").write_text("mine")
    write_report(out, [s], {"title": "t", "command": "workbench report"})
    assert (out / "figures" / "my_figure.png").read_bytes() == b"mine"
    assert (out / "annotations.md").read_text() == "mine"
    assert "data/numbers.json" in read_manifest(out)["files"]
    assert "annotations.md" not in read_manifest(out)["files"]


# ------------------------------------------------------------------ the mechanism itself
def test_removed_outputs_go_and_empty_folders_with_them(tmp_path):
    out = tmp_path / "o"
    with output_dir(out, command="t") as s:
        (s / "a").mkdir()
        (s / "a" / "x.txt").write_text("1")
        (s / "b.txt").write_text("2")
    with output_dir(out, command="t") as s:
        (s / "b.txt").write_text("3")
    assert sorted(p.name for p in out.iterdir()) == [MANIFEST, "b.txt"]
    assert (out / "b.txt").read_text() == "3"


def test_failure_leaves_previous_output(tmp_path):
    out = tmp_path / "o"
    with output_dir(out, command="t") as s:
        (s / "x.txt").write_text("old")
    before = _snapshot(out)
    with pytest.raises(RuntimeError):
        with output_dir(out, command="t") as s:
            (s / "x.txt").write_text("new")
            raise RuntimeError("boom")
    assert _snapshot(out) == before
    with pytest.raises(RuntimeError):
        with output_dir(tmp_path / "fresh" / "deep", command="t") as s:
            (s / "x.txt").write_text("new")
            raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["o"]  # the created parents are gone too


def test_not_a_manifest_is_refused(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    (out / MANIFEST).write_text('{"files": ["../../etc/passwd"]}')
    with pytest.raises(WorkbenchError, match="not a workbench manifest"):
        with output_dir(out, command="t"):
            pass
    (out / MANIFEST).write_text('{"written_by": "workbench", "files": ["../x"]}')
    with pytest.raises(WorkbenchError, match="outside the folder"):
        with output_dir(out, command="t"):
            pass


# ------------------------------------------------------------------ a kill in the middle of writing
def _cli_proc(args, cwd):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.Popen([sys.executable, "-m", "workbench.cli", *args], cwd=cwd, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _staging(folder):
    folder = Path(folder)
    inside = list(folder.glob(".workbench-tmp-*")) if folder.is_dir() else []
    beside = list(folder.parent.glob(f".{folder.name}.workbench-tmp-*"))
    return inside + beside


def _kill_while_writing(args, out, cwd, sig):
    """Start a writer, send ``sig`` as soon as its staging folder exists; return (caught, rc)."""
    p = _cli_proc(args, cwd)
    caught = False
    deadline = time.monotonic() + 300
    while p.poll() is None and time.monotonic() < deadline:
        if _staging(out):
            p.send_signal(sig)
            caught = True
            break
        time.sleep(0.002)
    p.wait(timeout=300)
    return caught, p.returncode


@pytest.mark.parametrize("writer", ["simulate", "codegen"])
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL], ids=["TERM", "INT", "KILL"])
def test_kill_in_the_middle_of_writing(writer, sig, tmp_path, design_file):
    out = tmp_path / "out"
    args = WRITERS[writer][0](design_file, str(out))
    p = subprocess.run([sys.executable, "-m", "workbench.cli", *args], cwd=tmp_path, capture_output=True, text=True,
                       env=dict(os.environ, MPLBACKEND="Agg"), timeout=300)
    assert p.returncode == 0, p.stderr
    (out / "user.txt").write_text("mine")
    before = _snapshot(out)
    for attempt in range(5):  # the write phase is short: try again if the run ended first
        caught, rc = _kill_while_writing(args, out, tmp_path, sig)
        if caught:
            break
    assert caught, f"{writer}: never saw the staging folder"
    assert rc != 0
    after = {k: v for k, v in _snapshot(out).items() if ".workbench-tmp-" not in k}
    assert after == before, f"{writer} killed by {sig!r}: the previous output changed"
    if sig != signal.SIGKILL:
        assert not _staging(out), "a temporary folder was left behind"
    else:  # nothing can clean up after SIGKILL: the next run does
        p = subprocess.run([sys.executable, "-m", "workbench.cli", *args], cwd=tmp_path, capture_output=True,
                           text=True, env=dict(os.environ, MPLBACKEND="Agg"), timeout=300)
        assert p.returncode == 0, p.stderr
        assert not _staging(out) and (out / "user.txt").read_text() == "mine"
    assert sorted(x.name for x in tmp_path.iterdir()) == ["design_src", "out"]


# ------------------------------------------------------------------ data only (--no-figures)
@pytest.mark.parametrize("writer", ["simulate", "sweep"])
def test_no_figures_writes_the_data_only(writer, tmp_path, design_file):
    """``--no-figures``: the same data files as a full run and no PNG; a full run's figures in the
    folder are the workbench's own, so a data-only rebuild removes them (no stale figure stays
    beside new data), and the manifest lists exactly what is there."""
    out = tmp_path / "out"
    rc, err = _run(WRITERS[writer][0](design_file, str(out)))
    assert rc == 0, err
    full = set(read_manifest(out)["files"])
    pngs = {f for f in full if f.endswith(".png")}
    assert pngs, f"{writer}: a full run wrote no figure: {sorted(full)}"
    rc, err = _run(WRITERS[writer][0](design_file, str(out)) + ["--no-figures"])
    assert rc == 0, err
    files = set(read_manifest(out)["files"])
    assert files == full - pngs, (sorted(files), sorted(full))
    on_disk = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file() and p.name != MANIFEST}
    assert on_disk == files, sorted(on_disk ^ files)
