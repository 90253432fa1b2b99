"""Ligaments, tendons and the plantar fascia as closed 3-D volumes on the bone surfaces (paper §II.B).

Each structure is a closed surface whose end faces are whole faces of its bones (``attachments.Patch``), so it
shares those nodes with the bones in the volume mesh, and whose other faces run through soft tissue:

* a **strap** (dorsal, plantar, medial, lateral, anterior or posterior ligaments; fascia bands): a sheet made of the
  two patches and a bridge between them, lifted clear of every bone and earlier structure along the side
  direction ``n``, thickened by the ligament's thickness (``lofts.prism``);
* a **plug** (interosseous ligaments): the two facing patches joined across the joint gap (``lofts.zipper_loops``);
* a **tube** (tendons): from the insertion patch along a path found through the soft tissue past the pulley
  landmarks up to just below the shank cut (``routing.route``).

Structures are built in the order ligaments → tendons → fascia, each one becoming an obstacle for the next, and
every one is checked afterwards (closed, no bone crossed, no structure crossed, inside the skin) with the exact
triangle–triangle test of ``intersect.py``.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import trimesh
from scipy.spatial import cKDTree

from . import anatomy, attachments, intersect, levelset, lofts, proximity, routing
from .attachments import AttachmentError, Obstacles, Patch
from .frame import FootAxes, plantar_frame


class ConnectiveError(ValueError):
    """A structure whose rule cannot be satisfied on this patient; names the structure and the reason."""


@dataclass(frozen=True)
class ConnectiveParams:
    """Rule parameters (mm at the reference foot length; all scaled with the patient's foot length)."""

    clearance_mm: float = 0.6  #: free soft tissue between a structure's free faces and bones or other structures
    skin_clearance_mm: float = 1.0  #: soft tissue kept between a structure and the skin
    row_spacing_mm: float = 3.5  #: spacing of the bridge rows of a strap (about the bone surfaces' edge length)
    fascia_row_spacing_mm: float = 7.0  #: the same for fascia bands, which run under the bones, not along them
    #: (below the skin's edge length, about 9 mm on the default foot); 3.5 mm gave the paper profile's mesh 23 % more
    #: tets than the paper's, outside the volume mesh's ±15 %
    edge_row_mm: float = 2.0  #: the first and last bridge rows lie this far from the patches
    terrain_sample_mm: float = 0.7  #: spacing of the obstacle samples a strap's bridge is raised over
    overhang_mm: float = 5.0  #: obstacle points more than this above a strap's first sheet are overhangs, not ground
    nearest_slack_mm: float = 4.0  #: tolerance on the closest distance within which ``toward`` chooses the pair
    max_plug_gap_mm: float = 8.0  #: interosseous ligaments span at most this joint gap
    min_thickness_fraction: float = 0.5  #: a strap may thin to this fraction of its thickness under thin skin;
    #: a ligament that finds no other clean placement is tried last as a strap of this fraction of its thickness
    attempts: int = 24  #: candidate placements tried per structure before giving up
    repair_passes: int = 4  #: raises of a strap's bridge vertices whose faces still cross something
    repair_step_mm: float = 0.5  #: each such raise
    repair_max_faces: int = 40  #: no raise where more faces than this cross (seen: none of those became clean)
    min_facing_cos: float = 0.3  #: patch faces face the side direction at least this much (normal · n)
    min_patch_separation_mm: float = 8.0  #: a strap's two attachment vertices lie this far apart across n
    band_attempts: int = 8  #: where no strap is clean: round-band placements tried per band radius
    rip_up_neighbours: int = 4  #: last, a missing ligament or fascia band lifts up to this many ligaments near it
    cap_margin_mm: float = 2.0  #: no attachment on bone faces this close to the shank cut (the caps are the skin's)
    tendon: routing.RouteParams = field(default_factory=lambda: routing.RouteParams(max_ring_spacing_mm=12.0))
    band: routing.RouteParams = field(default_factory=lambda: routing.RouteParams(
        voxel_mm=0.75, box_margin_mm=8.0, ring_spacing_mm=3.0, max_ring_spacing_mm=9.0,
        smoothing_passes=4))  #: routing of round bands


@dataclass
class Structure:
    name: str
    kind: str  #: ligament | tendon | fascia
    shape: str  #: strap | plug | rim | band | tube
    bones: tuple[str, ...]
    patches: list[Patch]
    mesh: trimesh.Trimesh
    length_mm: float
    centreline: np.ndarray  #: (k, 3) points from the first attachment to the other end (mm)
    patch_ranges: tuple[tuple[int, int], ...] = ()  #: vertex ranges of ``mesh`` copied from each patch's bone
    end_direction: np.ndarray | None = None  #: tendons: unit pull direction at the proximal end
    end_vertices: np.ndarray | None = None  #: tendons: indices of the proximal end-face vertices in ``mesh``
    crossings: int | None = None  #: straps: free faces crossing something when built (None: not yet tested)
    thickness_fraction: float = 1.0  #: straps placed only when thinned: the fraction of the table's thickness


@dataclass
class ConnectiveTissue:
    structures: dict[str, Structure]
    axes: FootAxes
    scale: float
    table: pd.DataFrame
    summary: dict


def foot_scale(bones: dict[str, trimesh.Trimesh], axes: FootAxes) -> float:
    """Patient foot length / the reference foot length of the anatomy tables."""
    return foot_length(bones, axes) / anatomy.REFERENCE_FOOT_LENGTH_MM


def foot_length(bones: dict[str, trimesh.Trimesh], axes: FootAxes) -> float:
    """Heel-to-toe length (mm) of the foot bones (all segments but tibia and fibula) along the plantar frame."""
    s = np.concatenate([axes.lengths(m.vertices) for n, m in bones.items() if n not in ("tibia", "fibula")])
    return float(s.max() - s.min())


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
    from matplotlib.tri import Triangulation  # noqa: PLC0415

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
    from scipy.spatial import ConvexHull  # noqa: PLC0415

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


class _Placer:
    """Attachment bookkeeping (faces used per bone, so no two structures share a patch face) and the
    generate-and-test loop: a rule ranks candidate attachments, the first whose structure is clean wins."""

    def __init__(self, bones, skin, axes, obstacles, params, scale, overrides=None):
        self.bones, self.skin, self.axes, self.obstacles = bones, skin, axes, obstacles
        self.p, self.scale = params, scale
        self.used = {b: np.zeros(len(m.faces), dtype=bool) for b, m in bones.items()}
        self.overrides = {(r.structure, r.end): np.array([r.x_mm, r.y_mm, r.z_mm], float)
                          for r in (overrides.itertuples() if overrides is not None else [])}
        self.skin_obstacle = Obstacles({"skin": skin})

    def candidates(self, bone: str, n: np.ndarray, clear: float) -> np.ndarray:
        return attachments.free_candidates(self.bones[bone], bone, n, self.obstacles, self.skin_obstacle, clear,
                                           clear + self.p.skin_clearance_mm * self.scale, self.used[bone],
                                           self.p.min_facing_cos)

    def patch(self, bone: str, vertex: int, cand: np.ndarray, width: float, other: np.ndarray | None = None) -> Patch:
        """The patch at ``vertex``; with ``other`` (the structure's other end), grown away from it."""
        x = self.bones[bone].vertices[vertex]
        away = None if other is None else (x - other) / max(np.linalg.norm(x - other), 1e-12)
        return attachments.patch_at(self.bones[bone], bone, vertex, cand, width * self.scale, self.used[bone], away)

    def commit(self, patches: list[Patch]) -> None:
        for pt in patches:
            self.used[pt.bone][pt.faces] = True

    def release(self, patches: list[Patch]) -> None:
        """Free the faces of a lifted structure's patches (no two structures share a face, so they were free)."""
        for pt in patches:
            self.used[pt.bone][pt.faces] = False

    def override(self, name: str, end: str, bone: str, cand: np.ndarray) -> int | None:
        """The candidate vertex nearest to a patient's explicit attachment point for (structure, end), if any."""
        point = self.overrides.get((name, end))
        if point is None:
            return None
        x = self.bones[bone].vertices
        pool = cand if len(cand) else np.arange(len(x))
        return int(pool[np.argmin(np.linalg.norm(x[pool] - point, axis=1))])

    def override_pair(self, name: str, a: str, b: str, ca: np.ndarray, cb: np.ndarray) -> tuple[int, int] | None:
        """With an explicit attachment for either end of ``name``: that vertex, and for the other end the candidate
        nearest to it; None without one."""
        va, vb = self.override(name, "a", a, ca), self.override(name, "b", b, cb)
        if va is None and vb is None:
            return None
        xa, xb = self.bones[a].vertices, self.bones[b].vertices
        va = va if va is not None else int(ca[np.argmin(np.linalg.norm(xa[ca] - xb[vb], axis=1))])
        vb = vb if vb is not None else int(cb[np.argmin(np.linalg.norm(xb[cb] - xa[va], axis=1))])
        return va, vb

    def facing(self, a: str, b: str, gap_mm: float | None = None) -> np.ndarray:
        """Vertices of a whose faces look toward bone b across a gap of at most ``gap_mm`` (table millimetres;
        default ``max_plug_gap_mm``)."""
        ma, mb = self.bones[a], self.bones[b]
        gap = (self.p.max_plug_gap_mm if gap_mm is None else gap_mm) * self.scale
        near, _, _ = trimesh.proximity.closest_point(mb, ma.vertices)
        r = near - ma.vertices
        dist = np.linalg.norm(r, axis=1)
        u = r / np.maximum(dist, 1e-12)[:, None]
        vf = ma.vertex_faces
        cos = np.einsum("vkd,vd->vk", ma.face_normals[np.maximum(vf, 0)], u)
        ok = np.where(vf >= 0, cos > 0.3, True).all(axis=1) & (dist <= gap)
        ok &= attachments.ring_free(ma, np.arange(len(ma.vertices)), self.used[a])
        return np.flatnonzero(ok)

    def problems(self, s: Structure) -> tuple[int, str]:
        """Faces of the structure crossing itself, a bone or an earlier structure, and whether it leaves the skin."""
        if s.crossings is not None:  # a strap tested against these obstacles as it was built
            k = s.crossings
        else:
            lo, hi = s.mesh.bounds
            near = self.obstacles.near(lo, hi, 1.0)
            k = intersect.crossing_faces(_free_part(s), near)
        if k:
            return k, f"{k} faces cross a bone, another structure or itself"
        ok, depth = _inside_skin(s.mesh, self.skin, 0.0)
        if not ok:
            return 1, f"reaches {-depth:.1f} mm outside the skin"
        return 0, ""

    def first_clean(self, name: str, attempts) -> Structure:
        """Build the attempts in order; keep the first clean one (commit its patches), else raise naming why."""
        reasons = []
        for make in attempts:
            try:
                s = make()
            except (AttachmentError, ValueError) as exc:
                reasons.append(str(exc))
                continue
            if s is None:
                reasons.append("its surface does not close")
                continue
            k, why = self.problems(s)
            if k == 0:
                self.commit(s.patches)
                return s
            reasons.append(why)
        if not reasons:
            raise ConnectiveError(f"{name}: no admissible attachment")
        common = max(set(reasons), key=reasons.count)
        raise ConnectiveError(f"{name}: none of {len(reasons)} placements is clean; most often it {common}")


def _ligament(row, placer: _Placer, shape: str = "strap") -> Structure:
    """A ligament of the table: a plug if interosseous, else a strap, (``shape="band"``) a round band or
    (``shape="rim"``) a rim plug: a plug across the joint gap at its rim on the ligament's side, where the facing
    faces of the two bones lie farthest toward that side (``_rim_toward``)."""
    name, a, b = row.ligament, row.bone_a, row.bone_b
    p, scale, axes = placer.p, placer.scale, placer.axes
    toward = anatomy.direction(axes, row.toward) if row.toward else None
    width = float(row.width_mm)
    rim = shape == "rim" and row.side != "interosseous"
    plug_shape = row.side == "interosseous" or rim
    if shape == "band" and not plug_shape:
        bands = _band_attempts(name, "ligament", a, b, anatomy.direction(axes, row.side), width,
                               float(row.thickness_mm), toward, placer, float(row.length_max_mm))
        return placer.first_clean(name, bands)
    if rim:
        toward = _rim_toward(anatomy.direction(axes, row.side), toward)
    if plug_shape:
        # a rim plug spans what its ligament spans, up to the table's length bound, not only a joint gap
        gap = float(row.length_max_mm) if rim else p.max_plug_gap_mm
        ca, cb = placer.facing(a, b, gap), placer.facing(b, a, gap)
        what = f"faces of {{}} look toward {{}} within {gap * scale:.1f} mm"
    else:
        n = anatomy.direction(axes, row.side)
        t = float(row.thickness_mm) * scale
        clear = t + 2 * p.clearance_mm * scale
        ca, cb = placer.candidates(a, n, clear), placer.candidates(b, n, clear)
        what = f"free {row.side} face on {{}} ({clear:.1f} mm of soft tissue above it, toward {{}})"
    if not len(ca) or not len(cb):
        raise ConnectiveError(f"{name}: no " + what.format(*((a, b) if not len(ca) else (b, a))))
    xa, xb = placer.bones[a].vertices, placer.bones[b].vertices
    fixed = placer.override_pair(name, a, b, ca, cb)
    if fixed is not None:
        pairs = [fixed]
    else:
        sep = None if plug_shape else n
        pairs = [(int(ca[i]), int(cb[j])) for i, j in
                 attachments.ranked_pairs(xa[ca], xb[cb], toward, p.nearest_slack_mm * scale, p.attempts, sep,
                                          p.min_patch_separation_mm * scale)]
        if not plug_shape:
            pairs = _within_length(name, row.side, a, b, pairs, xa, xb, float(row.length_max_mm) * scale)

    def attempt(va, vb):
        def make():
            pa, pb = placer.patch(a, va, ca, width, xb[vb]), placer.patch(b, vb, cb, width, xa[va])
            if plug_shape:
                (mesh, line, ranges), crossings = plug(placer.bones, pa, pb), None
            else:
                mesh, line, ranges, crossings = strap(placer.bones, pa, pb, n, t, placer.obstacles,
                                                      placer.skin_obstacle, p, scale)
            length = _within_bound(_polyline_length(line), float(row.length_max_mm) * scale)
            mesh = _orient(mesh)
            if mesh is None:
                return None
            return Structure(name, "ligament", "rim" if rim else "plug" if plug_shape else "strap", (a, b), [pa, pb],
                             mesh, length, line, ranges, crossings=crossings)
        return make

    return placer.first_clean(name, [attempt(va, vb) for va, vb in pairs])


def _thinned(row, placer: _Placer) -> Structure:
    """A ligament of the table as a strap of ``min_thickness_fraction`` of its table thickness (the thinnest a strap
    may become under thin skin)."""
    f = placer.p.min_thickness_fraction
    s = _ligament(row._replace(thickness_mm=float(row.thickness_mm) * f), placer)
    s.thickness_fraction = f
    return s


def _ladder(row, placer: _Placer) -> tuple[Structure, str]:
    """A ligament placed by the shapes :func:`build` tries in turn: plug (interosseous) or strap, round band, thinned
    strap (:func:`_thinned`), rim plug. The first clean one, and why the shapes before it were not ('' for the
    first); raises :class:`ConnectiveError` with every shape's reason where none is."""
    if row.side == "interosseous":
        return _ligament(row, placer), ""
    f = placer.p.min_thickness_fraction
    reasons: list[str] = []
    for how, make in (("as a strap", lambda: _ligament(row, placer)),
                      ("as a round band", lambda: _ligament(row, placer, "band")),
                      (f"as a strap of {f:g} × its thickness", lambda: _thinned(row, placer)),
                      (f"as a plug at the joint's {row.side} rim", lambda: _ligament(row, placer, "rim"))):
        try:
            return make(), "; ".join(reasons)
        except ConnectiveError as exc:
            reasons.append(f"{how}: {exc}")
    raise ConnectiveError("; ".join(reasons))


def _rim_toward(side: np.ndarray, toward: np.ndarray | None) -> np.ndarray:
    """The direction a rim plug is pushed in: the ligament's side, tilted toward its ``toward`` where it has one
    (both unit vectors; their sum, normalised)."""
    d = side if toward is None else side + toward
    return d / np.linalg.norm(d)


def _within_length(name: str, side: str, a: str, b: str, pairs: list[tuple[int, int]], xa: np.ndarray,
                   xb: np.ndarray, max_mm: float) -> list[tuple[int, int]]:
    """The attachment pairs no farther apart than the table's length bound. A strap runs from patch to patch, and
    its patches grow away from each other from these two vertices (but for the ring of faces around each), so it
    is no shorter than the straight line between them: a pair farther apart could only give a strap out of bounds.
    Raises, naming the nearest pair's distance, where none is left."""
    if not pairs or not np.isfinite(max_mm):
        return pairs
    gap = np.array([np.linalg.norm(xa[i] - xb[j]) for i, j in pairs])
    if (gap > max_mm).all():
        raise ConnectiveError(f"{name}: no pair of free {side} faces on {a} and {b} within its length bound of "
                              f"{max_mm:.1f} mm (the nearest of {len(pairs)} pairs lie {gap.min():.1f} mm apart)")
    return [ij for ij, g in zip(pairs, gap) if g <= max_mm]


def _within_bound(length: float, max_mm: float) -> float:
    """A structure's length (mm), refused (ValueError: the attempt is not clean) where it exceeds its table bound."""
    if np.isfinite(max_mm) and length > max_mm:
        raise ValueError(f"would run {length:.0f} mm, over its length bound of {max_mm:.0f} mm")
    return length


def _fascia(row, placer: _Placer, shape: str = "strap") -> Structure:
    """A plantar fascia band of the table: a strap or (``shape="band"``) a round band."""
    name, a, b = row.band, row.origin_bone, row.insertion_bone
    p, scale, axes = placer.p, placer.scale, placer.axes
    n = anatomy.direction(axes, "plantar")
    if shape == "band":
        return placer.first_clean(name, _band_attempts(name, "fascia", a, b, n, float(row.width_mm),
                                                       float(row.thickness_mm), None, placer,
                                                       float(row.length_max_mm)))
    t = float(row.thickness_mm) * scale
    clear = t + 2 * p.clearance_mm * scale
    ca, cb = placer.candidates(a, n, clear), placer.candidates(b, n, clear)
    if not len(ca) or not len(cb):
        raise ConnectiveError(f"{name}: no free plantar face on {a if not len(ca) else b}")
    xa, xb = placer.bones[a].vertices, placer.bones[b].vertices
    # origin: the tuberosity's extreme point moved across the foot to this band's lane, nearest first;
    # insertion: the proximal (posterior) end of the insertion bone's plantar side, farthest first
    tip = xa[attachments.extreme_vertex(xa, ca, anatomy.direction(axes, row.origin_extreme))]
    lane = tip + float(row.origin_offset_medial_mm) * scale * axes.medial
    oa = ca[np.argsort(np.linalg.norm(xa[ca] - lane, axis=1), kind="stable")][:6]
    ob = cb[np.argsort(-(xb[cb] @ -axes.long), kind="stable")][:6]
    fixed_a, fixed_b = placer.override(name, "a", a, ca), placer.override(name, "b", b, cb)
    oa = [fixed_a] if fixed_a is not None else oa
    ob = [fixed_b] if fixed_b is not None else ob
    pairs = sorted(((i, j) for i in range(len(oa)) for j in range(len(ob))), key=lambda ij: (ij[0] + ij[1], ij))
    sheet_p = dataclasses.replace(p, row_spacing_mm=p.fascia_row_spacing_mm)

    def attempt(va, vb):
        def make():
            pa = placer.patch(a, va, ca, float(row.width_mm), xb[vb])
            pb = placer.patch(b, vb, cb, float(row.width_mm), xa[va])
            mesh, line, ranges, crossings = strap(placer.bones, pa, pb, n, t, placer.obstacles, placer.skin_obstacle,
                                                  sheet_p, scale)
            length = _within_bound(_polyline_length(line), float(row.length_max_mm) * scale)
            mesh = _orient(mesh)
            return None if mesh is None else Structure(name, "fascia", "strap", (a, b), [pa, pb], mesh,
                                                       length, line, ranges, crossings=crossings)
        return make

    return placer.first_clean(name, [attempt(int(oa[i]), int(ob[j])) for i, j in pairs[:p.attempts]])


def _band_attempts(name, kind, a, b, n, width, thickness, toward, placer: _Placer, max_length_mm: float):
    """Placements of a ligament or fascia band as a round band (``tube`` between two patches), for where no strap
    is clean: first with the strap's cross-section (radius √(width·thickness/π)), then with radius thickness/2.
    Each rises from its patch along ``n``, runs along a shortest path through the free soft tissue
    (``routing.route_between``) and comes down onto the other patch along ``-n``; a detour longer than the table's
    length bound is refused, and so, before it is routed, is a pair of patches farther apart than the bound. Yields
    the attempts lazily (the candidate search costs time)."""
    p, scale = placer.p, placer.scale
    xa, xb = placer.bones[a].vertices, placer.bones[b].vertices
    basis = np.vstack([placer.axes.long, placer.axes.medial, placer.axes.up])
    for r_mm in dict.fromkeys((np.sqrt(width * thickness / np.pi), thickness / 2)):
        r = r_mm * scale
        lift = r + 2 * p.clearance_mm * scale
        clear = 2 * r + 2 * p.clearance_mm * scale
        ca, cb = placer.candidates(a, n, clear), placer.candidates(b, n, clear)
        # the riser (radius r, up to lift along n) keeps r + clearance from everything beside it, too
        need = r + p.clearance_mm * scale
        ca = ca[placer.obstacles.distance(xa[ca] + lift * n, 2 * need) >= need]
        cb = cb[placer.obstacles.distance(xb[cb] + lift * n, 2 * need) >= need]
        if not len(ca) or not len(cb):
            continue
        fixed = placer.override_pair(name, a, b, ca, cb)
        if fixed is not None:
            pairs = [fixed]
        else:
            pairs = [(int(ca[i]), int(cb[j])) for i, j in
                     attachments.ranked_pairs(xa[ca], xb[cb], toward, p.nearest_slack_mm * scale, p.band_attempts, n,
                                              2 * lift)]
        for va, vb in pairs:
            def make(va=va, vb=vb, r=r, lift=lift, ca=ca, cb=cb):
                pa = placer.patch(a, va, ca, 2 * r / scale)
                pb = placer.patch(b, vb, cb, 2 * r / scale)
                ma, mb = placer.bones[a], placer.bones[b]
                # the centre line runs from one patch's outline centre to the other's, so it is no shorter than the
                # straight line between them: a pair farther apart than the bound is refused before its routing
                # (chapter 2, the same structures: default foot, paper, 80 s → 69 s; phantom, ci, 92 s → 46 s)
                apart = float(np.linalg.norm(ma.vertices[pa.loop].mean(0) - mb.vertices[pb.loop].mean(0)))
                if np.isfinite(max_length_mm) and apart > max_length_mm * scale:
                    raise ValueError(f"would run at least {apart:.0f} mm (its patches lie that far apart), over its "
                                     f"length bound of {max_length_mm * scale:.0f} mm")
                try:
                    path = routing.route_between(pa.centre(ma) + lift * n, pb.centre(mb) + lift * n, r,
                                                 placer.obstacles, placer.skin, p.band, scale, basis)
                except routing.RouteError as exc:
                    raise ValueError(str(exc)) from exc
                mesh, line, ranges, _ = tube(ma, pa, path, r, n, p.tendon.ring_vertices, (mb, pb, n))
                length = _within_bound(_polyline_length(line), max_length_mm * scale)
                mesh = _orient(mesh)
                return None if mesh is None else Structure(name, kind, "band", (a, b), [pa, pb], mesh, length, line,
                                                           ranges)
            yield make


@dataclass
class _Insertion:
    """Where a tendon may insert: candidate vertices ``cand`` of its bone, the ``order`` (indices into ``cand``)
    in which they are tried, the free lift heights above each (``room``) and the tendon's radius and side."""

    bone: str
    n: np.ndarray
    r: float
    cand: np.ndarray
    order: list[int]
    room: np.ndarray
    lifts: np.ndarray


def _insertion(row, placer: _Placer) -> _Insertion:
    """The tendon's insertion candidates on its bone's named side, with room for the tendon above them, the most
    extreme along ``insertion_extreme`` first (three at most), or the patient's explicit attachment."""
    name, bone = row.tendon, row.insertion_bone
    p, scale, axes = placer.p, placer.scale, placer.axes
    n = anatomy.direction(axes, row.insertion_side)
    r = float(row.radius_mm) * scale
    clear = 2 * r + 2 * p.clearance_mm * scale
    cand = placer.candidates(bone, n, clear)
    if not len(cand):
        raise ConnectiveError(f"{name}: no free {row.insertion_side} face on {bone} for its insertion")
    x = placer.bones[bone].vertices
    need = r + p.tendon.margin_mm * scale
    lifts = r + 2 * p.clearance_mm * scale + np.arange(0, 6) * 0.5 * scale
    room = np.column_stack([placer.obstacles.distance(x[cand] + h * n, 2 * need) >= need for h in lifts])
    ok = room.any(axis=1)
    if not ok.any():
        raise ConnectiveError(f"{name}: no {row.insertion_side} face of {bone} has room for a {r:.1f} mm tendon")
    fixed = placer.override(name, "a", bone, cand)
    order = np.argsort(-(x[cand] @ anatomy.direction(axes, row.insertion_extreme)), kind="stable")
    order = [int(i) for i in order if ok[i]][:3]
    if fixed is not None:
        order = [int(np.flatnonzero(cand == fixed)[0])] if fixed in cand else order
    return _Insertion(bone, n, r, cand, order, room, lifts)


def _reserve_insertion(row, placer: _Placer) -> tuple[str, np.ndarray]:
    """Mark the faces of the tendon's first insertion patch as used, so the ligaments placed before the tendons
    leave them free; returns (bone, faces) for :func:`_tendon` to release. Nothing is reserved where the tendon
    has no admissible insertion (its own placement then says why)."""
    try:
        ins = _insertion(row, placer)
        patch = placer.patch(ins.bone, int(ins.cand[ins.order[0]]), ins.cand, 2 * ins.r / placer.scale)
    except (ConnectiveError, AttachmentError):
        return row.insertion_bone, np.zeros(0, dtype=np.int64)
    faces = patch.faces[~placer.used[ins.bone][patch.faces]]
    placer.used[ins.bone][faces] = True
    return ins.bone, faces


def _tendon(row, waypoints: pd.DataFrame, placer: _Placer, cut_point: np.ndarray, cut_normal: np.ndarray,
            reserved: tuple[str, np.ndarray] | None = None) -> Structure:
    """A tendon of the table: a tube from its insertion patch through its waypoints to the shank cut. ``reserved``:
    the faces :func:`_reserve_insertion` kept for it, released first."""
    name = row.tendon
    p, scale, axes = placer.p, placer.scale, placer.axes
    if reserved is not None:
        placer.used[reserved[0]][reserved[1]] = False
    ins = _insertion(row, placer)
    bone, n, r, cand, order, room, lifts = ins.bone, ins.n, ins.r, ins.cand, ins.order, ins.room, ins.lifts
    marks = []
    for w in waypoints.itertuples():
        xw = placer.bones[w.bone].vertices
        tip = xw[np.argmax(xw @ anatomy.direction(axes, w.extreme))]
        marks.append(tip + float(w.offset_mm) * scale * anatomy.direction(axes, w.offset_direction))
    mesh_b = placer.bones[bone]

    def attempt(i, margin_factor, dense):
        def make():
            patch = placer.patch(bone, int(cand[i]), cand, 2 * r / scale)
            start = patch.centre(mesh_b) + lifts[int(np.argmax(room[i]))] * n
            rp = dataclasses.replace(p.tendon, margin_mm=p.tendon.margin_mm * margin_factor)
            if dense:  # rings every ring_spacing_mm all along, where sparse rings on straight runs cut a corner
                rp = dataclasses.replace(rp, max_ring_spacing_mm=rp.ring_spacing_mm)
            try:
                path = routing.route(start, marks, cut_point, cut_normal, r, placer.obstacles, placer.skin, rp, scale,
                                     np.vstack([axes.long, axes.medial, axes.up]))
            except routing.RouteError as exc:
                raise ValueError(str(exc)) from exc
            mesh, line, ranges, end = tube(mesh_b, patch, path, r, n, p.tendon.ring_vertices)
            mesh = _orient(mesh)
            if mesh is None:
                return None
            direction = line[-1] - line[-2]
            return Structure(name, "tendon", "tube", (bone,), [patch], mesh, _polyline_length(line), line, ranges,
                             direction / np.linalg.norm(direction), end)
        return make

    return placer.first_clean(name, [attempt(i, f, dense) for dense in (False, True) for f in (1.0, 2.0)
                                     for i in order])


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


def tube(mesh_b: trimesh.Trimesh, patch: Patch, path: np.ndarray, r: float, n: np.ndarray, k: int,
         end: tuple[trimesh.Trimesh, Patch, np.ndarray] | None = None):
    """A tube of rings of ``k`` points of radius ``r`` along ``path``, leaving the patch along ``n``, closed by a
    flat end cap (a tendon) or, with ``end = (mesh, patch, n_end)``, by that second patch, arrived at along
    ``-n_end`` (a ligament or fascia band run as a round band). Returns the solid, its centre line, the vertex
    ranges copied from the bones and the end cap's vertices (None with a second patch)."""
    ids, fpatch = _patch_mesh_vertices(mesh_b, patch)
    xp = mesh_b.vertices[ids]
    loop = np.searchsorted(ids, patch.loop)
    path = _clear_of_end_rings(path, r, both=end is not None)
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1)[:, None]
    # the first ring halves the turn from the patch normal to the path (a ring facing the normal would be cut by
    # the tube's first segment where the path turns away at 90°); likewise the last ring of a round band
    tangents[0] = _unit(_unit(n) + _unit(path[1] - path[0]))
    if end is not None:
        tangents[-1] = _unit(_unit(-end[2]) + _unit(path[-1] - path[-2]))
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


