"""Signed-distance grids and their level sets: the shared machinery of gap carving and envelope generation."""

from __future__ import annotations

import numpy as np
import pyvista as pv
import trimesh
from scipy.spatial import cKDTree

from flatfoot.geometry.proximity import grid_inside, polydata


def _lattice(mesh: trimesh.Trimesh, faces: np.ndarray, sample_mm: float) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric lattice points on the triangles ``faces``, grouped by lattice order, faces in order in each group."""
    tri = mesh.triangles[faces]
    per_tri = np.clip(np.ceil(np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1) / sample_mm), 1, 24)
    points, owner = [np.zeros((0, 3))], [np.zeros(0, dtype=np.int64)]
    for k in np.unique(per_tri).astype(int):  # a barycentric lattice fine enough for each triangle
        i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = i + j <= k
        w = np.c_[i[keep], j[keep], k - i[keep] - j[keep]] / k
        sel = per_tri == k
        points.append(np.einsum("pk,fkd->fpd", w, tri[sel]).reshape(-1, 3))
        owner.append(np.repeat(faces[sel], len(w)))
    return np.vstack(points), np.concatenate(owner)


def lattice_samples(mesh: trimesh.Trimesh, sample_mm: float, lo: np.ndarray | None = None,
                    hi: np.ndarray | None = None, cache: bool = False,
                    faces: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Points no farther apart than about ``sample_mm`` on the triangles of ``mesh`` (those near the box [lo, hi]
    if given; only ``faces``, increasing face indices, if given), and the index of the face each lies on.

    ``cache``: sample the whole surface once and keep it in trimesh's own cache of the mesh (dropped when its vertices
    or faces change; read-only arrays), then pick the faces near each box from it: for a surface asked again and again
    for small boxes. The points are the same, in the same order, either way (the lattice of a face does not depend on
    the other faces)."""
    if faces is not None:  # the same points, in the same order, as the whole surface's of these faces
        if lo is not None or cache:
            raise ValueError("lattice_samples: faces goes with neither a box nor the cache")
        return _lattice(mesh, np.asarray(faces, dtype=np.int64), sample_mm)
    faces = np.arange(len(mesh.faces))
    near = None
    if lo is not None:
        centres = mesh.triangles_center
        near = np.all((centres >= lo - 5) & (centres <= hi + 5), axis=1)
    if not cache:
        return _lattice(mesh, faces if near is None else faces[near], sample_mm)
    key = ("flatfoot_lattice_samples", float(sample_mm))
    full = mesh._cache[key]
    if full is None:
        full = _lattice(mesh, faces, sample_mm)
        for a in full:
            a.flags.writeable = False
        mesh._cache[key] = full
    if near is None:
        return full
    keep = near[full[1]]
    return full[0][keep], full[1][keep]


def tree(points: np.ndarray) -> cKDTree:
    """A KD-tree of ``points`` (n, 3) split at the cells' midpoints, not at the points' medians.

    Lattice samples of a surface are many points on few planes and lines (with duplicates along shared edges); on
    them SciPy's default median-balanced, compacted tree is pathological: a capped nearest-point query of the default
    foot's envelope grid (1.4 M points, 604 k samples, 34 mm cap) took 63 s with it and 3.5 s with this one, with
    the same distances and nearest points (indices may differ only between coincident samples)."""
    return cKDTree(points, balanced_tree=False, compact_nodes=False)


def surface_tree(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray, sample_mm: float):
    """KD-tree (:func:`tree`) of points sampled every ``sample_mm`` on the triangles near the box [lo, hi]."""
    return tree(lattice_samples(mesh, sample_mm, lo, hi)[0])


def grid_points(origin: np.ndarray, spacing: float, dims) -> np.ndarray:
    """Coordinates of a regular grid's points, shape (nx, ny, nz, 3), indexed [x, y, z]."""
    axes = [origin[i] + spacing * np.arange(dims[i]) for i in range(3)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)


def surface_samples(mesh: trimesh.Trimesh, sample_mm: float) -> np.ndarray:
    """Points on every triangle of ``mesh``, no farther apart than about ``sample_mm``."""
    lo, hi = mesh.bounds
    return surface_tree(mesh, lo, hi, sample_mm).data


def distance(tree, points: np.ndarray, cap_mm: float) -> np.ndarray:
    """Distance (mm) from each point to the nearest sample of ``tree``, no more than ``cap_mm``."""
    dist, _ = tree.query(points, distance_upper_bound=cap_mm, workers=-1)
    return np.minimum(dist, cap_mm)


def nearest(samples: np.ndarray, P: np.ndarray, cap: float) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point to the nearest of ``samples`` (at most ``cap``) and that sample's index (−1 if none)."""
    d, i = tree(samples).query(P, distance_upper_bound=cap, workers=-1)
    found = np.isfinite(d)
    return np.where(found, d, cap), np.where(found, i, -1)


def closed_level_set(field: np.ndarray, origin: np.ndarray, spacing: float) -> trimesh.Trimesh | None:
    """Closed surface of {field > 0} (grid indexed [x, y, z]); the grid's outer layer is forced outside."""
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


def rebuild(mesh: trimesh.Trimesh, spacing_mm: float, pad_mm: float = 2.0) -> trimesh.Trimesh:
    """A clean closed surface of the solid ``mesh`` encloses: the zero level set of its signed distance on a grid of
    ``spacing_mm`` (inside by exact column parity; distance to surface samples, exact within two spacings of the
    surface, where the level set is placed). For a solid joined by booleans, whose cut faces are slivers and steps
    that simplification cannot always keep untangled. Smooth parts move by a small fraction of the spacing; sharp
    edges and corners are rounded by about the spacing."""
    lo, hi = mesh.bounds
    origin = lo - pad_mm
    dims = np.ceil((hi + pad_mm - origin) / spacing_mm).astype(int) + 1
    P = grid_points(origin, spacing_mm, dims).reshape(-1, 3)
    d = distance(surface_tree(mesh, lo, hi, spacing_mm / 2), P, pad_mm + spacing_mm)
    band = np.flatnonzero(d < 2 * spacing_mm)
    exact = pv.PolyData(P[band]).compute_implicit_distance(polydata(mesh))["implicit_distance"]
    d[band] = np.abs(np.asarray(exact, dtype=float))
    d = d.reshape(tuple(dims))
    inside = grid_inside(mesh, origin, spacing_mm, dims)
    out = closed_level_set(np.where(inside, d, -d), origin, spacing_mm)
    if out is None:
        raise ValueError("the rebuilt surface does not close")
    return out
