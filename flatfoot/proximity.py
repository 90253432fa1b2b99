"""Signed distances between surfaces: how far apart two bones are, or how deep one pierces the other."""

from __future__ import annotations

import numpy as np
import pyvista as pv
import trimesh


def polydata(mesh: trimesh.Trimesh) -> pv.PolyData:
    """The same triangles as a pyvista surface (shared vertices, same winding)."""
    faces = np.hstack([np.full((len(mesh.faces), 1), 3), mesh.faces]).ravel()
    return pv.PolyData(np.asarray(mesh.vertices, dtype=float), faces)


def signed_gap(points: np.ndarray, mesh: trimesh.Trimesh | pv.PolyData) -> np.ndarray:
    """Distance from each point to ``mesh`` (mm): positive outside, negative inside.

    The distance is VTK's implicit poly-data distance. VTK reads the side from the normal at the
    closest point, which can be wrong where that point is on an edge or a vertex; so for a closed
    trimesh every point VTK calls inside is re-checked by ray casting (trimesh ``contains``). An open
    but consistently oriented surface (a skin cut at the hip) keeps VTK's side.
    """
    points = np.asarray(points, dtype=float)
    if len(points) == 0:
        return np.empty(0)
    surface = mesh if isinstance(mesh, pv.PolyData) else polydata(mesh)
    probe = pv.PolyData(points).compute_implicit_distance(surface)
    d = np.asarray(probe["implicit_distance"], dtype=float)
    if isinstance(mesh, trimesh.Trimesh) and mesh.is_watertight:
        inside = np.flatnonzero(d < 0)
        if len(inside):
            wrong = ~mesh.contains(points[inside])
            d[inside[wrong]] *= -1.0
    return d


def _near(points: np.ndarray, bounds: np.ndarray, margin: float) -> np.ndarray:
    return np.all((points >= bounds[0] - margin) & (points <= bounds[1] + margin), axis=1)


def min_gap(a: trimesh.Trimesh, b: trimesh.Trimesh, margin: float = 10.0) -> float:
    """Smallest signed gap between two closed surfaces (mm; negative = they overlap), inf beyond ``margin``.

    Vertices of ``a`` are measured against ``b`` and vice versa, so the value is exact to within the
    edge length of the finer mesh.
    """
    best = np.inf
    for p, q in ((a, b), (b, a)):
        near = _near(p.vertices, q.bounds, margin)
        if near.any():
            best = min(best, float(signed_gap(p.vertices[near], q).min()))
    return best if best <= margin else np.inf


def nearest_neighbours(bones: dict[str, trimesh.Trimesh], margin: float = 10.0) -> dict[str, tuple[str, float]]:
    """For each bone: (nearest other bone, signed gap in mm); ('', inf) if none is within ``margin``."""
    names = list(bones)
    out = {n: ("", np.inf) for n in names}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            g = min_gap(bones[a], bones[b], margin)
            for x, y in ((a, b), (b, a)):
                if g < out[x][1]:
                    out[x] = (y, g)
    return out


def skin_clearance(bones: dict[str, trimesh.Trimesh], skin: trimesh.Trimesh) -> dict[str, float]:
    """Per bone, the least soft-tissue thickness between it and the skin (mm; negative = it pierces the skin)."""
    surface = polydata(skin)
    return {n: float(-signed_gap(m.vertices, surface).max()) for n, m in bones.items()}