def _inside_skin(mesh: trimesh.Trimesh, skin: trimesh.Trimesh, margin: float) -> tuple[bool, float]:
    """Whether every vertex lies inside the skin, and the smallest depth (mm) below it."""
    depth = -proximity.signed_gap(mesh.vertices, skin)
    return bool(depth.min() >= margin), float(depth.min())


def _free_part(s: Structure) -> trimesh.Trimesh:
    """The structure without its patch faces (which coincide with bone faces by construction)."""
    m = s.mesh
    on_bone = np.zeros(len(m.faces), dtype=bool)
    for lo, hi in s.patch_ranges:
        on_bone |= np.all((m.faces >= lo) & (m.faces < hi), axis=1)
    return trimesh.Trimesh(m.vertices, m.faces[~on_bone], process=False)


def check(structures: dict[str, Structure], bones: dict[str, trimesh.Trimesh], skin: trimesh.Trimesh,
          skin_margin_mm: float = 0.0) -> pd.DataFrame:
    """Per structure: closed, faces crossing a bone, crossing another structure, depth inside the skin."""
    rows = []
    free = {n: _free_part(s) for n, s in structures.items()}
    own = {n: intersect.intersecting_faces(m) for n, m in free.items()}  # each surface's own crossings, once
    own_bone: dict[str, int] = {}
    crossings = {n: 0 for n in structures}
    names = list(structures)
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if intersect.boxes_overlap(structures[a].mesh, structures[b].mesh):
                k = intersect.intersecting_faces(free[a], free[b]) - own[a] - own[b]
                if k > 0:
                    crossings[a] += k
                    crossings[b] += k
    for name, s in structures.items():
        bone_hits = 0
        for bn, m in bones.items():
            if intersect.boxes_overlap(s.mesh, m):
                if bn not in own_bone:
                    own_bone[bn] = intersect.intersecting_faces(m)
                bone_hits += intersect.intersecting_faces(free[name], m) - own_bone[bn]
        ok_skin, depth = _inside_skin(s.mesh, skin, skin_margin_mm)
        rows.append({"structure": name, "closed": bool(s.mesh.is_watertight and s.mesh.is_winding_consistent),
                     "self_intersecting_faces": own[name], "bone_crossing_faces": bone_hits,
                     "structure_crossing_faces": crossings[name], "skin_depth_mm": depth, "inside_skin": ok_skin})
    return pd.DataFrame(rows).set_index("structure")


