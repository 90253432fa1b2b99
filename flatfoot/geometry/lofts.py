"""Triangle strips between polylines and loops: the walls of ligament, tendon and fascia volumes.

A loft joins two rows of points that already exist (bone patch boundaries, path rings) without adding any, so the
structure shares those points with the bones. ``zipper`` stitches two open chains by their normalised arc length,
``zipper_loops`` two closed loops by their angle around an axis; ``prism`` thickens a height-field sheet.
"""

from __future__ import annotations

import mapbox_earcut
import numpy as np
import trimesh


class TriangulationError(ValueError):
    """A polygon that ear clipping cannot triangulate with all its vertices."""


def triangulate_polygon(uv: np.ndarray, ends) -> np.ndarray:
    """Triangles of a 2-D polygon (outer ring, then holes; ``ends`` = cumulative ring lengths) using every vertex.

    Ear clipping (mapbox-earcut) drops a vertex lying on the straight line between its neighbours (a zero-area
    ear), so the triangle edge spanning it would not conform to the outline; each such vertex is put back by
    splitting the triangle whose edge it lies on.
    """
    tri = np.asarray(mapbox_earcut.triangulate_float64(np.asarray(uv, float), np.asarray(ends, np.uint32)),
                     dtype=np.int64).reshape(-1, 3)
    if len(tri) == 0:
        raise TriangulationError("could not be triangulated")
    return delaunay_flips(_restore_dropped_vertices(tri, uv), uv)


def _angle(uv: np.ndarray, at: int, a: int, b: int) -> float:
    u, v = uv[a] - uv[at], uv[b] - uv[at]
    return float(np.arctan2(abs(u[0] * v[1] - u[1] * v[0]), u @ v))


def _signed_area(uv: np.ndarray, t) -> float:
    a, b, c = uv[list(t)]
    return 0.5 * float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def delaunay_flips(tri: np.ndarray, uv: np.ndarray, max_passes: int = 1000) -> np.ndarray:
    """Lawson's edge flips: every inner edge whose two opposite angles add up to more than π is flipped (when the
    two triangles form a convex quad), until none is left — the constrained Delaunay triangulation of the same
    vertices and outline, which maximises the smallest angle. Ear clipping alone left slivers 0.0003 mm high in the
    skin's cap, and TetGen put a Steiner point on one of them (a zero-volume tet). Orientation is kept."""
    tri = [tuple(int(i) for i in t) for t in tri]
    for _ in range(max_passes):
        owners: dict[tuple[int, int], list[tuple[int, int]]] = {}
        for k, t in enumerate(tri):
            for j in range(3):
                a, b, c = t[j], t[(j + 1) % 3], t[(j + 2) % 3]
                owners.setdefault((min(a, b), max(a, b)), []).append((k, c))
        touched, flipped = set(), False
        for (a, b), own in owners.items():
            if len(own) != 2 or own[0][0] in touched or own[1][0] in touched:
                continue
            (k1, c), (k2, d) = own
            if _angle(uv, c, a, b) + _angle(uv, d, a, b) <= np.pi + 1e-12:
                continue
            sign = np.sign(_signed_area(uv, tri[k1]))
            new = [(c, d, a), (d, c, b)]
            areas = [_signed_area(uv, t) for t in new]
            if min(abs(x) for x in areas) < 1e-14 or len({np.sign(x) for x in areas}) != 1:
                continue  # not a convex quad: the flip would fold
            tri[k1], tri[k2] = [t if np.sign(x) == sign else (t[0], t[2], t[1]) for t, x in zip(new, areas)]
            touched |= {k1, k2}
            flipped = True
        if not flipped:
            return np.array(tri, dtype=np.int64).reshape(-1, 3)
    raise TriangulationError(f"edge flips did not settle within {max_passes} passes")


