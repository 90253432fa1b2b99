"""The courses of the tendons and plantar fascia bands, for an envelope generated around bones alone to enclose.

Chapter 2 places each tendon of ``data/anatomy/tendons.csv`` from its insertion past the landmarks of
``tendon_waypoints.csv`` up to the shank cut, and each fascia band of ``fascia.csv`` straight from its lane on the
calcaneal tuberosity to its insertion bone's plantar side. A real skin holds them: it is shaped by them (the
Achilles tendon behind the heel, the tendons behind the malleoli, the plantar fascia and short plantar muscles
under the arch). An envelope grown only from the bones follows the bones instead: 4 mm over the navicular, the
arch's concavity under the midfoot, so those structures would lie outside it (measured on the default foot
without its skin: 0 of 9 tendons and 0 of 6 fascia bands placed). :func:`courses` gives the same rough courses from
the same tables and landmark rules, without routing, and :func:`points` samples them (a tendon on up to the top
and across to the shank); the envelope (:mod:`flatfoot.surfaces.envelope`) then encloses a tube around them, of
the structure's half-size plus the general tissue layer.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd
import trimesh

from flatfoot.geometry import proximity
from flatfoot.patient import anatomy
from flatfoot.patient import bones as canon
from flatfoot.patient.frame import FootAxes, plantar_frame

#: soft tissue kept between a structure and what it passes (mm; modelling choice, of the order of chapter 2's
#: clearance between a structure and the bones or another structure)
OFF_BONE_MM = 1.0


@dataclass(frozen=True)
class Course:
    """A structure's rough centre line and its half-size across it (mm)."""
    name: str
    line_mm: np.ndarray  #: (k, 3) from the distal attachment toward the proximal one
    radius_mm: float  #: a tendon's radius; a fascia band's half-width
    to_shank: bool  #: a tendon: continues up to the shank cut from its last point


def courses(bones: dict[str, trimesh.Trimesh]) -> list[Course]:
    """Every tendon's and fascia band's course on these bones, by the landmark rules of chapter 2's placement
    (:mod:`flatfoot.connective.placement`): a tendon from its radius + ``OFF_BONE_MM`` over the extreme vertex of
    its insertion bone's side through its waypoints' marks, held over a ligament layer off the bones between; a
    fascia band from its lane on the tuberosity's plantar side to the most posterior vertex of its insertion bone's
    plantar side. ``bones`` may be the patient's bones or chapter 1's segments (a toe: its phalanges,
    ``data/segments.csv``). Structures naming a segment the patient lacks are left out (chapter 2 says so). Table
    lengths are scaled with the foot (:func:`flatfoot.patient.anatomy.foot_scale`)."""
    axes = plantar_frame(bones)
    scale = anatomy.foot_scale(bones, axes)
    table = canon.segment_table()
    parts: dict[str, list[trimesh.Trimesh]] = {}
    for name, mesh in bones.items():
        parts.setdefault(table.get(name, (name,))[0], []).append(mesh)
    seg = {name: np.vstack([m.vertices for m in meshes]) for name, meshes in parts.items()}

    def side(segment: str, spec: str) -> np.ndarray:
        """The segment's vertices on its side toward ``spec`` (all of them if none face it)."""
        n = anatomy.direction(axes, spec)
        x = [m.vertices[anatomy.facing_vertices(m, n)] for m in parts[segment]]
        x = np.vstack(x)
        return x if len(x) else seg[segment]

    ways = anatomy.tendon_waypoints()
    # between its ends a tendon runs over the ligaments on the bones: a layer of the table's usual ligament
    # thickness with OFF_BONE_MM below and above it
    thick = pd.to_numeric(anatomy.ligaments().thickness_mm, errors="coerce")  # interosseous plugs: none
    layer = float(thick.median()) * scale + 2 * OFF_BONE_MM
    out = []
    for row in anatomy.tendons().itertuples():
        steps = ways[ways.tendon == row.tendon]
        if row.insertion_bone not in seg or not set(steps.bone) <= set(seg):
            continue
        r = float(row.radius_mm) * scale
        # the centre over the insertion side's extreme vertex, r + OFF_BONE_MM off it like the rest of the course
        start = anatomy.extreme(side(row.insertion_bone, row.insertion_side), axes, row.insertion_extreme) \
            + (r + OFF_BONE_MM) * anatomy.direction(axes, row.insertion_side)
        marks = [anatomy.waypoint_mark(seg[w.bone], axes, scale, w) for w in steps.itertuples()]
        line = off_bones(along(np.vstack([start, *marks]), 2.0), bones, r + layer)
        out.append(Course(row.tendon, line, r, True))
    for row in anatomy.fascia().itertuples():
        if row.origin_bone not in seg or row.insertion_bone not in seg:
            continue
        # chapter 2's rule on the bones' plantar sides: the origin's lane, the insertion's most posterior vertex
        lane = anatomy.fascia_lane(side(row.origin_bone, "plantar"), axes, scale, row)
        end = anatomy.extreme(side(row.insertion_bone, "plantar"), axes, "posterior")
        out.append(Course(row.band, np.vstack([end, lane]), 0.5 * float(row.width_mm) * scale, False))
    return out


