"""The shank cut (issue 3, item 3): one plane through tibia, fibula and skin, with conforming caps.

The tibia and fibula are cut and capped flat (their caps become the fixed boundary later). The skin
is cut on the same plane, and its cap is the plane *minus* the bone caps: an annulus triangulated
with the bones' cut outlines as holes, using exactly the outline vertices, so that the soft tissue
and the bone caps share nodes and no facets overlap. Heights are measured along the foot frame's up
axis above the lowest point of the sole.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from shapely.geometry import Polygon
from shapely.ops import unary_union

from flatfoot.geometry import lofts
from flatfoot.interfaces import manifold
from flatfoot.patient.frame import FootAxes
from flatfoot.surfaces.repair import SurfaceError

#: Default cut: this far above the higher of the talar dome and the tip of the medial malleolus.
DEFAULT_MARGIN_MM = 30.0
#: ... and no higher than this below the top of the tibia or fibula, so the plane cuts both.
DEFAULT_BONE_MARGIN_MM = 5.0


def sole_height(axes: FootAxes, skin: trimesh.Trimesh | None, bones: dict[str, trimesh.Trimesh]) -> float:
    """Lowest height (along up, relative to the frame origin) of the skin, or of the bones without skin."""
    points = skin.vertices if skin is not None else np.vstack([m.vertices for m in bones.values()])
    return float(axes.heights(points).min())


def default_cut_height_mm(axes: FootAxes, bones: dict[str, trimesh.Trimesh], skin: trimesh.Trimesh | None) -> float:
    """Height above the sole a little above the malleoli: max(talus top, tibia tip) + 30 mm, but at
    least ``DEFAULT_BONE_MARGIN_MM`` below the top of the shorter of tibia and fibula (short scans)."""
    sole = sole_height(axes, skin, bones)
    ankle = max(axes.heights(bones["talus"].vertices).max(), axes.heights(bones["tibia"].vertices).min())
    shank_top = min(axes.heights(bones[b].vertices).max() for b in ("tibia", "fibula"))
    return float(min(ankle + DEFAULT_MARGIN_MM, shank_top - DEFAULT_BONE_MARGIN_MM) - sole)


def boundary_loops(faces: np.ndarray) -> list[np.ndarray]:
    """Ordered vertex loops of the open boundary of a triangle patch."""
    edges = np.vstack([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = edges[counts[inv.ravel()] == 1]  # directed, as in the faces
    nxt = {int(a): int(b) for a, b in boundary}
    loops, seen = [], set()
    for start in list(nxt):
        if start in seen:
            continue
        loop, v = [], start
        while v not in seen:
            seen.add(v)
            loop.append(v)
            v = nxt[v]
        loops.append(np.array(loop))
    return loops


@dataclass
class ShankCut:
    height_above_sole_mm: float
    plane_point: np.ndarray
    plane_normal: np.ndarray  #: up: the kept side is below
    tibia: trimesh.Trimesh  #: closed, capped
    fibula: trimesh.Trimesh  #: closed, capped
    skin: trimesh.Trimesh  #: closed soft-tissue envelope: skin below the plane + annulus + bone caps
    cap_nodes: dict[str, np.ndarray]  #: per bone, the cap vertices (indices into that bone's surface)


def cap_overlap_mm2(cut: "ShankCut") -> float:
    """How badly the envelope's flat top fails to tile its cross-section once (mm²; 0 when exact).

    Sum of the on-plane triangles' areas minus the area of their union (overlaps), plus the area of the
    holes inside that union (gaps: the bone caps are part of the tiling, so a correct top has none).
    """
    env, up = cut.skin, cut.plane_normal
    level = cut.plane_point @ up
    faces = env.faces[cap_faces(env, up, level)]
    e1, e2 = _plane_basis(up)
    uv = np.c_[env.vertices @ e1, env.vertices @ e2]
    tris = [Polygon(uv[f]) for f in faces]
    union = unary_union(tris)
    holes = sum(Polygon(ring).area for part in getattr(union, "geoms", [union]) for ring in part.interiors)
    return float(sum(t.area for t in tris) - union.area + holes)


def _plane_basis(up: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    e1 = np.cross(up, [1.0, 0, 0]) if abs(up[0]) < 0.9 else np.cross(up, [0, 1.0, 0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(up, e1)


def cap_faces(mesh: trimesh.Trimesh, normal: np.ndarray, level: float, tol: float = 1e-6) -> np.ndarray:
    """Indices of the faces of ``mesh`` whose three vertices lie within ``tol`` (mm) of the plane x·normal = level."""
    on = np.abs(mesh.vertices @ normal - level) < tol
    return np.flatnonzero(on[mesh.faces].all(axis=1))


def cut_shank(tibia: trimesh.Trimesh, fibula: trimesh.Trimesh, skin: trimesh.Trimesh, axes: FootAxes,
              height_above_sole_mm: float) -> ShankCut:
    """Cut and cap tibia, fibula and skin on one plane ``height_above_sole_mm`` above the sole."""
    up = axes.up
    sole = sole_height(axes, skin, {})
    level = float(axes.origin @ up + sole + height_above_sole_mm)
    point = axes.origin + (sole + height_above_sole_mm) * up
    for name, mesh in (("tibia", tibia), ("fibula", fibula)):
        h = mesh.vertices @ up
        if not h.min() < level < h.max():
            raise SurfaceError(f"shank cut: the {name} does not cross the cut plane {height_above_sole_mm:.1f} mm "
                               "above the sole; lower [shank] cut_height_mm")
    sh = skin.vertices @ up
    if sh.max() <= level + 1e-6:
        raise SurfaceError(f"shank cut: the skin does not reach the cut height ({height_above_sole_mm:.1f} mm above "
                           f"the sole; it ends at {sh.max() - axes.origin @ up - sole:.1f} mm); lower [shank] "
                           "cut_height_mm or give a longer skin")
    bones = {"tibia": manifold.keep_below(tibia, up, level), "fibula": manifold.keep_below(fibula, up, level)}
    # skin below the plane (open at the plane)
    below = trimesh.intersections.slice_mesh_plane(skin, -up, point, cap=False)
    below.merge_vertices()
    loops = [l for l in boundary_loops(below.faces)
             if np.abs(below.vertices[l] @ up - level).max() < 1e-6]
    if len(loops) != 1:
        raise SurfaceError(f"shank cut: the skin's cross-section at the cut plane has {len(loops)} outlines, expected "
                           "one; move the cut height")
    outer = loops[0]
    # in-plane coordinates
    e1 = axes.long - (axes.long @ up) * up
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(up, e1)
    rings, cap_nodes = [below.vertices[outer]], {}
    for name, mesh in bones.items():
        cap = cap_faces(mesh, up, level)
        bl = boundary_loops(mesh.faces[cap])
        if len(bl) != 1:
            raise SurfaceError(f"shank cut: the {name}'s cross-section has {len(bl)} outlines; move the cut height")
        cap_nodes[name] = np.unique(mesh.faces[cap])
        rings.append(mesh.vertices[bl[0]])
    pts = np.vstack(rings)
    uv = np.c_[(pts - point) @ e1, (pts - point) @ e2]
    ends = np.cumsum([len(r) for r in rings]).astype(np.uint32)
    try:
        tri = lofts.triangulate_polygon(uv, ends)
    except lofts.TriangulationError as exc:
        raise SurfaceError(f"shank cut: the skin cap {exc} (the bone outlines must lie inside the skin outline; "
                           "otherwise move the cut height)") from exc
    normal_z = np.cross(pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]]) @ up
    tri[normal_z < 0] = tri[normal_z < 0][:, ::-1]  # cap faces point up, out of the soft tissue
    # closed envelope: skin below + annulus + the bone caps (shared outline vertices)
    parts = [below, trimesh.Trimesh(pts, tri, process=False)]
    parts += [trimesh.Trimesh(m.vertices, m.faces[cap_faces(m, up, level)], process=False) for m in bones.values()]
    envelope = trimesh.util.concatenate(parts)
    envelope.merge_vertices(digits_vertex=9)
    envelope.remove_unreferenced_vertices()
    if not envelope.is_watertight:
        raise SurfaceError("shank cut: the capped soft-tissue envelope is not closed (bone outlines and skin cap "
                           "do not conform)")
    if envelope.volume < 0:
        envelope.invert()
    return ShankCut(height_above_sole_mm, point, up, bones["tibia"], bones["fibula"], envelope, cap_nodes)
