"""Robust solid operations on closed surfaces through manifold3d (double precision): union, hull, plane cut."""

from __future__ import annotations

import manifold3d as mf
import numpy as np
import trimesh


def to_manifold(mesh: trimesh.Trimesh) -> mf.Manifold:
    m = mf.Manifold(mf.Mesh64(vert_properties=np.array(mesh.vertices, dtype=np.float64, order="C"),
                              tri_verts=np.array(mesh.faces, dtype=np.uint64, order="C")))
    if m.status() != mf.Error.NoError:
        raise ValueError(f"not a closed manifold surface ({m.status()})")
    return m


def from_manifold(m: mf.Manifold) -> trimesh.Trimesh:
    mesh = m.to_mesh64()
    return trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts, dtype=np.int64),
                           process=False)


def drop_slivers(mesh: trimesh.Trimesh, rel: float = 1e-3) -> trimesh.Trimesh:
    """Remove the tiny shells a boolean can leave where surfaces nearly coincide (|volume| < rel × largest)."""
    parts = mesh.split(only_watertight=False)
    if len(parts) <= 1:
        return mesh
    vols = np.array([abs(p.volume) for p in parts])
    keep = [p for p, v in zip(parts, vols) if v >= rel * vols.max()]
    return keep[0] if len(keep) == 1 else trimesh.util.concatenate(keep)


def union(meshes: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    return drop_slivers(from_manifold(mf.Manifold.batch_boolean([to_manifold(m) for m in meshes], mf.OpType.Add)))


def hull(points: np.ndarray) -> trimesh.Trimesh:
    return from_manifold(mf.Manifold.hull_points(np.asarray(points, dtype=np.float64)))


def keep_below(mesh: trimesh.Trimesh, normal: np.ndarray, offset: float) -> trimesh.Trimesh:
    """The part of a closed surface with normal·x ≤ offset, capped flat on the plane."""
    return from_manifold(to_manifold(mesh).trim_by_plane(-np.asarray(normal, dtype=float), -float(offset)))