def off_bones(line: np.ndarray, bones: dict[str, trimesh.Trimesh], clear_mm: float, passes: int = 3) -> np.ndarray:
    """``line`` (k, 3) with its inner points moved out of the bones to ``clear_mm`` from them: each point nearer
    (or inside) is put ``clear_mm`` off its closest bone point, on its own side (outside: away from it; inside:
    through it), ``passes`` times (a move can bring a point near another bone). A straight course from an insertion
    to a landmark cuts through the bones between (tibialis posterior through the talus); a tendon goes round them.
    The ends stay."""
    x = line.copy()
    for _ in range(passes):
        inner = x[1:-1]
        gap, closest = np.full(len(inner), np.inf), np.zeros_like(inner)
        for mesh in bones.values():
            near = proximity.near_box(inner, mesh.bounds, clear_mm)
            if not near.any():
                continue
            g, c = proximity.signed_gap_and_closest(inner[near], mesh)
            idx = np.flatnonzero(near)
            take = g < gap[idx]
            gap[idx[take]], closest[idx[take]] = g[take], c[take]
        move = gap < clear_mm
        if not move.any():
            break
        away = inner[move] - closest[move]
        side = np.where(gap[move] >= 0, 1.0, -1.0)
        away *= (side / np.maximum(np.linalg.norm(away, axis=1), 1e-9))[:, None]
        x[1:-1][move] = closest[move] + clear_mm * away
    return x


def points(course: Course, bones: dict[str, trimesh.Trimesh], axes: FootAxes, top: float,
           step_mm: float) -> np.ndarray:
    """Points (k, 3) at most ``step_mm`` apart along ``course`` (mm) and, for a tendon, on up along ``axes.up`` from
    its last point to the height ``top`` (``axes.heights``) and across, at each height, to the centre of the shank
    bones' section there (:func:`shank_centres`): above the ankle a tendon is joined to the leg by fat and muscle
    (the Achilles tendon by Kager's fat pad), so the envelope's section at the shank cut is one outline, not the leg
    and a tube beside it."""
    parts = [along(course.line_mm, step_mm)]
    up = _rising(course, axes, top, step_mm)
    if len(up):
        for x, c in zip(up, shank_centres(bones, axes, axes.heights(up), step_mm)):
            parts.append(along(np.vstack([x, c]), step_mm))
    return np.vstack(parts)


def rims(courses: list[Course], bones: dict[str, trimesh.Trimesh], axes: FootAxes, top: float,
         step_mm: float, fill_mm: float) -> np.ndarray:
    """Points (k, 3) filling the leg's section between the tendons' rising parts at each height (every
    ``step_mm``): the fan of triangles from the shank's centre to each pair of neighbouring tendons by angle about
    it, its outline every ``step_mm`` and its inside every ``fill_mm``. With :func:`points`' spokes alone the
    section keeps narrow slots between the spokes, and a simplified skin folds into them."""
    rising = [r for r in (_rising(c, axes, top, step_mm) for c in courses) if len(r)]
    if len(rising) < 2:
        return np.zeros((0, 3))
    lo = min(float(axes.heights(r[:1])[0]) for r in rising)
    heights = np.arange(lo, top + step_mm, step_mm)
    out = []
    for h, c in zip(heights, shank_centres(bones, axes, heights, step_mm)):
        at = np.array([r[0] + (h - axes.heights(r[:1])[0]) * axes.up for r in rising
                       if axes.heights(r[:1])[0] <= h + 1e-9])
        if len(at) < 2:
            continue
        d = at - c
        ring = at[np.argsort(np.arctan2(d @ axes.medial, d @ axes.long))]
        for a, b in zip(ring, np.roll(ring, -1, axis=0)):
            out += [along(np.vstack([a, b]), step_mm), _triangle(c, a, b, fill_mm)]
    return np.vstack(out) if out else np.zeros((0, 3))


def _triangle(c: np.ndarray, a: np.ndarray, b: np.ndarray, step_mm: float) -> np.ndarray:
    """Points of the triangle (c, a, b) on a barycentric lattice at most about ``step_mm`` apart."""
    n = max(1, int(np.ceil(max(np.linalg.norm(a - c), np.linalg.norm(b - c)) / step_mm)))
    i, j = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
    keep = i + j <= n
    return c + np.outer(i[keep] / n, a - c) + np.outer(j[keep] / n, b - c)


def _rising(course: Course, axes: FootAxes, top: float, step_mm: float) -> np.ndarray:
    """A tendon's rising part: points from its last one up along ``axes.up`` to the height ``top`` (none for a
    fascia band, or a tendon already above it)."""
    last = course.line_mm[-1]
    rise = top - float(axes.heights(last[None])[0])
    if not course.to_shank or rise <= 0:
        return np.zeros((0, 3))
    return along(np.vstack([last, last + rise * axes.up]), step_mm)


def shank_centres(bones: dict[str, trimesh.Trimesh], axes: FootAxes, heights: np.ndarray,
                  step_mm: float) -> np.ndarray:
    """The centre (len(heights), 3) of the tibia's and fibula's vertices within ``step_mm`` of each height, at that
    height; below or above the bones, their nearest section's."""
    shank = np.vstack([bones[b].vertices for b in canon.SHANK if b in bones])
    hs = axes.heights(shank)
    order = np.argsort(hs)
    shank, hs = shank[order], hs[order]
    out = np.empty((len(heights), 3))
    for k, h in enumerate(np.clip(heights, hs[0], hs[-1])):
        a, b = np.searchsorted(hs, [h - step_mm, h + step_mm])
        c = shank[a:max(b, a + 1)].mean(axis=0)
        out[k] = c + (heights[k] - float(axes.heights(c[None])[0])) * axes.up
    return out


def along(line: np.ndarray, step_mm: float) -> np.ndarray:
    """Points at most ``step_mm`` apart along the polyline ``line`` (k, 3), its corners included."""
    out = [line[:1]]
    for a, b in zip(line[:-1], line[1:]):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step_mm)))
        out.append(a + np.linspace(0.0, 1.0, k + 1)[1:, None] * (b - a))
    return np.vstack(out)
