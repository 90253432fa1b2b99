"""Signed distances between surfaces: how far apart two bones are, or how deep one pierces the other."""

from __future__ import annotations

import numpy as np
import pyvista as pv
import trimesh

from flatfoot.interfaces import libigl


def polydata(mesh: trimesh.Trimesh) -> pv.PolyData:
    """The same triangles as a pyvista surface (shared vertices, same winding)."""
    faces = np.hstack([np.full((len(mesh.faces), 1), 3), mesh.faces]).ravel()
    return pv.PolyData(np.asarray(mesh.vertices, dtype=float), faces)


def _vertices_faces(mesh: trimesh.Trimesh | pv.PolyData) -> tuple[np.ndarray, np.ndarray]:
    if isinstance(mesh, pv.PolyData):
        return np.asarray(mesh.points, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64).reshape(-1, 4)[:, 1:]
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)


def distance_tree(mesh: trimesh.Trimesh | pv.PolyData) -> libigl.DistanceTree:
    """The surface's :class:`~flatfoot.interfaces.libigl.DistanceTree`, kept in trimesh's cache of the mesh (valid
    while its vertices and faces are) so that every query of one surface uses one tree; a pyvista surface's is built
    for the call."""
    if isinstance(mesh, pv.PolyData):
        return libigl.DistanceTree(*_vertices_faces(mesh))
    got = mesh._cache["flatfoot_distance_tree"]
    if got is None or not got.ready:
        got = libigl.DistanceTree(*_vertices_faces(mesh))
        mesh._cache["flatfoot_distance_tree"] = got
    return got


def _distance(points: np.ndarray, mesh: trimesh.Trimesh | pv.PolyData, sign) -> np.ndarray:
    points = np.ascontiguousarray(points, dtype=np.float64)
    if len(points) == 0:
        return np.empty(0)
    return distance_tree(mesh).query(points, sign)[0]


def unsigned_distance(points: np.ndarray, surface: trimesh.Trimesh | pv.PolyData) -> np.ndarray:
    """Distance from each point to the triangles of ``surface`` (mm), without a side (libigl's exact point–triangle
    distance)."""
    return np.abs(_distance(points, surface, libigl.UNSIGNED))


def signed_gap(points: np.ndarray, mesh: trimesh.Trimesh | pv.PolyData) -> np.ndarray:
    """Distance from each point to ``mesh`` (mm): positive outside, negative inside.

    libigl's exact point–triangle distance (over an AABB tree of the triangles), with the side from the
    angle-weighted pseudonormal of the closest feature — face, edge or vertex — which is exact for a closed,
    consistently oriented surface (Bærentzen & Aanæs 2005, IEEE TVCG 11:243). An open but consistently oriented
    surface (a skin cut at the shank) gets its side by the same rule.
    """
    return _distance(points, mesh, libigl.PSEUDONORMAL)


def signed_gap_and_closest(points: np.ndarray, mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """:func:`signed_gap` ``(k,)`` and each point's closest point on ``mesh`` ``(k, 3)`` (mm)."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    if len(points) == 0:
        return np.empty(0), np.empty((0, 3))
    return distance_tree(mesh).query(points, libigl.PSEUDONORMAL)


def near_box(points: np.ndarray, bounds: np.ndarray, margin: float) -> np.ndarray:
    """Which ``points`` lie inside the axis-aligned box ``bounds`` (2×3) grown by ``margin`` on every side."""
    return np.all((points >= bounds[0] - margin) & (points <= bounds[1] + margin), axis=1)


def min_gap(a: trimesh.Trimesh, b: trimesh.Trimesh, margin: float = 10.0) -> float:
    """Smallest signed gap between two closed surfaces (mm; negative = they overlap), inf beyond ``margin``.

    Vertices of ``a`` are measured against ``b`` and vice versa, so the value is exact to within the
    edge length of the finer mesh.
    """
    best = np.inf
    for p, q in ((a, b), (b, a)):
        near = near_box(p.vertices, q.bounds, margin)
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
    return {n: float(-signed_gap(m.vertices, skin).max()) for n, m in bones.items()}


def grid_inside(mesh: trimesh.Trimesh, origin: np.ndarray, spacing: float, dims: np.ndarray) -> np.ndarray:
    """Inside/outside of a closed surface at every point of a regular grid, by ray parity along z columns.

    Each triangle is intersected with the vertical lines of the grid columns under its xy-footprint
    (half-open edge rule, so a line through a shared edge counts once); a grid point is inside when an
    odd number of crossings lie below it. Exact up to floating point, and fast: work scales with the
    triangles' footprints, not with the number of grid points. Returns a bool array (nx, ny, nz).
    """
    nx, ny, nz = (int(d) for d in dims)
    T = np.asarray(mesh.triangles, dtype=float)
    gx = (T[:, :, 0] - origin[0]) / spacing
    gy = (T[:, :, 1] - origin[1]) / spacing
    ix0, ix1 = np.ceil(gx.min(axis=1)).astype(int), np.floor(gx.max(axis=1)).astype(int)
    iy0, iy1 = np.ceil(gy.min(axis=1)).astype(int), np.floor(gy.max(axis=1)).astype(int)
    ix0, iy0 = np.maximum(ix0, 0), np.maximum(iy0, 0)
    ix1, iy1 = np.minimum(ix1, nx - 1), np.minimum(iy1, ny - 1)
    wx, wy = np.maximum(ix1 - ix0 + 1, 0), np.maximum(iy1 - iy0 + 1, 0)
    count = wx * wy
    tri = np.repeat(np.arange(len(T)), count)
    local = np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
    cx = ix0[tri] + local % np.maximum(wx[tri], 1)
    cy = iy0[tri] + local // np.maximum(wx[tri], 1)
    px, py = cx.astype(float), cy.astype(float)
    ax, ay = gx[tri, 0], gy[tri, 0]
    bx, by = gx[tri, 1], gy[tri, 1]
    qx, qy = gx[tri, 2], gy[tri, 2]

    def edge(x0, y0, x1, y1):
        return (x1 - x0) * (py - y0) - (y1 - y0) * (px - x0)

    w0, w1, w2 = edge(bx, by, qx, qy), edge(qx, qy, ax, ay), edge(ax, ay, bx, by)
    area = w0 + w1 + w2

    def owns(w, x0, y0, x1, y1):  # top-left rule: points on an edge belong to one side only
        dx, dy = x1 - x0, y1 - y0
        top_left = (dy > 0) | ((dy == 0) & (dx < 0))
        return (w > 0) | ((w == 0) & top_left)

    pos = owns(w0, bx, by, qx, qy) & owns(w1, qx, qy, ax, ay) & owns(w2, ax, ay, bx, by) & (area > 0)
    neg = owns(-w0, qx, qy, bx, by) & owns(-w1, ax, ay, qx, qy) & owns(-w2, bx, by, ax, ay) & (area < 0)
    hit = pos | neg
    l0, l1, l2 = w0[hit] / area[hit], w1[hit] / area[hit], w2[hit] / area[hit]
    z = l0 * T[tri[hit], 0, 2] + l1 * T[tri[hit], 1, 2] + l2 * T[tri[hit], 2, 2]
    kz = np.clip(np.ceil((z - origin[2]) / spacing).astype(int), 0, nz)  # first grid index above the crossing
    col = cx[hit] * ny + cy[hit]
    hist = np.zeros((nx * ny, nz + 1), dtype=np.int32)
    np.add.at(hist, (col, kz), 1)
    below = np.cumsum(hist, axis=1)[:, :nz]
    return (below % 2 == 1).reshape(nx, ny, nz)
