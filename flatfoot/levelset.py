"""Signed-distance grids and their level sets: the shared machinery of gap carving and envelope generation."""

from __future__ import annotations

import numpy as np
import trimesh


def surface_tree(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray, sample_mm: float):
    """KD-tree of points sampled every ``sample_mm`` on the triangles near the box [lo, hi]."""
    from scipy.spatial import cKDTree  # noqa: PLC0415

    centres = mesh.triangles_center
    tri = mesh.triangles[np.all((centres >= lo - 5) & (centres <= hi + 5), axis=1)]
    per_tri = np.clip(np.ceil(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1) / sample_mm), 1, 24)
    chunks = []
    for k in np.unique(per_tri).astype(int):  # a barycentric lattice fine enough for each triangle
        i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = i + j <= k
        w = np.c_[i[keep], j[keep], k - i[keep] - j[keep]] / k
        chunks.append(np.einsum("pk,fkd->fpd", w, tri[per_tri == k]).reshape(-1, 3))
    return cKDTree(np.vstack(chunks))


def distance(tree, points: np.ndarray, cap_mm: float) -> np.ndarray:
    """Distance (mm) from each point to the nearest sample of ``tree``, no more than ``cap_mm``."""
    dist, _ = tree.query(points, distance_upper_bound=cap_mm, workers=-1)
    return np.minimum(dist, cap_mm)


def closed_level_set(field: np.ndarray, origin: np.ndarray, spacing: float) -> trimesh.Trimesh | None:
    """Closed surface of {field > 0} (grid indexed [x, y, z]); the grid's outer layer is forced outside."""
    import pyvista as pv  # noqa: PLC0415

    f = field.copy()
    f[0], f[-1], f[:, 0], f[:, -1], f[:, :, 0], f[:, :, -1] = -1.0, -1.0, -1.0, -1.0, -1.0, -1.0
    grid = pv.ImageData(dimensions=f.shape, spacing=(spacing,) * 3, origin=origin)
    grid.point_data["f"] = f.ravel(order="F")  # VTK: x fastest
    surf = grid.contour([0.0], scalars="f", method="flying_edges")
    if surf.n_cells == 0:
        return None
    surf = surf.triangulate().clean()
    mesh = trimesh.Trimesh(np.asarray(surf.points), surf.faces.reshape(-1, 4)[:, 1:], process=True)
    if not mesh.is_watertight:
        return None
    if mesh.volume < 0:
        mesh.invert()
    return mesh