def table(structures: dict[str, Structure]) -> pd.DataFrame:
    """Per structure: kind, bones, length (mm), mean cross-section (mm²), volume (mm³), patch faces."""
    rows = []
    for s in structures.values():
        vol = float(s.mesh.volume)
        rows.append({"structure": s.name, "kind": s.kind, "shape": s.shape, "bones": " – ".join(s.bones),
                     "length_mm": s.length_mm, "mean_cross_section_mm2": vol / s.length_mm if s.length_mm else np.nan,
                     "volume_mm3": vol, "patch_faces": " / ".join(str(len(p.faces)) for p in s.patches),
                     "nodes": len(s.mesh.vertices), "faces": len(s.mesh.faces),
                     "thickness_fraction": s.thickness_fraction})
    return pd.DataFrame(rows).set_index("structure")


def _joint_site(xa: np.ndarray, xb: np.ndarray, n: np.ndarray, reach: float) -> np.ndarray:
    """Where a ligament on side ``n`` of the joint between two bones (vertices ``xa``, ``xb``) lies: the midpoint
    of each bone's vertex farthest toward ``n`` among those within ``reach`` of their closest approach to the
    other bone."""
    da, db = cKDTree(xb).query(xa)[0], cKDTree(xa).query(xb)[0]
    gap = min(da.min(), db.min())
    ia, ib = np.flatnonzero(da <= gap + reach), np.flatnonzero(db <= gap + reach)
    return 0.5 * (xa[ia[np.argmax(xa[ia] @ n)]] + xb[ib[np.argmax(xb[ib] @ n)]])


