"""The placement search: candidate attachment pairs for a ligament, fascia band or tendon, tried against the
obstacles (bones and earlier structures) until one is clean; the ladder strap → round band → thinned strap → rim
plug."""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import numpy as np
import pandas as pd
import trimesh
from scipy.spatial import cKDTree

from flatfoot.connective import attachments, routing
from flatfoot.connective.attachments import AttachmentError, Obstacles, Patch
from flatfoot.connective.checks import _free_part, _inside_skin
from flatfoot.connective.shapes import _orient, _polyline_length, plug, strap, tube
from flatfoot.connective.structures import ConnectiveError, Structure
from flatfoot.geometry import intersect
from flatfoot.patient import anatomy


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
        """Faces of the structure crossing itself, a bone, an earlier structure or the skin, and whether it leaves the
        skin."""
        if s.crossings is not None:  # a strap tested against these obstacles as it was built
            k = s.crossings
        else:
            lo, hi = s.mesh.bounds
            near = self.obstacles.near(lo, hi, 1.0)
            k = intersect.crossing_faces(_free_part(s), near)
        if k:
            return k, f"{k} faces cross a bone, another structure or itself"
        k = intersect.crossing_faces(_free_part(s), [self.skin])  # exact, as TetGen will test it
        if k:
            return k, f"{k} faces cross the skin"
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
                                                       float(row.length_max_mm), rises=(1.0, 2.0)))
    t = float(row.thickness_mm) * scale
    clear = t + 2 * p.clearance_mm * scale
    ca, cb = placer.candidates(a, n, clear), placer.candidates(b, n, clear)
    if not len(ca) or not len(cb):
        raise ConnectiveError(f"{name}: no free plantar face on {a if not len(ca) else b}")
    xa, xb = placer.bones[a].vertices, placer.bones[b].vertices
    # origin: the tuberosity's extreme point moved across the foot to this band's lane, nearest first;
    # insertion: the proximal (posterior) end of the insertion bone's plantar side, farthest first
    lane = anatomy.fascia_lane(xa[ca], axes, scale, row)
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


def _band_attempts(name, kind, a, b, n, width, thickness, toward, placer: _Placer, max_length_mm: float,
                   rises: tuple[float, ...] = (1.0,)):
    """Placements of a ligament or fascia band as a round band (``tube`` between two patches), for where no strap
    is clean: first with the strap's cross-section (radius √(width·thickness/π)), then with radius thickness/2.
    Each rises from its patch along ``n``, runs along a shortest path through the free soft tissue
    (``routing.route_between``) and comes down onto the other patch along ``-n``; a detour longer than the table's
    length bound is refused, and so, before it is routed, is a pair of patches farther apart than the bound. Yields
    the attempts lazily (the candidate search costs time). ``rises``: the riser heights in units of r + 2 clearance,
    each a round of both radii; a fascia band, which has no shape after the round band, is tried with (1, 2) (issue
    39: the short morph's fascia slip 4 crossed its toe's phalanx in 5–7 faces 1.5–6 mm before its end, where the
    tube's straight last piece comes down onto the patch from a route running along the toe). A ligament keeps one
    round: it goes on to a thinned strap and a rim plug, which a second round would pre-empt on the feet placed
    before."""
    p, scale = placer.p, placer.scale
    xa, xb = placer.bones[a].vertices, placer.bones[b].vertices
    basis = np.vstack([placer.axes.long, placer.axes.medial, placer.axes.up])
    radii = dict.fromkeys((np.sqrt(width * thickness / np.pi), thickness / 2))
    for rise, r_mm in itertools.product(rises, radii):
        r = r_mm * scale
        lift = rise * (r + 2 * p.clearance_mm * scale)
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
    marks = [anatomy.waypoint_mark(placer.bones[w.bone].vertices, axes, scale, w) for w in waypoints.itertuples()]
    mesh_b = placer.bones[bone]

    def attempt(i, margin_factor, dense, apart=False, tail_clear=False):
        def make():
            patch = placer.patch(bone, int(cand[i]), cand, 2 * r / scale)
            start = patch.centre(mesh_b) + lifts[int(np.argmax(room[i]))] * n
            rp = dataclasses.replace(p.tendon, margin_mm=p.tendon.margin_mm * margin_factor)
            if dense:  # rings every ring_spacing_mm all along, where sparse rings on straight runs cut a corner
                rp = dataclasses.replace(rp, max_ring_spacing_mm=rp.ring_spacing_mm)
            try:
                path = routing.route(start, marks, cut_point, cut_normal, r, placer.obstacles, placer.skin, rp, scale,
                                     np.vstack([axes.long, axes.medial, axes.up]), tail_clear)
            except routing.RouteError as exc:
                raise ValueError(str(exc)) from exc
            mesh, line, ranges, end = tube(mesh_b, patch, path, r, n, p.tendon.ring_vertices, apart=apart)
            mesh = _orient(mesh)
            if mesh is None:
                return None
            direction = line[-1] - line[-2]
            return Structure(name, "tendon", "tube", (bone,), [patch], mesh, _polyline_length(line), line, ranges,
                             direction / np.linalg.norm(direction), end)
        return make

    # then the same routes with the rings that overlap at tight bends left out (mitred corners), and last those
    # ending where the straight piece to the cut keeps clear of the skin: tried only where every tube before crossed
    # something, so a tendon placed before is placed as it was
    rounds = ((False, False), (True, False), (True, True))
    return placer.first_clean(name, [attempt(i, f, dense, apart, tail) for apart, tail in rounds
                                     for dense in (False, True) for f in (1.0, 2.0) for i in order])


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
    start = anatomy.fascia_lane(xa, axes, scale, row)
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
