"""The build's own guards: summary.json, atomic writes, the executed-notebook and offline-HTML checks."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import nbformat
import pytest

from flatfoot.book_checks import (
    copy_for_book,
    executed_problems,
    html_problems,
    machine_path_problems,
    stripped_problems,
)
from flatfoot.io import atomic, paths


def test_summary_is_flat_and_json_clean(tmp_path):
    import numpy as np

    path = atomic.write_summary(tmp_path / "summary.json", {"peak_kPa": np.float64(1.5), "n": np.int64(3),
                                                             "bad_mm": float("nan")})
    assert json.loads(path.read_text()) == {"bad_mm": None, "n": 3, "peak_kPa": 1.5}
    with pytest.raises(ValueError, match="flat"):
        atomic.write_summary(tmp_path / "s2.json", {"nested": {"a": 1}})
    assert not (tmp_path / "s2.json").exists()


def test_atomic_write_leaves_nothing_on_failure(tmp_path):
    target = tmp_path / "out.bin"
    target.write_bytes(b"old")
    with pytest.raises(RuntimeError):
        with atomic.atomic_path(target) as tmp:
            tmp.write_bytes(b"half")
            raise RuntimeError("crash mid-write")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.bin"]


def test_executed_notebook_errors_are_found(tmp_path):
    nb = nbformat.v4.new_notebook()
    ok = nbformat.v4.new_code_cell("1")
    ok.outputs = [nbformat.v4.new_output("stream", name="stdout", text="fine\n")]
    bad = nbformat.v4.new_code_cell("1/0")
    bad.outputs = [nbformat.v4.new_output("error", ename="ZeroDivisionError", evalue="division by zero",
                                          traceback=[])]
    warn = nbformat.v4.new_code_cell("x")
    warn.outputs = [nbformat.v4.new_output("stream", name="stderr",
                                           text="Traceback (most recent call last):\n  boom\n")]
    nb.cells = [ok, bad, warn]
    path = tmp_path / "nb.ipynb"
    nbformat.write(nb, path)
    problems = executed_problems(path)
    assert len(problems) == 2 and "ZeroDivisionError" in problems[0] and "stderr" in problems[1]
    nb.cells = [ok]
    nbformat.write(nb, path)
    assert executed_problems(path) == []


def test_html_check_finds_remote_assets_and_tracebacks(tmp_path):
    (tmp_path / "ok.html").write_text('<script src="_static/mathjax/tex-chtml.js"></script>'
                                      '<link rel="stylesheet" href="_static/styles/theme.css">'
                                      '<a href="https://example.org/paper">a citation link is fine</a>')
    assert html_problems(tmp_path) == []
    (tmp_path / "cdn.html").write_text('<script defer src="https://cdn.jsdelivr.net/npm/mathjax@3/es5/x.js"></script>')
    (tmp_path / "css.html").write_text('<link rel="stylesheet" href="//fonts.example.com/a.css">')
    (tmp_path / "tb.html").write_text("<pre>Traceback (most recent call last):</pre>")
    problems = html_problems(tmp_path)
    assert len(problems) == 3
    assert {p.split(":")[0].rsplit("/", 1)[-1] for p in problems} == {"cdn.html", "css.html", "tb.html"}


def _make_prerequisites(profile: str) -> dict[str, tuple[set[str], set[str]]]:
    """Per chapter, the chapters make runs before it: (normal prerequisites, order-only ones), from make's database."""
    import re

    from conftest import make

    db = make("-pnq", "execute", f"PROFILE={profile}").stdout
    out = {}
    for line in db.splitlines():
        m = re.match(rf"build/executed/{profile}/[^/]+/(\d\d)_\w+\.ipynb:\s*(.*)$", line)
        if m:
            normal, _, order_only = m.group(2).partition("|")
            chapters = [set(re.findall(r"executed/\S+/(\d\d)_\w+\.ipynb", part)) for part in (normal, order_only)]
            out[m.group(1)] = tuple(chapters)
    return out


