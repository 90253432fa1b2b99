"""Shape builders of the connective-tissue volumes: strap (sheet lifted over the bones and thickened), plug
(interosseous, across the joint gap) and tube (tendons along a routed path)."""

from __future__ import annotations

import numpy as np
import trimesh
from matplotlib.tri import Triangulation
from scipy.spatial import ConvexHull

from flatfoot.connective.attachments import Obstacles, Patch
from flatfoot.connective.structures import ConnectiveParams
from flatfoot.geometry import intersect, levelset, lofts


def _patch_mesh_vertices(mesh: trimesh.Trimesh, patch: Patch) -> tuple[np.ndarray, np.ndarray]:
    """The patch's vertex ids (bone numbering) and its faces renumbered into them."""
    ids = np.unique(mesh.faces[patch.faces])
    local = np.searchsorted(ids, mesh.faces[patch.faces])
    return ids, local


def _chart(n: np.ndarray, pa: np.ndarray, pb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    d = pb - pa
    d = d - (d @ n) * n
    if np.linalg.norm(d) < 1e-9:
        d = np.cross(n, [1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.cross(n, [0.0, 1.0, 0.0])
    d /= np.linalg.norm(d)
    return d, np.cross(n, d)


def _raise_over(verts: np.ndarray, tris: np.ndarray, movable: np.ndarray, n: np.ndarray, d: np.ndarray,
                e: np.ndarray, terrain: np.ndarray, clearance: float, window: float, passes: int = 6) -> np.ndarray:
    """Raise the movable vertices of a height-field sheet (along ``n``) until the sheet lies ``clearance`` above
    every terrain point under it that is not more than ``window`` above it (points higher up are overhangs).

    Each terrain point inside a triangle asks for the smallest change of the triangle's movable heights that lifts
    the sheet there enough (Δz_k = need · w_k / Σ w_j², w the barycentric weights of the movable vertices; points
    where Σ w_j² < 0.1, beside a fixed patch edge, are left to the crossing test); each vertex takes the largest
    request, and rises at most ``window`` in all.
    """
    x = verts.copy()
    if not len(terrain) or not len(tris):
        return x

    uv = np.c_[x @ d, x @ e]
    try:
        finder = Triangulation(uv[:, 0], uv[:, 1], triangles=tris).get_trifinder()
        ti = finder(terrain @ d, terrain @ e)
    except (ValueError, RuntimeError):  # overlapping triangles: not a height field; the crossing test decides
        return x
    pi = np.flatnonzero(ti >= 0)
    ti = ti[pi]
    if not len(pi):
        return x
    V = tris[ti]
    a, b, c = uv[V[:, 0]], uv[V[:, 1]], uv[V[:, 2]]
    v0, v1, r = b - a, c - a, np.c_[terrain[pi] @ d, terrain[pi] @ e] - a
    den = v0[:, 0] * v1[:, 1] - v0[:, 1] * v1[:, 0]
    w1 = (r[:, 0] * v1[:, 1] - r[:, 1] * v1[:, 0]) / den
    w2 = (v0[:, 0] * r[:, 1] - v0[:, 1] * r[:, 0]) / den
    W = np.c_[1.0 - w1 - w2, w1, w2]
    tz = terrain[pi] @ n
    z0 = np.einsum("ij,ij->i", W, (x @ n)[V])  # overhangs are judged against the sheet before raising
    below = tz < z0 + window
    W, V, tz = W[below], V[below], tz[below]
    Wm = W * movable[V]
    norm = (Wm ** 2).sum(axis=1)
    fixable = norm > 0.1  # next to the fixed patch edges raising the rows cannot help
    W, V, tz, Wm, norm = W[fixable], V[fixable], tz[fixable], Wm[fixable], norm[fixable]
    total = np.zeros(len(x))  # no vertex rises more than ``window`` in all
    for _ in range(passes):
        need = tz + clearance - np.einsum("ij,ij->i", W, (x @ n)[V])
        ask = need > 1e-6
        if not ask.any():
            break
        dz = need[ask, None] * Wm[ask] / norm[ask, None]
        raise_ = np.zeros(len(x))
        np.maximum.at(raise_, V[ask].ravel(), dz.ravel())
        raise_ = np.minimum(raise_, window - total)
        if raise_.max() <= 1e-9:
            break
        total += raise_
        x += raise_[:, None] * n
    return x


def _bridge_outline(uv: np.ndarray, na: int) -> tuple[list[int], list[int]]:
    """Where two patch outlines (points ``uv[:na]`` of a, the rest of b, each counter-clockwise) face each other
    inside their common convex hull: a's arc from its top hull vertex a_l down to its bottom one a_i, and b's from
    its bottom hull vertex b_j up to its top one b_k (both against their loops' direction), the hull's bridging
    edges being a_i → b_j and b_k → a_l."""
    hull = ConvexHull(uv).vertices  # counter-clockwise
    is_a = hull < na
    k = len(hull)
    up = [i for i in range(k) if is_a[i] and not is_a[(i + 1) % k]]
    down = [i for i in range(k) if not is_a[i] and is_a[(i + 1) % k]]
    if len(up) != 1 or len(down) != 1:
        raise ValueError("its two attachment patches wrap around each other")
    ai, bj = int(hull[up[0]]), int(hull[(up[0] + 1) % k])
    bk, al = int(hull[down[0]]), int(hull[(down[0] + 1) % k])
    nb = len(uv) - na
    arc_a = [al]
    while arc_a[-1] != ai:  # backward along a's loop from a_l to a_i
        arc_a.append((arc_a[-1] - 1) % na)
    arc_b = [bj]
    while arc_b[-1] != bk:  # backward along b's loop from b_j to b_k
        arc_b.append(na + (arc_b[-1] - na - 1) % nb)
    return arc_a, arc_b


def strap(bones: dict[str, trimesh.Trimesh], pa: Patch, pb: Patch, n: np.ndarray, thickness: float,
          obstacles: Obstacles, skin: Obstacles, p: ConnectiveParams, scale: float):
    """A strap between two patches facing ``n``, returning the solid, its centre line and the vertex ranges
    copied from the two bones.

    Seen along ``n`` the two patches lie side by side; their facing boundary arcs (where the patches meet their
    common convex hull) are joined by rows of points across the gap — one ``edge_row_mm`` off each arc, the others
    every ``row_spacing_mm`` — each lifted ``clearance_mm`` clear of every bone and earlier structure below it.
    That sheet (patches + bridge) is a height field along n; it is thickened by ``thickness`` along n — thinner
    (down to ``min_thickness_fraction``) where the skin is nearer than that plus ``skin_clearance_mm``. Bridge faces
    that still cross something are then raised by ``_repair_crossings``; the fourth value returned is how many free
    faces cross something in the end (None where the strap has no bridge rows and was not tested).
    """
    ma, mb = bones[pa.bone], bones[pb.bone]
    d, e = _chart(n, ma.vertices[pa.vertex], mb.vertices[pb.vertex])
    ids_a, fa = _patch_mesh_vertices(ma, pa)
    ids_b, fb = _patch_mesh_vertices(mb, pb)
    xa, xb = ma.vertices[ids_a], mb.vertices[ids_b]
    loop_a, loop_b = np.searchsorted(ids_a, pa.loop), np.searchsorted(ids_b, pb.loop)
    ring = np.vstack([xa[loop_a], xb[loop_b]])
    uv = np.c_[ring @ d, ring @ e]
    na = len(loop_a)
    if uv[:na, 0].max() >= uv[na:, 0].min():
        raise ValueError("its two attachment patches overlap seen along its side direction")
    arc_a, arc_b = _bridge_outline(uv, na)
    arc_a, arc_b = np.array(arc_a), np.array(arc_b)
    ring_id = np.r_[loop_a, len(xa) + loop_b]  # ring position -> vertex of the sheet
    A = ring[arc_a[::-1]]  # a's inner arc, bottom (a_i) to top (a_l)
    B = ring[arc_b]  # b's inner arc, bottom (b_j) to top (b_k)
    ida, idb = ring_id[arc_a[::-1]], ring_id[arc_b]
    m = max(len(A), len(B))
    ra, rb = lofts.resample(A, m), lofts.resample(B, m)
    span = float(np.mean(np.linalg.norm(rb - ra, axis=1)))
    edge = p.edge_row_mm * scale
    if span > 2 * edge:  # a row just off each arc, then rows every row_spacing_mm between
        inner = np.linspace(edge, span - edge, max(int(np.ceil((span - 2 * edge) / (p.row_spacing_mm * scale))), 1) + 1)
        fractions = inner / span
    elif span > 0.5 * edge:
        fractions = np.array([0.5])
    else:
        fractions = np.array([])
    rows = [(1 - f) * ra + f * rb for f in fractions]
    verts = np.vstack([xa, xb] + rows)
    offs = len(xa) + len(xb) + m * np.arange(len(rows))
    chains = [ida] + [o + np.arange(m) for o in offs] + [idb]
    bridge = []
    for c0, c1 in zip(chains[:-1], chains[1:]):
        P, Q = verts[c0], verts[c1]
        bridge.append(np.r_[c0, c1][lofts.zipper(P, Q, lofts.arclength(P), lofts.arclength(Q))])
    bridge = np.vstack(bridge)
    if rows:
        lo, hi = verts.min(0) - 2.0, verts.max(0) + 2.0
        step = p.terrain_sample_mm * scale
        near = obstacles.near(lo, hi)
        terrain = np.vstack([levelset.lattice_samples(m_, step, lo, hi, cache=True)[0] for m_ in near]
                            + [np.zeros((0, 3))])
        movable = np.zeros(len(verts))
        movable[len(xa) + len(xb):] = 1.0
        verts = _raise_over(verts, bridge, movable, n, d, e, terrain, p.clearance_mm * scale,
                            p.overhang_mm * scale)
        rows = [verts[o:o + m] for o in offs]
    sheet = np.vstack([fa, fb + len(xa), bridge])
    room = skin.first_hit(verts + 1e-3 * n, n, 4 * thickness + 10.0) - p.skin_clearance_mm * scale
    if room.min() < p.min_thickness_fraction * thickness:
        raise ValueError(f"has only {max(room.min(), 0.0):.1f} mm of soft tissue under the skin")
    t = np.minimum(thickness, room)
    solid = lofts.prism(verts, sheet, n, t)
    crossings = None
    if rows:
        solid, verts, crossings = _repair_crossings(solid, verts, sheet, n, t, len(fa) + len(fb), len(xa) + len(xb),
                                                    obstacles, p, scale)
        rows = [verts[o:o + m] for o in offs]
    line = np.vstack([xa[loop_a].mean(0)] + [r.mean(0) for r in rows] + [xb[loop_b].mean(0)]) + t.mean() / 2 * n
    return solid, line, ((0, len(xa)), (len(xa), len(xa) + len(xb))), crossings


def _repair_crossings(solid, verts, sheet, n, t, n_patch_faces, n_fixed, obstacles, p, scale):
    """Raise the bridge vertices of the faces that still cross a bone, a structure or the strap itself after
    ``_raise_over`` by ``repair_step_mm``, at most ``repair_passes`` times, while at most ``repair_max_faces`` cross.

    The exact triangle test finds what the sampled terrain misses: a ridge beside a patch edge, where the bridge
    cannot rise far enough, or a steep bone wall under the bridge's side. Returns the solid, its sheet vertices and
    how many of its free faces (all but the patches) still cross something.
    """
    nv = len(verts)
    for k in range(p.repair_passes + 1):
        lo, hi = solid.bounds
        near = obstacles.near(lo, hi, 1.0)
        free = solid.faces[n_patch_faces:]
        sel = intersect.crossing_face_mask(trimesh.Trimesh(solid.vertices, free, process=False), near)
        count = int(sel.sum())
        if count == 0 or k == p.repair_passes or count > p.repair_max_faces:
            break
        lift = np.unique(free[sel] % nv)
        lift = lift[lift >= n_fixed]
        if not len(lift):
            break
        verts = verts.copy()
        verts[lift] += p.repair_step_mm * scale * n
        solid = lofts.prism(verts, sheet, n, t)
    return solid, verts, count


def plug(bones: dict[str, trimesh.Trimesh], pa: Patch, pb: Patch):
    """An interosseous ligament: two facing patches joined across the gap by one band. Returns the solid, its
    centre line and the vertex ranges copied from the two bones."""
    ma, mb = bones[pa.bone], bones[pb.bone]
    ids_a, fa = _patch_mesh_vertices(ma, pa)
    ids_b, fb = _patch_mesh_vertices(mb, pb)
    xa, xb = ma.vertices[ids_a], mb.vertices[ids_b]
    la, lb = np.searchsorted(ids_a, pa.loop), np.searchsorted(ids_b, pb.loop)
    axis = xb[lb].mean(0) - xa[la].mean(0)
    axis /= np.linalg.norm(axis)
    # each loop runs counter-clockwise about its bone's outward normal: a's about +axis, b's about -axis
    band = lofts.zipper_loops(xa[la], xb[lb[::-1]], axis)
    idx = np.r_[la, len(xa) + lb[::-1]]
    faces = np.vstack([fa, fb + len(xa), idx[band]])
    solid = trimesh.Trimesh(np.vstack([xa, xb]), faces, process=False)
    line = np.vstack([xa[la].mean(0), xb[lb].mean(0)])
    return solid, line, ((0, len(xa)), (len(xa), len(xa) + len(xb)))


def _orient(mesh: trimesh.Trimesh) -> trimesh.Trimesh | None:
    """The closed, outward-oriented surface, or None if it is not closed."""
    mesh.fix_normals()
    if not mesh.is_watertight or not mesh.is_winding_consistent:
        return None
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def _transport(e: np.ndarray, t_from: np.ndarray, t_to: np.ndarray) -> np.ndarray:
    """The frame vector ``e`` (⟂ ``t_from``) carried to the next tangent ``t_to`` by the rotation that takes one
    tangent to the other (a rotation-minimising frame). Projecting ``e`` instead fails at sharp turns: when ``e``
    points along the new tangent it has nothing left (a tendon leaving its patch at 90° got twisted rings)."""
    axis = np.cross(t_from, t_to)
    s, c = np.linalg.norm(axis), float(t_from @ t_to)
    if s > 1e-12:
        k = axis / s
        e = e * c + np.cross(k, e) * s + k * (k @ e) * (1 - c)  # Rodrigues' rotation by the angle between them
    e = e - (e @ t_to) * t_to
    return e / np.linalg.norm(e)


def _clear_of_end_rings(path: np.ndarray, r: float, both: bool, reach: float = 2.5) -> np.ndarray:
    """``path`` without the points within ``reach`` × r of its first point (and of its last, with ``both``).

    The end rings lean toward the patch normals, not along the path: a ring closer to them than about 2 r would cut
    through them where the path turns away from the normal (seen: flexor hallucis longus leaving the hallux at
    95°)."""
    d0 = np.linalg.norm(path - path[0], axis=1)
    first = int(np.argmax(d0 >= reach * r)) if (d0 >= reach * r).any() else len(path) - 1
    keep = np.r_[0, np.arange(max(first, 1), len(path))]
    if both:
        dl = np.linalg.norm(path[keep] - path[-1], axis=1)
        far = np.flatnonzero(dl >= reach * r)
        last = int(far[-1]) if len(far) else len(keep) - 2
        keep = np.r_[keep[: max(last, 0) + 1], len(path) - 1]
    return path[np.unique(keep)]


def _ring_tangents(path: np.ndarray, n: np.ndarray, n_end: np.ndarray | None) -> np.ndarray:
    """Unit tangents of the rings along ``path`` (central differences). The first ring halves the turn from the
    patch normal ``n`` to the path (a ring facing the normal would be cut by the tube's first segment where the path
    turns away at 90°); likewise the last ring of a round band, toward ``-n_end``."""
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1)[:, None]
    tangents[0] = _unit(_unit(n) + _unit(path[1] - path[0]))
    if n_end is not None:
        tangents[-1] = _unit(_unit(-n_end) + _unit(path[-1] - path[-2]))
    return tangents


def rings_apart(path: np.ndarray, r: float, n: np.ndarray, n_end: np.ndarray | None = None,
                passes: int = 8) -> np.ndarray:
    """``path`` without the ring centres whose rings of radius ``r`` would overlap a neighbour's on the inside of a
    bend: two rings at c_i, c_j with unit tangents t_i, t_j, α the angle between these, are apart when each lies
    ahead of the other's plane, (c_j − c_i)·t_i > r sin α and (c_j − c_i)·t_j > r sin α. Where the route bends
    tighter than the tube's radius, rings a step apart overlap and the tube crosses itself (issue 39: the flat-arch
    morph's peroneus brevis, every one of its 12 placements crossing only itself in 4–25 faces); leaving rings out
    there turns the bend into a mitred corner. The ends are kept; the tangents are those of :func:`tube` on what is
    left, so a few passes are made until no ring is dropped."""
    keep = np.arange(len(path))
    for _ in range(passes):
        c = path[keep]
        if len(c) < 3:
            break
        t = _ring_tangents(c, n, n_end)
        d = np.diff(c, axis=0)
        sin = np.linalg.norm(np.cross(t[:-1], t[1:]), axis=1)
        clash = (np.einsum("ij,ij->i", d, t[:-1]) <= r * sin) | (np.einsum("ij,ij->i", d, t[1:]) <= r * sin)
        if not clash.any():
            break
        drop = np.zeros(len(c), dtype=bool)
        for i in np.flatnonzero(clash):  # of each clashing pair, the ring that is not an end (the second if neither)
            j = i + 1 if i + 1 < len(c) - 1 else i
            if 0 < j < len(c) - 1 and not drop[j - 1]:
                drop[j] = True
        if not drop.any():
            break
        keep = keep[~drop]
    return path[keep]


def tube(mesh_b: trimesh.Trimesh, patch: Patch, path: np.ndarray, r: float, n: np.ndarray, k: int,
         end: tuple[trimesh.Trimesh, Patch, np.ndarray] | None = None, apart: bool = False):
    """A tube of rings of ``k`` points of radius ``r`` along ``path``, leaving the patch along ``n``, closed by a
    flat end cap (a tendon) or, with ``end = (mesh, patch, n_end)``, by that second patch, arrived at along
    ``-n_end`` (a ligament or fascia band run as a round band). ``apart``: rings that would overlap a neighbour's
    left out (:func:`rings_apart`). Returns the solid, its centre line, the vertex ranges copied from the bones and
    the end cap's vertices (None with a second patch)."""
    ids, fpatch = _patch_mesh_vertices(mesh_b, patch)
    xp = mesh_b.vertices[ids]
    loop = np.searchsorted(ids, patch.loop)
    path = _clear_of_end_rings(path, r, both=end is not None)
    n_end = end[2] if end is not None else None
    if apart:
        path = rings_apart(path, r, n, n_end)
    tangents = _ring_tangents(path, n, n_end)
    # rotation-minimising frame along the path (parallel transport of the first normal)
    e1 = xp[loop[0]] - path[0]  # from the patch, so the rings do not depend on the scene's orientation
    e1 -= (e1 @ tangents[0]) * tangents[0]
    e1 /= np.linalg.norm(e1)
    ang = 2 * np.pi * np.arange(k) / k
    rings = []
    prev = tangents[0]
    for tvec in tangents:
        e1 = _transport(e1, prev, tvec)
        prev = tvec
        e2 = np.cross(tvec, e1)
        rings.append(np.cos(ang)[:, None] * e1 + np.sin(ang)[:, None] * e2)
    ring_pts = [path[i] + r * rings[i] for i in range(len(path))]
    verts = [xp] + ring_pts
    offs = np.cumsum([0] + [len(v) for v in verts])
    faces = [fpatch]
    # patch loop (counter-clockwise seen from outside the bone = about +n) to the first ring (about +tangent)
    band = lofts.zipper_loops(xp[loop], ring_pts[0], n)
    faces.append(np.r_[loop, offs[1] + np.arange(k)][band])
    j = np.arange(k)
    for i in range(len(path) - 1):
        a, b = offs[1 + i] + j, offs[2 + i] + j
        faces.append(np.c_[a, np.roll(a, -1), np.roll(b, -1)])
        faces.append(np.c_[a, np.roll(b, -1), b])
    last = offs[len(path)] + j
    ranges = [(0, len(xp))]
    if end is None:
        centre = offs[-1]
        faces.append(np.c_[last, np.roll(last, -1), np.full(k, centre)])
        pts = np.vstack(verts + [path[-1][None]])
        end_ids = np.r_[last, centre]
        far = path
    else:
        mesh_e, patch_e, n_e = end
        ids_e, fe = _patch_mesh_vertices(mesh_e, patch_e)
        xe = mesh_e.vertices[ids_e]
        loop_e = np.searchsorted(ids_e, patch_e.loop)
        o = offs[-1]
        # the last ring runs about the arrival direction -n_end, as does the second patch's loop reversed
        band = lofts.zipper_loops(ring_pts[-1], xe[loop_e[::-1]], -n_e)
        faces.append(np.r_[last, o + loop_e[::-1]][band])
        faces.append(fe + o)
        pts = np.vstack(verts + [xe])
        ranges.append((o, o + len(xe)))
        end_ids = None
        far = np.vstack([path, xe[loop_e].mean(0)])
    mesh = trimesh.Trimesh(pts, np.vstack(faces), process=False)
    line = np.vstack([xp[loop].mean(0), far])
    return mesh, line, tuple(ranges), end_ids


def _polyline_length(line: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(line, axis=0), axis=1).sum())