def _fascia_course(row, placer: _Placer, step_mm: float = 2.0) -> np.ndarray:
    """Points every ``step_mm`` along the straight line a fascia band runs: from its origin lane at the tuberosity
    (as :func:`_fascia` finds it) to the lowest vertex of its insertion bone."""
    axes, scale = placer.axes, placer.scale
    xa, xb = placer.bones[row.origin_bone].vertices, placer.bones[row.insertion_bone].vertices
    tip = xa[np.argmax(xa @ anatomy.direction(axes, row.origin_extreme))]
    start = tip + float(row.origin_offset_medial_mm) * scale * axes.medial
    end = xb[np.argmin(xb @ axes.up)]
    k = max(2, int(np.ceil(np.linalg.norm(end - start) / (step_mm * scale))) + 1)
    return start + np.linspace(0.0, 1.0, k)[:, None] * (end - start)


def _fascia_ladder(row, placer: _Placer) -> tuple[Structure, str]:
    """A fascia band placed as :func:`build` tries it: strap, then round band; as :func:`_ladder`."""
    try:
        return _fascia(row, placer), ""
    except ConnectiveError as exc:
        why = f"as a strap: {exc}"
    try:
        return _fascia(row, placer, "band"), why
    except ConnectiveError as exc:
        raise ConnectiveError(f"{why}; as a round band: {exc}") from None


