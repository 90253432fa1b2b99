"""Bone segments: the grouping of bones into the model's rigid-ish units, read from ``data/segments.csv``
(:func:`flatfoot.patient.bones.segment_table`).

The default table fuses each toe's phalanges into one segment (the paper's 17 foot segments: 7 tarsals,
5 metatarsals, 5 toes, plus the distal tibia and fibula). A segment of several bones is their solid
union, with every joint bridged by a connector — the convex hull of the two facing joint surfaces —
after touching neighbours have been opened slightly, so the segment is one smooth closed surface.
"""

from __future__ import annotations

import numpy as np
import trimesh

from flatfoot.geometry import proximity
from flatfoot.interfaces import manifold
from flatfoot.surfaces import gaps
from flatfoot.surfaces.repair import SurfaceError


def joint_connector(a: trimesh.Trimesh, b: trimesh.Trimesh, reach_mm: float) -> trimesh.Trimesh | None:
    """Convex hull of the parts of ``a`` and ``b`` within ``reach_mm`` of each other, or None if none are."""
    pa = a.vertices[proximity.signed_gap(a.vertices, b) < reach_mm]
    pb = b.vertices[proximity.signed_gap(b.vertices, a) < reach_mm]
    if len(pa) < 3 or len(pb) < 3:
        return None
    return manifold.hull(np.vstack([pa, pb]))


def fuse(name: str, meshes: list[trimesh.Trimesh], reach_mm: float = 1.5, max_gap_mm: float = 5.0,
         open_mm: float = 0.5) -> trimesh.Trimesh:
    """One closed surface for a segment made of several bones (given proximal to distal).

    Neighbours that touch or interpenetrate are first carved ``open_mm`` apart (:func:`gaps.carve_pair`),
    then every joint is bridged by a connector and the pieces are united. Uniting interpenetrating
    bones directly leaves a sharp crease with thin folds along their intersection curve, which
    simplification later folds over itself (measured on the default foot's hallux: 119 creases sharper
    than 120°, 9 self-intersecting faces after simplification); the bridged union has none.
    """
    if len(meshes) == 1:
        return meshes[0]
    parts = list(meshes)
    for i in range(len(parts) - 1):
        if proximity.min_gap(parts[i], parts[i + 1], margin=open_mm + 2.0) < open_mm:
            parts[i], parts[i + 1] = gaps.carve_pair(parts[i], parts[i + 1], open_mm)
    pieces = list(parts)
    for a, b in zip(parts[:-1], parts[1:]):
        gap = proximity.min_gap(a, b, margin=max_gap_mm)
        if not np.isfinite(gap):
            raise SurfaceError(f"segment '{name}': two of its bones are more than {max_gap_mm} mm apart; they "
                               "cannot be fused (keep them separate in the segment table)")
        connector = joint_connector(a, b, max(gap, 0.0) + reach_mm)
        if connector is not None:
            pieces.append(connector)
    fused = manifold.union(pieces)
    if fused.body_count != 1 or not fused.is_watertight:
        raise SurfaceError(f"segment '{name}': the union of its bones is not one closed surface "
                           f"({fused.body_count} pieces)")
    return fused


def build_segments(bones: dict[str, trimesh.Trimesh], table: dict[str, tuple[str, str]]) -> dict[str, trimesh.Trimesh]:
    """Segment name → closed surface, in the order of the bones; bones missing from the table are an error."""
    missing = [b for b in bones if b not in table]
    if missing:
        raise SurfaceError(f"segment table: no segment for bone '{missing[0]}'")
    members: dict[str, list[str]] = {}
    for bone in bones:
        members.setdefault(table[bone][0], []).append(bone)
    return {seg: fuse(seg, [bones[b] for b in names]) for seg, names in members.items()}
