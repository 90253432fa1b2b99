"""Exact triangle–triangle intersection checks between surfaces (not sampled), via pymeshlab/VCG."""

from __future__ import annotations

import numpy as np
import pymeshlab
import trimesh


def intersecting_faces(a: trimesh.Trimesh, b: trimesh.Trimesh | None = None) -> int:
    """Number of faces that intersect another face: within ``a`` alone, or between/within ``a`` and ``b``.

    The two surfaces are merged into one mesh (vertices shared only where they coincide exactly) and
    VCG's per-face triangle–triangle intersection test selects every face crossing another one; faces
    that merely share an edge or a vertex do not count.
    """
    ms = _merged([a] if b is None else [a, b])
    ms.compute_selection_by_self_intersections_per_face()
    return int(ms.current_mesh().selected_face_number())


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
    ms = _merged([a] + near)
    ms.compute_selection_by_self_intersections_per_face()
    return np.asarray(ms.current_mesh().face_selection_array()[:len(a.faces)], dtype=bool)


def _faces_in_box(mesh: trimesh.Trimesh, lo: np.ndarray, hi: np.ndarray, pad: float = 1e-6) -> trimesh.Trimesh:
    """The faces of ``mesh`` whose bounding boxes meet the box [lo, hi] (grown by ``pad``), with their vertices."""
    tri = mesh.triangles
    keep = np.all(tri.min(axis=1) <= hi + pad, axis=1) & np.all(tri.max(axis=1) >= lo - pad, axis=1)
    ids, faces = np.unique(mesh.faces[keep], return_inverse=True)
    return trimesh.Trimesh(mesh.vertices[ids], faces.reshape(-1, 3), process=False)


def _merged(meshes: list[trimesh.Trimesh]) -> pymeshlab.MeshSet:
    """One pymeshlab mesh of all ``meshes`` (faces in order), vertices shared only where they coincide."""
    mesh = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    mesh.merge_vertices(digits_vertex=9)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int32)))
    return ms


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