def _rip_up(name: str, place, site: np.ndarray, bones: set | None, rows: dict, out: dict[str, Structure],
            placer: _Placer, obstacles: Obstacles, k: int, log=lambda msg: None):
    """Place the missing structure ``name`` (``place()``: its structure and why its earlier shapes failed, or
    ConnectiveError) by lifting one of the ``k`` placed ligaments (not interosseous plugs; with ``bones``, only those
    on one of them) whose centre lines pass nearest the points ``site``, nearest first, and placing the lifted one
    again after it (:func:`_ladder`, its row in ``rows``). The first swap where both are placed is kept:
    ``((new structure, why), (the lifted one placed again, why), the lifted one's shape before)``; None where no
    swap works, with ``out``, the obstacles and the used faces as they were. ``log`` is told each try's outcome."""
    tree = cKDTree(np.atleast_2d(site))
    near = sorted((float(tree.query(s.centreline)[0].min()), n) for n, s in out.items()
                  if s.kind == "ligament" and s.shape != "plug" and (bones is None or bones & set(s.bones)))

    def lift(what: str) -> Structure:
        s = out.pop(what)
        obstacles.remove(what)
        placer.release(s.patches)
        return s

    def put(s: Structure) -> None:  # the patches are committed already (first_clean) or again here
        out[s.name] = s
        obstacles.add(s.name, s.mesh, s.patch_ranges)
        placer.commit(s.patches)

    for _, other in near[:k]:
        old = lift(other)
        try:
            new = place()
        except ConnectiveError:
            put(old)
            log(f"{name}: no room with {other} lifted")
            continue
        put(new[0])
        try:
            again = _ladder(rows[other], placer)
        except ConnectiveError:
            lift(name)
            put(old)
            log(f"{name}: placed with {other} lifted, but {other} then finds no room")
            continue
        put(again[0])
        log(f"{name}: placed as a {new[0].shape} with {other} lifted ({old.shape}) and placed again as a "
            f"{again[0].shape}")
        return new, again, old.shape
    return None


