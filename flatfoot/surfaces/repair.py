"""Repair of one segmented surface: duplicate vertices, null faces, stray components, winding, small holes.

Every step is counted in a :class:`RepairReport`; what cannot be repaired raises :class:`SurfaceError`
with the file and the defect.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import trimesh

from flatfoot.interfaces import pymeshlab as vcg


class SurfaceError(ValueError):
    """A surface cannot be made usable; the message names the file (or structure) and the defect."""


@dataclass
class RepairReport:
    merged_vertices: int = 0
    null_faces: int = 0
    duplicate_faces: int = 0
    dropped_components: int = 0
    dropped_faces: int = 0
    flipped: bool = False
    holes_filled: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


def _boundary_loops(mesh: trimesh.Trimesh) -> int:
    """Number of open-boundary edges (edges used by one face only)."""
    edges = np.sort(mesh.edges, axis=1)
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int((counts == 1).sum())


def repair_surface(mesh: trimesh.Trimesh, where: str | Path, closed: bool = True,
                   max_hole_edges: int = 30) -> tuple[trimesh.Trimesh, RepairReport]:
    """A repaired copy of ``mesh`` and what was done.

    ``closed=False`` keeps open boundaries (a skin cut at the hip is open until the shank cut closes it)
    and then keeps the largest component by area; a closed surface keeps its largest by volume.
    """
    rep = RepairReport()
    m = trimesh.Trimesh(np.asarray(mesh.vertices, dtype=float), np.asarray(mesh.faces), process=False)
    n0 = len(m.vertices)
    m.merge_vertices()
    rep.merged_vertices = n0 - len(m.vertices)
    keep = m.nondegenerate_faces(height=1e-9)
    rep.null_faces = int((~keep).sum())
    m.update_faces(keep)
    unique = m.unique_faces()
    rep.duplicate_faces = int(len(m.faces) - unique.sum())
    m.update_faces(unique)
    m.remove_unreferenced_vertices()
    parts = m.split(only_watertight=False)
    if len(parts) == 0:
        raise SurfaceError(f"{where}: no triangles left after removing null faces")
    if len(parts) > 1:
        size = [abs(p.volume) if closed and p.is_watertight else p.area for p in parts]
        main = int(np.argmax(size))
        rep.dropped_components = len(parts) - 1
        rep.dropped_faces = int(sum(len(p.faces) for k, p in enumerate(parts) if k != main))
        m = parts[main]
    if not m.is_winding_consistent:
        trimesh.repair.fix_winding(m)
        if not m.is_winding_consistent:
            raise SurfaceError(f"{where}: triangle winding cannot be made consistent (non-orientable surface)")
    if closed and not m.is_watertight:
        open_edges = _boundary_loops(m)
        if open_edges <= max_hole_edges * 4:
            before = open_edges
            trimesh.repair.fill_holes(m)
            rep.holes_filled = before - _boundary_loops(m)
        if not m.is_watertight:
            raise SurfaceError(f"{where}: not closed: {_boundary_loops(m)} open-boundary edges remain after filling "
                               f"holes up to {max_hole_edges} edges; close the surface in the segmentation")
    if not closed and _outward_flux(m) < 0:  # an open skin has no volume sign: its normals must face away from
        # its own centroid on the whole (an inside-out skin, e.g. mirrored by hand, is turned round); a new mesh,
        # as trimesh's invert() negates cached normals that the reversed faces have already flipped
        m = trimesh.Trimesh(m.vertices, np.asarray(m.faces)[:, ::-1], process=False)
        rep.flipped = True
    if closed:
        if m.volume < 0:
            m.invert()
            rep.flipped = True
        edges = np.sort(m.edges, axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        if (counts > 2).any():
            raise SurfaceError(f"{where}: {int((counts > 2).sum())} non-manifold edges (shared by more than two faces)")
    return m, rep


def _outward_flux(m: trimesh.Trimesh) -> float:
    """Σ_f A_f n_f · (x_f − c) over the faces (c: the vertices' centroid): positive when the normals face outward on
    the whole, for a closed surface 3 × its volume, and for an open one (a skin cut at the hip) still its sign."""
    return float(np.einsum("f,fi,fi->", m.area_faces, m.face_normals, m.triangles_center - m.vertices.mean(axis=0)))


def limit_faces(surfaces: dict[str, trimesh.Trimesh], max_faces: int) -> tuple[dict[str, trimesh.Trimesh], list[str]]:
    """Each surface with more than ``max_faces`` faces decimated to about that many (quadric edge collapse keeping
    topology, :func:`flatfoot.interfaces.pymeshlab.quadric_decimate`), and a note per decimated surface
    (``name: before → after faces``); the others unchanged. A segmentation finer than chapter 1 can use costs its
    repair minutes and keeps sub-millimetre slivers it would refuse."""
    out, notes = dict(surfaces), []
    for name, mesh in surfaces.items():
        if len(mesh.faces) > max_faces:
            out[name] = vcg.quadric_decimate(mesh, max_faces)
            notes.append(f"{name}: {len(mesh.faces):,} → {len(out[name].faces):,} faces")
    return out, notes


def self_intersecting_faces(mesh: trimesh.Trimesh) -> np.ndarray:
    """Indices of the faces that cross another face of the same surface (VCG's exact triangle test)."""
    return np.flatnonzero(vcg.self_intersection_mask(mesh))


def remove_self_intersections(mesh: trimesh.Trimesh, where: str | Path, max_rounds: int = 4,
                              ring: int = 1) -> tuple[trimesh.Trimesh, int]:
    """Cut out the faces that cross each other (with ``ring`` rings of neighbours) and re-close the holes.

    A round deletes the crossing faces and their neighbours and fills each hole with a fan of new
    triangles (pymeshlab's hole closing, which refuses fills that would self-intersect); rounds repeat
    until nothing crosses. Returns the surface and the number of crossing faces found at the start.
    Raises :class:`SurfaceError` when the surface still self-intersects or cannot be re-closed.
    """
    bad = self_intersecting_faces(mesh)
    found = len(bad)
    m = mesh
    for _ in range(max_rounds):
        if not len(bad):
            break
        m = vcg.cut_crossings_and_close(m, ring)
        m.merge_vertices()
        if not m.is_watertight:
            raise SurfaceError(f"{where}: removing {found} self-intersecting faces left holes that cannot be closed")
        if m.volume < 0:
            m.invert()
        bad = self_intersecting_faces(m)
    if len(bad):
        raise SurfaceError(f"{where}: {len(bad)} faces still cross each other after {max_rounds} rounds of repair")
    return m, found


def umbrella_operator(mesh: trimesh.Trimesh) -> sp.csr_matrix:
    """One step of umbrella smoothing, x ← ½ (x + mean of neighbours), as a sparse operator."""
    e = mesh.edges_unique
    n = len(mesh.vertices)
    A = sp.coo_matrix((np.ones(2 * len(e)), (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n)).tocsr()
    deg = np.asarray(A.sum(axis=1)).ravel()
    return (0.5 * sp.identity(n) + 0.5 * sp.diags(1.0 / np.maximum(deg, 1)) @ A).tocsr()
