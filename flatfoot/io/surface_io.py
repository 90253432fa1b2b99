"""Surface files between chapters: binary PLY with double-precision vertices, written atomically.

Double precision matters: the soft tissue's shank cap and the bone caps share vertices, and later
chapters match them by exact coordinates. The files carry no timestamps, so the same surfaces always
give the same bytes.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from flatfoot.io import atomic


def ply_bytes(mesh: trimesh.Trimesh) -> bytes:
    """A binary little-endian PLY of the vertices (float64) and triangles (int32)."""
    v = np.ascontiguousarray(mesh.vertices, dtype="<f8")
    f = np.asarray(mesh.faces, dtype="<i4")
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\nproperty double x\n"
              f"property double y\nproperty double z\nelement face {len(f)}\n"
              "property list uchar int vertex_indices\nend_header\n").encode("ascii")
    rows = np.zeros(len(f), dtype=[("n", "u1"), ("idx", "<i4", (3,))])
    rows["n"], rows["idx"] = 3, f
    return header + v.tobytes() + rows.tobytes()


def write_surfaces(folder: str | Path, surfaces: dict[str, trimesh.Trimesh]) -> dict[str, Path]:
    """Write each surface to ``folder/<name>.ply``; returns the paths."""
    folder = Path(folder)
    return {name: atomic.write_bytes(folder / f"{name}.ply", ply_bytes(m)) for name, m in surfaces.items()}


def read_surface(path: str | Path) -> trimesh.Trimesh:
    """Read a surface written by :func:`write_surfaces` (vertex order and coordinates exactly as written)."""
    mesh = trimesh.load(Path(path), file_type="ply", process=False, force="mesh")
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ValueError(f"{path}: not a triangle surface")
    return mesh