def _rip_up_ligament(row, rows: dict, out: dict[str, Structure], placer: _Placer, obstacles: Obstacles, k: int,
                     log=lambda msg: None):
    """:func:`_rip_up` for the missing ligament ``row``: among the ligaments on its two bones, nearest its site on
    the joint (:func:`_joint_site`), placed by :func:`_ladder`."""
    a, b = row.bone_a, row.bone_b
    site = _joint_site(placer.bones[a].vertices, placer.bones[b].vertices,
                       anatomy.direction(placer.axes, row.side), placer.p.max_plug_gap_mm * placer.scale)
    return _rip_up(row.ligament, lambda: _ladder(row, placer), site, {a, b}, rows, out, placer, obstacles, k, log)


def placement_order(ligs: pd.DataFrame, bones: dict[str, trimesh.Trimesh]) -> list:
    """The ligament rows in the order they are placed, deepest first: the interosseous plugs, then the ``deep``
    ligaments of the table (in a joint's wall, against a third bone), then the rest; within each, the closest
    bones first (least vertex-to-vertex gap), so the longest spans come last. Ties keep the table's order."""
    gaps = {}
    for r in ligs.itertuples():
        key = (r.bone_a, r.bone_b)
        if key not in gaps:
            gaps[key] = float(cKDTree(bones[r.bone_b].vertices).query(bones[r.bone_a].vertices)[0].min())
    return sorted(ligs.itertuples(), key=lambda r: (r.side != "interosseous", not r.deep, gaps[(r.bone_a, r.bone_b)]))