def test_make_runs_each_chapter_after_every_chapter_it_reads():
    """Chapters run side by side (make -j): a chapter that reads another's outputs must list it in the Makefile, or
    it could run before it or miss its changes. What a chapter reads: the other chapters its code cells name."""
    import re

    from flatfoot.io import paths

    prereq = _make_prerequisites("ci")
    assert set(prereq) == {p.stem[:2] for p in (paths.ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")}
    for nb in sorted((paths.ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb")):
        code = "\n".join(c.source for c in nbformat.read(nb, 4).cells if c.cell_type == "code")
        reads = set(re.findall(r'"(\d\d)_[a-z_]+"', code)) - {nb.stem[:2]}
        normal, order_only = prereq[nb.stem[:2]]
        assert reads <= normal, f"{nb.name} reads chapters {sorted(reads - normal)} that the Makefile does not list"
        assert all(c < nb.stem[:2] for c in normal)  # data flows one way
    assert prereq["05"][0] == {"01", "02", "03"} and prereq["04"] == prereq["00"] == (set(), {"01"})
    # the paper sweep's two processes start only after chapter 6, so no other chapter is timed beside them
    # and its sweep profile's mesh (the converged one) is built by chapter 5
    assert _make_prerequisites("paper")["07"] == ({"01", "02", "03", "05"}, {"06"})
    assert prereq["07"] == ({"01", "02", "03"}, set())


def test_busy_time_is_the_union_of_the_runs():
    from flatfoot.bench import busy_s

    assert busy_s([(0.0, 10.0), (5.0, 12.0), (20.0, 25.0)]) == 17.0  # overlap counted once, the pause not at all
    assert busy_s([(2.0, 3.0), (0.0, 10.0)]) == 10.0 and busy_s([]) == 0.0
    assert busy_s([(0.0, 4.0), (4.0, 6.0)]) == 6.0


def test_notebooks_are_stored_without_outputs_and_a_stored_output_is_caught(tmp_path):
    """`make lint` (and the pre-commit hook) refuse a notebook stored with outputs; the project's are clean."""
    assert [p for nb in sorted((paths.ROOT / "notebooks").glob("*.ipynb")) for p in stripped_problems(nb)] == []
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("1 + 1"), nbformat.v4.new_code_cell("2")]
    nb.cells[1].outputs = [nbformat.v4.new_output("execute_result", data={"text/plain": "2"}, execution_count=3)]
    nb.cells[1].execution_count = 3
    path = tmp_path / "x.ipynb"
    nbformat.write(nb, path)
    assert stripped_problems(path) == [f"{path}: cell 1 has outputs (store notebooks without outputs: run the cell "
                                       "clear, or nbstripout)",
                                       f"{path}: cell 1 has an execution count (store notebooks without outputs: run "
                                       "the cell clear, or nbstripout)"]


def test_the_books_copies_drop_stderr_and_a_page_naming_the_build_folder_is_caught(tmp_path):
    """The book offers the executed notebooks for download: their copies keep every output but the stderr streams,
    which the pages already hide and where library warnings name this machine's folders; check-html then refuses any
    file of the built book that still names the folder it was built in."""
    nb = nbformat.v4.new_notebook()
    cell = nbformat.v4.new_code_cell("import x")
    cell.outputs = [nbformat.v4.new_output("stream", name="stderr", text=f"{paths.ROOT}/.venv/x.py: Warning\n"),
                    nbformat.v4.new_output("stream", name="stdout", text="3 bones\n")]
    nb.cells = [cell]
    src = tmp_path / "run" / "05_x.ipynb"
    src.parent.mkdir()
    nbformat.write(nb, src)
    (copied,) = copy_for_book([src], tmp_path / "book")
    outs = nbformat.read(copied, as_version=4).cells[0].outputs
    assert [o["name"] for o in outs] == ["stdout"] and outs[0]["text"] == "3 bones\n"
    site = tmp_path / "html"
    (site / "_sources").mkdir(parents=True)
    (site / "index.html").write_text("<p>fine</p>")
    (site / "_sources" / "05_x.ipynb").write_text(src.read_text())
    assert machine_path_problems(site) == [f"{site / '_sources' / '05_x.ipynb'}: names the build machine's folder "
                                           f"{paths.ROOT}"]
    (site / "_sources" / "05_x.ipynb").write_text(copied.read_text())
    assert machine_path_problems(site) == []


def test_a_patient_path_with_a_space_is_refused_up_front():
    """make cannot handle a space in a target's path: it says so in one line, naming the path and the fix."""
    from conftest import make  # noqa: PLC0415  (as _make_prerequisites does)

    run = make("-n", "execute", "PATIENT=my patients/p 017")
    assert run.returncode != 0
    assert 'PATIENT="my patients/p 017": make cannot name files in a folder whose path has a space' in run.stderr


@pytest.mark.parametrize("on_path,found", [(("python3.11", "python3"), "python3.11"), (("python3",), "python3"),
                                           (("python3-3.10",), "python3")])
def test_make_takes_the_first_python_3_11_on_the_path(tmp_path, on_path, found):
    """The lock is for CPython 3.11: make takes python3.11, else a python3 that is 3.11; else it names python3,
    whose version the environment's rule then refuses (in a message naming it)."""
    bin_dir = tmp_path / "bin"
    bin_dir.mkdir()
    for tool in ("bash", "sh", "uname", "grep", "realpath", "find"):
        (bin_dir / tool).symlink_to(shutil.which(tool))
    for name in on_path:  # "python3-3.10": a python3 that answers the probe as another version would (nothing)
        if name == "python3-3.10":
            (bin_dir / "python3").write_text("#!/bin/sh\nexit 0\n")
            (bin_dir / "python3").chmod(0o755)
        else:
            (bin_dir / name).symlink_to(sys.executable)
    env = {k: v for k, v in os.environ.items() if not k.startswith("MAKE") and k != "PYTHON"}
    run = subprocess.run([shutil.which("make"), "--no-print-directory", "-p", "-n", "help"], cwd=paths.ROOT,
                         capture_output=True, text=True, env=dict(env, PATH=str(bin_dir)), timeout=60)
    assert f"\nPYTHON := {found}\n" in run.stdout, run.stderr[-2000:]
