"""Attachment patches: the bone surface faces a ligament, tendon or fascia band is fixed to (paper §II.B).

The paper's authors picked "several nodes on the bone surfaces" by hand. Here a rule picks them from the foot
frame, so that it means the same on any patient: a patch is a small disk of whole faces of one bone, facing the
structure's side (``dorsal``, ``plantar``, ``medial``…) with free soft tissue above it, placed where the two bones a
ligament spans come closest on that side (``nearest``), or at the bone's extreme point in a direction (``extreme``).
Patches are whole faces so the structure's end faces *are* bone faces and share their nodes in the volume mesh.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from flatfoot.geometry import proximity
from flatfoot.geometry.intersect import box_meets
from flatfoot.interfaces import libigl
from flatfoot.patient import anatomy


class AttachmentError(ValueError):
    """A structure whose attachment rule finds no admissible place on a bone."""


@dataclass
class Patch:
    bone: str
    vertex: int  #: the attachment vertex (index into the bone's vertices)
    faces: np.ndarray  #: indices of the bone faces that form the patch (a disk)
    loop: np.ndarray  #: boundary vertices of the patch in order, counter-clockwise seen from outside the bone

    def centre(self, mesh: trimesh.Trimesh) -> np.ndarray:
        return mesh.vertices[np.unique(mesh.faces[self.faces])].mean(axis=0)


class Obstacles:
    """Closed surfaces that rays and distances are tested against (bones, then each structure as it is built)."""
    def __init__(self, meshes: dict[str, trimesh.Trimesh]):
        self.meshes: dict[str, trimesh.Trimesh] = {}
        self._trees: dict[str, libigl.RayTree] = {}  #: per surface: libigl's AABB tree of its triangles
        self.version = 0  #: changes whenever a surface is added, so caches of distances know they are stale
        self.grid_cache: dict = {}  #: routing's distance grids of this set of surfaces (and of the skin)
        self.shared: dict[str, tuple] = {}  #: structures: vertex ranges copied from their bones (routing skips them)
        for name, mesh in meshes.items():
            self.add(name, mesh)

    def add(self, name: str, mesh: trimesh.Trimesh, shared: tuple = ()) -> None:
        self.meshes[name] = mesh
        self.shared[name] = tuple(shared)
        V, F = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
        self._trees[name] = libigl.RayTree(V, F)
        self.version += 1

    def remove(self, name: str) -> None:
        """Take a surface out again (a structure lifted to make room for another)."""
        del self.meshes[name], self._trees[name], self.shared[name]
        self.version += 1

    def near(self, lo: np.ndarray, hi: np.ndarray, margin: float = 0.0) -> list[trimesh.Trimesh]:
        """The surfaces whose bounding boxes meet the box [lo, hi] grown by ``margin``."""
        return [m for m in self.meshes.values() if box_meets(m, lo, hi, margin)]

    def first_hit(self, origins: np.ndarray, direction: np.ndarray, max_dist: float,
                  skip: tuple[str, ...] = ()) -> np.ndarray:
        """Distance along ``direction`` (a unit vector) from each origin to the first surface within ``max_dist``
        (inf if none), by libigl's ray–triangle test over each surface's AABB tree."""
        origins = np.atleast_2d(origins)
        out = np.full(len(origins), np.inf)
        if not len(origins):
            return out
        lo = np.minimum(origins.min(0), (origins + max_dist * direction).min(0))
        hi = np.maximum(origins.max(0), (origins + max_dist * direction).max(0))
        origins = np.ascontiguousarray(origins, dtype=np.float64)
        dirs = np.ascontiguousarray(np.tile(np.asarray(direction, dtype=np.float64), (len(origins), 1)))
        for name, mesh in self.meshes.items():
            if name in skip or not box_meets(mesh, lo, hi):
                continue
            face, t, _ = self._trees[name].first_hit(origins, dirs)
            hit = (face >= 0) & (t > 0)
            out[hit] = np.minimum(out[hit], t[hit])
        out[out > max_dist] = np.inf
        return out

    def distance(self, points: np.ndarray, cap: float) -> np.ndarray:
        """Distance from each point to the nearest obstacle surface (at most ``cap``)."""
        points = np.atleast_2d(points)
        out = np.full(len(points), float(cap))
        if not len(points):
            return out
        lo, hi = points.min(0) - cap, points.max(0) + cap
        for mesh in self.meshes.values():
            if not box_meets(mesh, lo, hi):
                continue
            out = np.minimum(out, proximity.unsigned_distance(points, mesh))
        return out


def _star(mesh: trimesh.Trimesh, v: int) -> np.ndarray:
    f = mesh.vertex_faces[v]
    return f[f >= 0]


def boundary_loop(mesh: trimesh.Trimesh, faces: np.ndarray) -> np.ndarray | None:
    """Ordered boundary vertices of a face set if it is a disk (one boundary loop), else None."""
    tri = mesh.faces[faces]
    e = np.vstack([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    key = np.sort(e, axis=1)
    _, inv, cnt = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    edges = e[cnt[inv.ravel()] == 1]
    if not len(edges):
        return None
    nxt = dict(zip(edges[:, 0].tolist(), edges[:, 1].tolist()))
    if len(nxt) != len(edges):
        return None
    start = int(edges[0, 0])
    loop = [start]
    while True:
        v = nxt.get(loop[-1])
        if v is None:
            return None
        if v == start:
            break
        loop.append(v)
        if len(loop) > len(edges):
            return None
    if len(loop) != len(edges):
        return None
    # a disk: Euler characteristic V - E + F = 1
    V = len(np.unique(tri))
    E = len(cnt)
    return np.array(loop) if V - E + len(faces) == 1 else None


def taken_nodes(mesh: trimesh.Trimesh, used: np.ndarray) -> np.ndarray:
    """Per vertex: whether it belongs to a used (patch) face."""
    taken = np.zeros(len(mesh.vertices), dtype=bool)
    taken[mesh.faces[used].ravel()] = True
    return taken


def ring_free(mesh: trimesh.Trimesh, vertices: np.ndarray, used: np.ndarray, min_faces: int = 3) -> np.ndarray:
    """Per vertex of ``vertices``: whether it can centre a patch sharing no node with a used (patch) face — it is
    not itself such a node and at least ``min_faces`` of its faces touch none (a fan of those is the patch)."""
    taken = taken_nodes(mesh, used)
    vf = mesh.vertex_faces[vertices]
    clean = np.where(vf >= 0, ~taken[mesh.faces[np.maximum(vf, 0)]].any(axis=2), False)
    return ~taken[vertices] & (clean.sum(axis=1) >= min_faces)


def patch_at(mesh: trimesh.Trimesh, bone: str, vertex: int, candidates: np.ndarray, width_mm: float,
             used: np.ndarray, away: np.ndarray | None = None) -> Patch:
    """The disk of faces around ``vertex``, grown over the candidate vertices within ``width_mm / 2`` of it
    (only those not ahead of it in the direction opposite to ``away``, if given: a patch grows away from the
    other end of its structure)."""
    x = mesh.vertices
    r = x[candidates] - x[vertex]
    ok = np.linalg.norm(r, axis=1) <= width_mm / 2
    if away is not None:
        ok &= r @ away >= 0
    near = candidates[ok]
    faces = np.unique(np.concatenate([_star(mesh, int(v)) for v in np.union1d(near, [vertex])]))
    faces = faces[~taken_nodes(mesh, used)[mesh.faces[faces]].any(axis=1)]  # no node shared with another patch
    loop = boundary_loop(mesh, faces)
    if loop is None:  # the grown set is not a disk: fall back to the free part of the one-ring
        faces = _star(mesh, vertex)
        faces = faces[~taken_nodes(mesh, used)[mesh.faces[faces]].any(axis=1)]
        loop = boundary_loop(mesh, faces) if len(faces) else None
    if loop is None:
        raise AttachmentError(f"{bone}: the faces around vertex {vertex} do not form a disk")
    return Patch(bone, int(vertex), faces, loop)


def free_candidates(mesh: trimesh.Trimesh, name: str, n: np.ndarray, obstacles: Obstacles, skin: Obstacles,
                    clear_mm: float, skin_mm: float, used: np.ndarray,
                    min_cos: float = anatomy.MIN_FACING_COS) -> np.ndarray:
    """Vertices of ``mesh`` whose faces face ``n``, touch no used patch, and have ``clear_mm`` of free space along n
    (no bone or structure) and ``skin_mm`` to the skin."""
    cand = anatomy.facing_vertices(mesh, n, min_cos)
    cand = cand[ring_free(mesh, cand, used)]  # it can centre a patch sharing no node with another one
    if not len(cand):
        return cand
    # free space above every node of the faces that would make its patch, not only above its centre
    taken = taken_nodes(mesh, used)
    vf = mesh.vertex_faces[cand]
    tri = mesh.faces[np.maximum(vf, 0)]  # (cand, k, 3)
    clean = (vf >= 0) & ~taken[tri].any(axis=2)
    ring = np.unique(tri[clean])
    origins = mesh.vertices[ring] + 1e-3 * n
    hit = obstacles.first_hit(origins, n, clear_mm)
    sk = skin.first_hit(origins, n, skin_mm)
    free = np.zeros(len(mesh.vertices), dtype=bool)
    free[ring] = np.isinf(hit) & np.isinf(sk)
    all_free = np.where(clean, free[tri].all(axis=2), True).all(axis=1)
    return cand[all_free]


def ranked_pairs(xa: np.ndarray, xb: np.ndarray, toward: np.ndarray | None, slack_mm: float, k: int,
                 n: np.ndarray | None = None, min_sep_mm: float = 0.0) -> list[tuple[int, int]]:
    """Up to ``k`` (index into ``xa``, index into ``xb``) pairs, best first: each point of ``xa`` with its nearest
    point of ``xb`` at least ``min_sep_mm`` away across ``n`` (so two patches do not overlap seen along n), by
    increasing distance; with ``toward``, the pairs within ``slack_mm`` of the closest distance come first,
    farthest in that direction first."""
    kk = min(len(xb), 32)
    dist, idx = cKDTree(xb).query(xa, k=kk)
    dist, idx = dist.reshape(len(xa), kk), idx.reshape(len(xa), kk)
    if n is not None and min_sep_mm > 0:
        r = xb[idx] - xa[:, None, :]
        across = np.linalg.norm(r - (r @ n)[..., None] * n, axis=2)
        dist = np.where(across >= min_sep_mm, dist, np.inf)
    best = np.argmin(dist, axis=1)
    d = dist[np.arange(len(xa)), best]
    j = idx[np.arange(len(xa)), best]
    valid = np.flatnonzero(np.isfinite(d))
    if not len(valid):
        return []
    if toward is None:
        order = valid[np.argsort(d[valid], kind="stable")]
    else:
        score = ((xa + xb[j]) / 2) @ toward
        close = d[valid] <= d[valid].min() + slack_mm
        order = valid[np.lexsort((d[valid], -np.where(close, score[valid], -np.inf), ~close))]
    return [(int(i), int(j[i])) for i in order[:k]]
