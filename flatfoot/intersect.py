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
    if not len(a.faces):
        return 0
    ms = _merged([a] + list(others))
    ms.compute_selection_by_self_intersections_per_face()
    sel = ms.current_mesh().face_selection_array()
    return int(sel[:len(a.faces)].sum())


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