def build(bones: dict[str, trimesh.Trimesh], skin: trimesh.Trimesh, cut_point: np.ndarray, cut_normal: np.ndarray,
          body_weight_N: float, params: ConnectiveParams | None = None, overrides: pd.DataFrame | None = None,
          folder=None, strict: bool = True, verbose: bool = True,
          kinds: tuple[str, ...] = ("ligament", "tendon", "fascia")) -> ConnectiveTissue:
    """All ligaments, tendons and fascia bands of the tables on these (chapter-1) surfaces.

    ``overrides`` (optional, from the patient folder's ``attachments.csv``): rows ``structure, end, x_mm, y_mm,
    z_mm`` placing that end's attachment at the bone vertex nearest to the point. Raises
    :class:`ConnectiveError` naming the structure whose rule cannot be met; with ``strict=False`` such structures
    are left out and listed with the reason in ``summary["failed"]`` instead. ``kinds`` limits the build to some of
    ligament / tendon / fascia (the counts of the others are then 0); the tendons' insertion patches are kept free
    of ligaments in any case.
    """
    from . import loads  # noqa: PLC0415

    p = params or ConnectiveParams()
    t0 = time.perf_counter()
    axes = plantar_frame(bones)
    scale = foot_scale(bones, axes)
    segs = set(bones)
    ligs, tens, ways, fas = (anatomy.ligaments(segs, folder), anatomy.tendons(segs, folder),
                             anatomy.tendon_waypoints(segs, folder), anatomy.fascia(segs, folder))
    ligs = ligs if "ligament" in kinds else ligs.iloc[:0]
    all_tendons, tens = tens, tens if "tendon" in kinds else tens.iloc[:0]
    fas = fas if "fascia" in kinds else fas.iloc[:0]
    obstacles = Obstacles(bones)
    placer = _Placer(bones, skin, axes, obstacles, p, scale, overrides)
    cut_normal = np.asarray(cut_normal, float) / np.linalg.norm(cut_normal)
    for name, mesh in bones.items():  # faces at the shank cut take no attachment: a structure there would touch
        height = (mesh.vertices[mesh.faces] - cut_point) @ cut_normal  # the cap, which is part of the skin's cap
        placer.used[name] |= height.max(axis=1) > -p.cap_margin_mm * scale
    out: dict[str, Structure] = {}

    failed: dict[str, str] = {}

    def add(name: str, make, *args, how: str = "") -> Structure | None:
        try:
            s = make(*args)
        except ConnectiveError as exc:
            failed[name] = f"{failed[name]}; {how}: {exc}" if name in failed else str(exc)
            return None
        failed.pop(name, None)
        out[s.name] = s
        obstacles.add(s.name, s.mesh, s.patch_ranges)
        return s

    def give_up() -> None:
        if strict and failed:
            raise ConnectiveError(next(iter(failed.values())))

    order = placement_order(ligs, bones)
    # first the shapes that fit the tissue best: plugs and straps, then the fascia as straps (the most superficial
    # plantar layer: a strap under the sole needs the tissue above the skin's clearance), then the tendons (they
    # carry the loads; their insertion patches are reserved before any ligament); what found no clean strap is then
    # run as a round band. Without the reservation, the default foot's tibialis posterior lost its insertion on the
    # navicular to a ligament after a change of chapter 1's surfaces by a few hundredths of a millimetre. The
    # reservation holds whether or not the tendons are built, so the ligaments are placed alike either way.
    reserved = {row.tendon: _reserve_insertion(row, placer) for row in all_tendons.itertuples()}
    for row in order:
        add(row.ligament, _ligament, row, placer)
    _log(f"{len(ligs) - len(failed)} of {len(ligs)} ligaments as plugs and straps", t0, verbose)
    for row in fas.itertuples():
        add(row.band, _fascia, row, placer)
    _log(f"{len(fas)} fascia bands as straps", t0, verbose)
    for row in tens.itertuples():
        add(row.tendon, _tendon, row, ways[ways.tendon == row.tendon], placer, np.asarray(cut_point, float),
            cut_normal, reserved[row.tendon])
    _log(f"{len(tens)} tendons", t0, verbose)
    for row in order:
        if row.ligament in failed and row.side != "interosseous":
            add(row.ligament, _ligament, row, placer, "band", how="as a round band")
    for row in fas.itertuples():
        if row.band in failed:
            add(row.band, _fascia, row, placer, "band", how="as a round band")
    # last, what is still missing as a strap of min_thickness_fraction of its table thickness: the thinnest a
    # strap may become under thin skin; between crowded bones a thinner strap needs less free tissue above its
    # patches and crosses less. Placed last, so it changes nothing placed before.
    thinned: dict[str, str] = {}  #: why each thinned strap found no placement at its table thickness
    for row in order:
        if row.ligament in failed and row.side != "interosseous":
            why = failed[row.ligament]
            if add(row.ligament, _thinned, row, placer, how=f"as a strap of {p.min_thickness_fraction:g} × its "
                                                               "thickness"):
                thinned[row.ligament] = why
    # last of all, what is still missing as a rim plug: fibres across the joint gap at its rim on the ligament's side,
    # for a joint whose surface on that side is taken or lies under too little tissue (the midfoot's crowded bones).
    # Shorter than the ligament it stands for (it spans the gap, not the joint's outside); placed last, so it changes
    # nothing placed before.
    rims: dict[str, str] = {}  #: why each rim plug found no strap, band or thinned strap
    for row in order:
        if row.ligament in failed and row.side != "interosseous":
            why = failed[row.ligament]
            if add(row.ligament, _ligament, row, placer, "rim", how=f"as a plug at the joint's {row.side} rim"):
                rims[row.ligament] = why
    _log("round bands, thinner straps and rim plugs", t0, verbose)
    # last of all, each ligament or fascia band still missing may take the room of a placed ligament near it
    # ("rip-up and re-place", as in wire routing): that one is lifted, the missing one placed by the shapes above in
    # turn, then the lifted one placed again the same way. Kept only where both are placed, else undone exactly; so
    # every structure stays clean of all the others and no count falls. Operated feet lost a ligament to a
    # neighbour placed first that had room elsewhere (chapter 7).
    swaps: dict[str, list[str]] = {}  #: each structure placed by lifting a ligament: that one, its shape before
    by_name, k = {row.ligament: row for row in order}, p.rip_up_neighbours

    def record(done) -> None:
        if done is None:
            return
        (s_new, _), (s_old, why_old), shape_before = done
        swaps[s_new.name] = [s_old.name, shape_before]
        for s_, why in ((s_new, failed.pop(s_new.name)), (s_old, why_old)):
            thinned.pop(s_.name, None)
            rims.pop(s_.name, None)
            if s_.thickness_fraction < 1:
                thinned[s_.name] = why
            if s_.shape == "rim":
                rims[s_.name] = why

    def log(msg: str) -> None:
        _log(msg, t0, verbose)

    for row in order:
        if k > 0 and row.ligament in failed and row.side != "interosseous":
            record(_rip_up_ligament(row, by_name, out, placer, obstacles, k, log))
    for row in fas.itertuples():  # a band lifts any ligament near its course (it runs under the bones)
        if k > 0 and row.band in failed:
            record(_rip_up(row.band, lambda row=row: _fascia_ladder(row, placer), _fascia_course(row, placer), None,
                           by_name, out, placer, obstacles, k, log))
    _log(f"{len(swaps)} placed by lifting a ligament", t0, verbose)
    give_up()
    out = {name: out[name] for name in list(ligs.ligament) + list(tens.tendon) + list(fas.band) if name in out}
    checks = check(out, bones, skin)
    tab = table(out).join(checks)
    _log("checked", t0, verbose)
    forces = loads.scaled_tendon_forces(body_weight_N)
    lig = tab[tab.kind == "ligament"]
    summary = {
        "n_ligaments": int((tab.kind == "ligament").sum()),
        "n_tendons": int((tab.kind == "tendon").sum()),
        "n_fascia_bands": int((tab.kind == "fascia").sum()),
        "ligament_length_min_mm": float(lig.length_mm.min()),
        "ligament_length_max_mm": float(lig.length_mm.max()),
        "n_intersections": int((tab.self_intersecting_faces + tab.bone_crossing_faces).sum()
                               + tab.structure_crossing_faces.sum() // 2),
        "tendon_force_total_N": float(sum(forces[n] for n in tens.tendon)),
        "body_weight_N": float(body_weight_N),
        "foot_scale": scale,
        "n_failed": len(failed),
        "n_thinned": len(thinned),
        "thinned": thinned,
        "n_rim_plugs": len(rims),
        "rim_plugs": rims,
        "n_swaps": len(swaps),
        "swaps": swaps,
        "failed": failed,
        "connective_time_s": time.perf_counter() - t0,
    }
    return ConnectiveTissue(out, axes, scale, tab, summary)


def _log(msg: str, t0: float, verbose: bool) -> None:
    if verbose:
        print(f"[connective {time.perf_counter() - t0:6.1f} s] {msg}", flush=True)


def save(ct: ConnectiveTissue, folder, forces_N: dict[str, float] | None = None) -> dict:
    """Write each structure (``structures/<name>.ply``, double precision), the table (``structures.csv``), the
    attachment patches as bone face indices (``attachments.json``) and the tendon loading data (``tendons.json``:
    end-face vertex indices, pull direction, force in N) to ``folder``."""
    import json  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    from . import atomic, surface_io  # noqa: PLC0415

    folder = Path(folder)
    paths_ = surface_io.write_surfaces(folder / "structures", {n: s.mesh for n, s in ct.structures.items()})
    atomic.write_text(folder / "structures.csv", ct.table.round(9).to_csv(float_format="%.6g"))
    patches = {n: [{"bone": pt.bone, "vertex": int(pt.vertex), "faces": [int(f) for f in pt.faces]}
                   for pt in s.patches] for n, s in ct.structures.items()}
    atomic.write_text(folder / "attachments.json", json.dumps(patches, indent=1) + "\n")
    tendons = {n: {"end_vertices": [int(v) for v in s.end_vertices],
                   "direction": [round(float(x), 12) for x in s.end_direction],
                   "force_N": None if forces_N is None else round(float(forces_N[n]), 9)}
               for n, s in ct.structures.items() if s.kind == "tendon"}
    atomic.write_text(folder / "tendons.json", json.dumps(tendons, indent=1) + "\n")
    return paths_


def load_saved(folder) -> tuple[dict[str, tuple[str, trimesh.Trimesh]], dict[str, dict]]:
    """Chapter 2's outputs read back from ``folder``: ``{name: (material, closed surface)}`` for every structure
    placed (the material is its kind: ligament, tendon or fascia) and the tendon loading data of ``tendons.json``
    (``end_vertices``, ``direction``, ``force_N``)."""
    import json  # noqa: PLC0415
    from pathlib import Path  # noqa: PLC0415

    from . import surface_io  # noqa: PLC0415

    folder = Path(folder)
    table_file, tendon_file = folder / "structures.csv", folder / "tendons.json"
    if not table_file.exists() or not tendon_file.exists():
        raise ConnectiveError(f"{folder}: no structures (structures.csv, tendons.json); run chapter 2 "
                              "(02_connective_tissue) for this patient first")
    rows = pd.read_csv(table_file)
    structures = {}
    for name, kind in zip(rows.structure, rows.kind):
        path = folder / "structures" / f"{name}.ply"
        if not path.exists():
            raise ConnectiveError(f"{path}: listed in {table_file.name} but missing")
        structures[name] = (kind, surface_io.read_surface(path))
    return structures, json.loads(tendon_file.read_text())
