"""TetGen, wrapped in one place: every TetGen run of the package goes through this module.

The foot's PLC is meshed in a subprocess (:func:`run`) — TetGen can abort the interpreter on bad input, take all
memory, and some switches write files into the working directory — with an address-space limit and a time-out.
Small reference meshes (:func:`tetrahedralize_surface`) are meshed in this process.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np
import pyvista as pv
import tetgen

#: How TetGen's own failures begin (``Internal TetGen error within `<function>`.``)
INTERNAL_ERROR = "Internal TetGen error"


_PREAMBLE = """
import resource, sys, numpy as np, tetgen
soft, hard = resource.getrlimit(resource.RLIMIT_AS)
limit = int(float(sys.argv[3]) * 2**30)
limit = limit if hard == resource.RLIM_INFINITY else min(limit, hard)
resource.setrlimit(resource.RLIMIT_AS, (limit, hard))  # TetGen on bad input can take all memory
"""


MESH_SCRIPT = _PREAMBLE + """
d = np.load(sys.argv[1])
gen = tetgen.TetGen(d["points"], d["faces"].astype(np.int32))
for k, (seed, vmax) in enumerate(zip(d["seeds"], d["max_volume"])):
    gen.add_region(k + 1, seed, float(vmax))
try:
    nodes, tets, attr, _ = gen.tetrahedralize(switches=str(d["switches"]))
except RuntimeError as exc:
    print("TETGEN-ERROR", exc)
    sys.exit(3)
np.savez(sys.argv[2] + ".part.npz", nodes=nodes, tets=tets, attr=attr)
"""


def run(script: str, arrays: dict, timeout_s: float, memory_GiB: float) -> tuple[dict | None, str, Path]:
    """Run a TetGen script in a subprocess inside a temporary folder (TetGen can abort the interpreter on bad
    input, and some switches write files into the working directory)."""
    tmp = Path(tempfile.mkdtemp(prefix="flatfoot-tetgen-"))
    np.savez(tmp / "plc.npz", **arrays)
    try:
        r = subprocess.run([sys.executable, "-c", script, str(tmp / "plc.npz"), str(tmp / "mesh"), str(memory_GiB)],
                           cwd=tmp, capture_output=True, text=True, timeout=timeout_s)
        log = (r.stdout + r.stderr).strip()
    except subprocess.TimeoutExpired:
        log = f"TETGEN-ERROR no answer within {timeout_s:.0f} s"
    out = tmp / "mesh.part.npz"
    result = dict(np.load(out)) if out.exists() else None
    return result, log, tmp


def run_moved(arrays: dict, shift: np.ndarray, timeout_s: float, memory_GiB: float) -> tuple[dict | None, str]:
    """:data:`MESH_SCRIPT` on the PLC ``arrays`` moved by ``-shift`` (mm), its nodes moved back; TetGen's ``Y``
    keeps the input nodes first, and they are given back bit for bit. Returns the result (or None) and TetGen's
    output."""
    moved = dict(arrays, points=arrays["points"] - shift, seeds=arrays["seeds"] - shift)
    result, log, tmp = run(MESH_SCRIPT, moved, timeout_s, memory_GiB)
    shutil.rmtree(tmp, ignore_errors=True)
    if result is not None and shift.any():
        nodes, n_in = np.asarray(result["nodes"], float) + shift, len(arrays["points"])
        if len(nodes) >= n_in and np.abs(nodes[:n_in] - arrays["points"]).max() < 1e-9:
            nodes[:n_in] = arrays["points"]
        result["nodes"] = nodes
    return result, log


DIAGNOSE_SCRIPT = _PREAMBLE + """
d = np.load(sys.argv[1])
gen = tetgen.TetGen(d["points"], d["faces"].astype(np.int32))
gen.tetrahedralize(switches="pdQ")
"""


def tetrahedralize_surface(vertices: np.ndarray, faces: np.ndarray, switches: str) -> tuple[np.ndarray, np.ndarray]:
    """Nodes ``(n, 3)`` and tets ``(m, 4)`` of one closed surface meshed in this process with ``switches``."""
    faces = np.hstack([np.full((len(faces), 1), 3), np.asarray(faces)]).ravel()
    nodes, tets = tetgen.TetGen(pv.PolyData(np.asarray(vertices, dtype=float), faces)).tetrahedralize(
        switches=switches)[:2]
    return np.asarray(nodes), np.asarray(tets, dtype=np.int64)
