"""Exact triangle–triangle intersection checks between surfaces (not sampled), via VCG
(:mod:`flatfoot.interfaces.pymeshlab`)."""

from __future__ import annotations

import numpy as np
import trimesh

from flatfoot.interfaces import pymeshlab as vcg


def intersecting_faces(a: trimesh.Trimesh, b: trimesh.Trimesh | None = None) -> int:
    """Number of faces that intersect another face: within ``a`` alone, or between/within ``a`` and ``b``.

    The two surfaces are merged into one mesh (vertices shared only where they coincide exactly) and
    VCG's per-face triangle–triangle intersection test selects every face crossing another one; faces
    that merely share an edge or a vertex do not count, nor do faces that only touch (each selected face is confirmed
    by :func:`_cross_beyond_touching`, as in :func:`crossing_face_mask`).
    """
    merged = _merged([a] if b is None else [a, b])
    flagged = np.flatnonzero(vcg.self_intersection_mask(merged))
    if not len(flagged):
        return 0
    return int(_cross_beyond_touching(merged, [], flagged).sum())


def crossing_faces(a: trimesh.Trimesh, others: list[trimesh.Trimesh]) -> int:
    """Number of faces of ``a`` that intersect another face of ``a`` or a face of ``others`` (exact VCG test)."""
    return int(crossing_face_mask(a, others).sum())


def crossing_face_mask(a: trimesh.Trimesh, others: list[trimesh.Trimesh]) -> np.ndarray:
    """Per face of ``a``: whether it intersects another face of ``a`` or a face of ``others`` (exact VCG test).

    Only the faces of ``others`` whose bounding boxes meet that of ``a`` take part: no other face can meet one of
    ``a``'s, so the answer is the same as with whole surfaces, at a fraction of the cost.
    """
    if not len(a.faces):
        return np.zeros(0, dtype=bool)
    lo, hi = a.bounds
    near = [m for m in (_faces_in_box(o, lo, hi) for o in others) if len(m.faces)]
    mask = vcg.self_intersection_mask(_merged([a] + near))[:len(a.faces)]
    if mask.any():
        mask[mask] = _cross_beyond_touching(a, near, np.flatnonzero(mask))
    return mask


def _cross_beyond_touching(a: trimesh.Trimesh, others: list[trimesh.Trimesh], faces: np.ndarray,
                           shrink: float = 1e-6) -> np.ndarray:
    """For each of ``faces`` of ``a`` (flagged by VCG): whether it still crosses another face of ``a`` or a face of
    ``others`` when both triangles are shrunk about their centroids by ``shrink`` of their size.

    VCG's test decides by the rounding of the coordinates where two faces only touch: neighbours that share an edge
    and lie in one plane (the two triangles of each wall quad of a strap), or faces that share a vertex. On the
    default foot, moving the surfaces by 1e-11 mm turned two such touching wall faces of one strap into a "crossing",
    which raised the strap by another 0.5 mm and, structure after structure, moved tendons by up to 11 mm. Shrunk
    copies of touching faces are apart by about ``shrink`` of their size, so only faces that cross by more than that
    count. The test: some edge of one triangle passes through the inside of the other (Möller–Trumbore), which holds
    for every pair of crossing triangles that are not coplanar."""
    T = a.triangles[faces]
    pool = np.concatenate([a.triangles] + [o.triangles for o in others])
    lo_t, hi_t = T.min(axis=1), T.max(axis=1)
    lo_p, hi_p = pool.min(axis=1), pool.max(axis=1)
    near = np.flatnonzero(np.all((lo_p <= hi_t.max(axis=0)) & (hi_p >= lo_t.min(axis=0)), axis=1))
    meets = np.all((lo_t[:, None] <= hi_p[near][None]) & (hi_t[:, None] >= lo_p[near][None]), axis=2)
    meets &= near[None, :] != faces[:, None]  # not with itself (a's faces come first in the pool)
    i, j = np.nonzero(meets)
    if not len(i):
        return np.zeros(len(faces), dtype=bool)
    X, Y = _shrunk(T[i], shrink), _shrunk(pool[near[j]], shrink)
    hit = _edges_pierce(X, Y) | _edges_pierce(Y, X)
    out = np.zeros(len(faces), dtype=bool)
    out[i[hit]] = True
    return out


def _shrunk(T: np.ndarray, s: float) -> np.ndarray:
    c = T.mean(axis=1, keepdims=True)
    return c + (1.0 - s) * (T - c)


def _edges_pierce(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """Per pair k: whether one of the three edges of triangle X[k] passes through the inside of triangle Y[k]."""
    A, B, C = Y[:, 0], Y[:, 1], Y[:, 2]
    e1, e2 = B - A, C - A
    hit = np.zeros(len(X), dtype=bool)
    size = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1)
    for p, q in ((0, 1), (1, 2), (2, 0)):
        P0, d = X[:, p], X[:, q] - X[:, p]
        h = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, h)
        ok = np.abs(det) > 1e-12 * size * np.linalg.norm(d, axis=1)  # the edge is not parallel to Y's plane
        f = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        r = P0 - A
        u = f * np.einsum("ij,ij->i", r, h)
        qv = np.cross(r, e1)
        v = f * np.einsum("ij,ij->i", d, qv)
        t = f * np.einsum("ij,ij->i", e2, qv)
        hit |= ok & (u > 0) & (v > 0) & (u + v < 1) & (t > 0) & (t < 1)
    return hit


def _faces_in_box(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray, pad: float = 1e-6) -> trimesh.Trimesh:
    """The faces of ``mesh`` whose bounding boxes meet the box [lo, hi] (grown by ``pad``), with their vertices."""
    tri = mesh.triangles
    keep = np.all(tri.min(axis=1) <= hi + pad, axis=1) & np.all(tri.max(axis=1) >= lo - pad, axis=1)
    ids, faces = np.unique(mesh.faces[keep], return_inverse=True)
    return trimesh.Trimesh(mesh.vertices[ids], faces.reshape(-1, 3), process=False)


def _merged(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    """One surface of all ``meshes`` (faces in order), vertices shared only where they coincide."""
    mesh = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    mesh.merge_vertices(digits_vertex=9)
    return mesh


def boxes_overlap(a: trimesh.Trimesh, b: trimesh.Trimesh, margin: float = 0.0) -> bool:
    return box_meets(a, *b.bounds, margin)


def box_meets(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray, margin: float = 0.0) -> bool:
    """Whether the bounding box of ``mesh`` meets the box [lo, hi] grown by ``margin``."""
    b = mesh.bounds
    return bool(np.all(b[0] <= hi + margin) and np.all(b[1] >= lo - margin))


def intersection_count(surfaces: dict[str, trimesh.Trimesh]) -> dict[tuple[str, str], int]:
    """Intersecting faces for every pair of surfaces whose bounding boxes overlap, and within each surface."""
    names = list(surfaces)
    own = {n: intersecting_faces(m) for n, m in surfaces.items()}
    out = {(n, n): k for n, k in own.items() if k}
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if boxes_overlap(surfaces[a], surfaces[b]):
                k = intersecting_faces(surfaces[a], surfaces[b]) - own[a] - own[b]
                if k > 0:
                    out[(a, b)] = k
    return out
