"""The package's data flow runs one way: no stage imports a later one, and no function hides an import."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

import flatfoot

PACKAGE = Path(flatfoot.__file__).parent

#: Every subpackage in pipeline order (``pipeline`` chains stages 1–6 for validation and surgery); a module may import
#: its own subpackage and the ones before it.
ORDER = ["interfaces", "io", "geometry", "patient", "surfaces", "connective", "mesh", "fe", "standing", "pipeline",
         "validation", "surgery"]
#: Top-level modules: the drivers, which may import any stage.
TOP = 1 + len(ORDER)


def _rank(module: str) -> int:
    """Rank of a dotted module name under ``flatfoot`` (``flatfoot.mesh.volume`` → rank of ``mesh``)."""
    parts = module.split(".")
    if parts[0] != "flatfoot":
        raise ValueError(module)
    if len(parts) < 2:
        return TOP
    return ORDER.index(parts[1]) if parts[1] in ORDER else TOP


def _imports(path: Path) -> list[tuple[str, int, bool]]:
    """(imported flatfoot module, line, inside a function) for every import of ``path``."""
    tree = ast.parse(path.read_text())
    inside: set[int] = set()
    for fn in ast.walk(tree):
        if isinstance(fn, (ast.FunctionDef, ast.AsyncFunctionDef)):
            inside.update(id(n) for n in ast.walk(fn) if n is not fn)
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            if node.level:
                raise AssertionError(f"{path}:{node.lineno}: relative import; the package imports by full name")
            names = [node.module]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            out.append((name, node.lineno, id(node) in inside))
    return out


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def stage_violations(files: list[Path], package: Path = PACKAGE) -> list[str]:
    """One line per import of a later stage by an earlier one."""
    bad = []
    for path in files:
        rel = path.relative_to(package.parent).with_suffix("")
        here = ".".join(p for p in rel.parts if p != "__init__")
        for name, line, _ in _imports(path):
            if name == "flatfoot" or not name.startswith("flatfoot."):
                continue
            if _rank(name) > _rank(here):
                bad.append(f"{path.relative_to(package.parent)}:{line}: {here} imports the later stage {name}")
    return bad


def test_no_stage_imports_a_later_one():
    assert stage_violations(_modules()) == []


def test_the_check_catches_an_earlier_stage_importing_a_later_one(tmp_path):
    pkg = tmp_path / "flatfoot"
    (pkg / "surfaces").mkdir(parents=True)
    bad = pkg / "surfaces" / "bad.py"
    bad.write_text("from flatfoot.mesh import volume\nfrom flatfoot.patient import frame\n")
    assert stage_violations([bad], pkg) == [
        "flatfoot/surfaces/bad.py:1: flatfoot.surfaces.bad imports the later stage flatfoot.mesh"]


#: Imported inside functions on purpose: optional solvers (PARDISO, CHOLMOD), the test-only oracle (scikit-fem),
#: papermill (only when executing), matplotlib (only when a figure is written), FElupe and tensortrax (only when the
#: hyperelastic solid is checked against FElupe), and the libraries whose kernels
#: :mod:`flatfoot.reproducibility` inspects at the moment it is asked.
LAZY_ALLOWED = {"pypardiso", "sksparse.cholmod", "skfem", "skfem.helpers", "papermill", "papermill.cli",
                "papermill.execute", "matplotlib", "matplotlib.pyplot", "threadpoolctl",
                "numpy._core._multiarray_umath", "numpy", "scipy.linalg", "felupe", "tensortrax.math"}


@pytest.mark.parametrize("path", _modules(), ids=lambda p: str(p.relative_to(PACKAGE)))
def test_no_function_level_imports_but_optional_ones(path):
    hidden = [f"{name} (line {line})" for name, line, inner in _imports(path) if inner and name not in LAZY_ALLOWED]
    assert hidden == [], f"{path.relative_to(PACKAGE)}: imports inside functions: {hidden}"


def test_the_public_names_resolve_and_importing_one_module_does_not_import_every_stage():
    """`flatfoot.load_profile` and the other exports load on first use; a process that imports one module (a
    spawned worker, the papermill wrapper) does not pay for every stage."""
    assert all(getattr(flatfoot, name) is not None for name in flatfoot.__all__)
    code = "import sys, flatfoot.io.atomic; print(sorted(m for m in sys.modules if m.startswith('flatfoot')))"
    loaded = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert loaded.strip() == "['flatfoot', 'flatfoot.io', 'flatfoot.io.atomic']"