def _restore_dropped_vertices(tri: np.ndarray, uv: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    tri = [tuple(t) for t in tri]
    for v in sorted(set(range(len(uv))) - {i for t in tri for i in t}):
        p = uv[v]
        for k, t in enumerate(tri):
            for j in range(3):
                a, b, c = t[j], t[(j + 1) % 3], t[(j + 2) % 3]
                ab = uv[b] - uv[a]
                s = (p - uv[a]) @ ab / (ab @ ab)
                if 0 < s < 1 and np.linalg.norm(uv[a] + s * ab - p) < tol * max(1.0, np.linalg.norm(ab)):
                    tri[k:k + 1] = [(a, v, c), (v, b, c)]
                    break
            else:
                continue
            break
        else:
            raise TriangulationError(f"triangulation left out vertex {v}, which lies on no triangle edge")
    return np.array(tri, dtype=np.int64).reshape(-1, 3)


def arclength(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length of a polyline, normalised to [0, 1] (0…1 evenly if it has no length)."""
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))]
    return s / s[-1] if s[-1] > 0 else np.linspace(0.0, 1.0, len(points))


def resample(points: np.ndarray, m: int) -> np.ndarray:
    """``m`` points evenly spaced by arc length along a polyline (first and last kept)."""
    s = arclength(points)
    t = np.linspace(0.0, 1.0, m)
    return np.column_stack([np.interp(t, s, points[:, k]) for k in range(points.shape[1])])


def zipper(p: np.ndarray, q: np.ndarray, sp: np.ndarray, sq: np.ndarray) -> np.ndarray:
    """Triangles (indices into p, then q offset by len(p)) joining chains p and q with parameters sp, sq.

    Orientation: seen with p on the left of q and both running upward, the triangles are counter-clockwise.
    """
    i = j = 0
    out = []
    off = len(p)
    while i < len(p) - 1 or j < len(q) - 1:
        advance_p = j == len(q) - 1 or (i < len(p) - 1 and sp[i + 1] <= sq[j + 1])
        if advance_p:
            out.append((i, off + j, i + 1))
            i += 1
        else:
            out.append((i, off + j, off + j + 1))
            j += 1
    return np.array(out, dtype=np.int64).reshape(-1, 3)


def _angles(points: np.ndarray, centre: np.ndarray, axis: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Angle of each point about ``axis`` through ``centre``, from the direction of ``ref`` (so the result does
    not depend on how the scene is oriented)."""
    e1 = ref - centre
    e1 = e1 - (e1 @ axis) * axis
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(axis, e1)
    r = points - centre
    return np.arctan2(r @ e2, r @ e1)


def _loop_parameter(points: np.ndarray, centre: np.ndarray, axis: np.ndarray,
                    ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Order of a loop starting at its vertex of smallest angle, and its unwrapped angle in [0, 1)."""
    a = _angles(points, centre, axis, ref)
    if np.mean(np.diff(np.unwrap(a))) < 0:
        raise ValueError("loop runs clockwise about the axis")
    start = int(np.argmin(np.mod(a, 2 * np.pi)))
    order = np.roll(np.arange(len(points)), -start)
    u = np.unwrap(a[order])
    u = (u - u[0]) / (2 * np.pi)
    return order, u


def zipper_loops(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Triangles joining two closed loops that both run counter-clockwise about ``axis``; indices into a then b.

    Each loop is cut at its vertex of smallest angle about the common centre (measured from a's first vertex) and
    the two open chains (each closed by repeating its first vertex) are stitched by angle.
    """
    centre = np.vstack([a, b]).mean(axis=0)
    oa, ua = _loop_parameter(a, centre, axis, a[0])
    ob, ub = _loop_parameter(b, centre, axis, a[0])
    ia, ib = np.r_[oa, oa[0]], np.r_[ob, ob[0]]
    sa, sb = np.r_[ua, 1.0], np.r_[ub, 1.0]
    tri = zipper(a[ia], b[ib], sa, sb)
    idx = np.r_[ia, len(a) + ib]
    return idx[tri]


def prism(vertices: np.ndarray, faces: np.ndarray, n: np.ndarray, thickness) -> trimesh.Trimesh:
    """Closed solid between a sheet (an open disk facing ``n``) and its copy moved ``thickness`` along ``n``
    (one value, or one per vertex).

    The sheet's vertices come first in the result (so bone patch vertices keep their coordinates exactly).
    """
    nv = len(vertices)
    top = vertices + np.reshape(thickness, (-1, 1)) * n
    e = np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    rim = e[cnt[inv.ravel()] == 1]  # boundary edges, in the sheet's orientation
    i, j = rim[:, 0], rim[:, 1]
    walls = np.vstack([np.c_[i, j, j + nv], np.c_[i, j + nv, i + nv]])
    all_faces = np.vstack([faces[:, ::-1], faces + nv, walls])
    return trimesh.Trimesh(np.vstack([vertices, top]), all_faces, process=False)
