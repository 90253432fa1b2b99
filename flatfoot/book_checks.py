"""Checks of what the book is made of: notebooks stored without outputs, executed notebooks without errors, and a
built book that loads nothing remote, shows no traceback and names none of the building machine's folders; and the
copy of the executed notebooks the book renders."""

from __future__ import annotations

import json
import re
from pathlib import Path

from flatfoot.io import atomic, paths


def executed_problems(path: Path) -> list[str]:
    """Error outputs or tracebacks in an executed notebook, one line each."""
    nb = json.loads(path.read_text())
    problems = []
    for k, cell in enumerate(nb.get("cells", [])):
        for out in cell.get("outputs", []):
            text = "".join(out.get("text", "")) if isinstance(out.get("text", ""), list) else out.get("text", "")
            if out.get("output_type") == "error":
                problems.append(f"{path}: cell {k}: {out.get('ename')}: {out.get('evalue')}")
            elif "Traceback (most recent call last)" in text:
                problems.append(f"{path}: cell {k}: a traceback in the {out.get('name', 'output')} stream")
    return problems


#: Remote scripts or stylesheets: the book must load nothing from the network.
REMOTE_ASSET = re.compile(r"""<(?:script[^>]*\ssrc|link[^>]*\shref)=["'](?:https?:)?//[^"']+["']""", re.I)


def html_problems(root: Path) -> list[str]:
    """Remote assets, tracebacks or error outputs in the built HTML pages, one line each."""
    problems = []
    for page in sorted(root.rglob("*.html")):
        html = page.read_text(errors="replace")
        for m in REMOTE_ASSET.finditer(html):
            if m.group(0).lower().startswith("<link") and "stylesheet" not in html[m.start():m.start() + 300]:
                continue  # a plain hyperlink-like <link rel="canonical"> is no asset
            problems.append(f"{page}: loads a remote asset: {m.group(0)[:120]}")
        if "Traceback (most recent call last)" in html or 'class="output traceback' in html:
            problems.append(f"{page}: contains a traceback")
    return problems


def stripped_problems(path: Path) -> list[str]:
    """What keeps a notebook from being stored as the project keeps them: without outputs or execution counts."""
    nb = json.loads(Path(path).read_text())
    return [f"{path}: cell {k} has {what} (store notebooks without outputs: run the cell clear, or nbstripout)"
            for k, cell in enumerate(nb["cells"]) if cell["cell_type"] == "code"
            for what in (["outputs"] if cell.get("outputs") else []) + (["an execution count"]
                                                                        if cell.get("execution_count") else [])]


def machine_path_problems(root: Path, machine_root: Path | None = None) -> list[str]:
    """Files of the built book (pages, copies of notebooks, search index) that name the folder the book was built
    in: a reader's copy must not show the building machine's paths."""
    needle = str(machine_root or paths.ROOT)
    return [f"{f}: names the build machine's folder {needle}" for f in sorted(Path(root).rglob("*"))
            if f.is_file() and f.suffix in (".html", ".ipynb", ".txt", ".js", ".json")
            and needle in f.read_text(errors="replace")]


def copy_for_book(notebooks: list[Path], dest: Path) -> list[Path]:
    """Copy executed notebooks into ``dest`` as the book renders them: without their stderr streams (the book's
    ``nb_output_stderr: remove`` hides them in the pages; the copies it offers for download drop them too, with the
    library warnings that name this machine's folders)."""
    dest = Path(dest)
    out = []
    for path in notebooks:
        nb = json.loads(Path(path).read_text())
        for cell in nb.get("cells", []):
            if "outputs" in cell:
                cell["outputs"] = [o for o in cell["outputs"]
                                   if not (o.get("output_type") == "stream" and o.get("name") == "stderr")]
        out.append(atomic.write_text(dest / Path(path).name, json.dumps(nb, indent=1, ensure_ascii=False) + "\n"))
    return out
