"""A coarse anatomical frame computed from the bones themselves, whatever the scan's position and orientation.

``up`` points from the talus toward the tibia, ``long`` from the heel toward the toes (perpendicular
to ``up``), and ``medial`` = up × long for a right foot (patients are always stored as right feet).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from flatfoot.patient import bones as canon


@dataclass(frozen=True)
class FootAxes:
    origin: np.ndarray  #: calcaneus centroid (mm)
    up: np.ndarray
    long: np.ndarray
    medial: np.ndarray

    def heights(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of ``points`` above the origin along ``up`` (mm)."""
        return (np.asarray(points) - self.origin) @ self.up

    def lengths(self, points: np.ndarray) -> np.ndarray:
        """Signed distance of ``points`` in front of the origin along ``long`` (mm)."""
        return (np.asarray(points) - self.origin) @ self.long

    def local(self, points: np.ndarray) -> np.ndarray:
        """(long, medial, up) coordinates of ``points`` from the origin (mm), one row per point."""
        return (np.asarray(points, float) - self.origin) @ np.column_stack([self.long, self.medial, self.up])

    def to_world(self, local: np.ndarray) -> np.ndarray:
        """The inverse of :meth:`local`."""
        return self.origin + np.asarray(local, float) @ np.vstack([self.long, self.medial, self.up])


def _centroid(meshes: list[trimesh.Trimesh]) -> np.ndarray:
    return np.vstack([m.vertices for m in meshes]).mean(axis=0)


def foot_axes(bones: dict[str, trimesh.Trimesh]) -> FootAxes:
    """The frame of :class:`FootAxes` from the tibia, talus, calcaneus and the forefoot bones."""
    heel = _centroid([bones["calcaneus"]])
    fore = _centroid([bones[b] for b in canon.METATARSALS + canon.PROXIMAL_PHALANGES if b in bones])
    up = _centroid([bones["tibia"]]) - _centroid([bones["talus"]])
    up /= np.linalg.norm(up)
    long = fore - heel
    long -= (long @ up) * up
    long /= np.linalg.norm(long)
    return FootAxes(heel, up, long, np.cross(up, long))


def handedness(bones: dict[str, trimesh.Trimesh]) -> tuple[str, float, float]:
    """Which foot the bones are, from two independent signs in the coarse frame of :func:`foot_axes` (whose
    ``medial`` = up × long is medial for a right foot): the first metatarsal lies medial of the fifth, and the
    fibula lateral of the tibia. Returns ("right" | "left" | "unclear", MT1 − MT5 and fibula − tibia along that
    axis in the bones' length unit); "unclear" when the two signs disagree."""
    ax = foot_axes(bones)
    rays = float((_centroid([bones["metatarsal_1"]]) - _centroid([bones["metatarsal_5"]])) @ ax.medial)
    shank = float((_centroid([bones["fibula"]]) - _centroid([bones["tibia"]])) @ ax.medial)
    if rays > 0 and shank < 0:
        return "right", rays, shank
    if rays < 0 and shank > 0:
        return "left", rays, shank
    return "unclear", rays, shank


def foot_length_mm(bones: dict[str, trimesh.Trimesh], skin: trimesh.Trimesh | None = None) -> float:
    """Heel-to-toe length along ``long``: of the skin below the top of the talus, else of the foot bones."""
    axes = foot_axes(bones)
    if skin is not None:
        below = axes.heights(skin.vertices) <= axes.heights(bones["talus"].vertices).max()
        points = skin.vertices[below]
    else:
        points = np.vstack([bones[b].vertices for b in canon.FOOT_BONES if b in bones])
    s = axes.lengths(points)
    return float(s.max() - s.min())


def metatarsal_heads(axes: FootAxes, bones: dict[str, trimesh.Trimesh]) -> np.ndarray:
    """Centre of each metatarsal's most distal fifth along ``axes.long`` (mm): a point in its head, rows MT1–MT5."""
    heads = []
    for name in canon.METATARSALS:
        v = bones[name].vertices
        s = axes.lengths(v)
        heads.append(v[s >= s.max() - 0.2 * np.ptp(s)].mean(axis=0))
    return np.array(heads)


def _lowest(points: np.ndarray, up: np.ndarray) -> np.ndarray:
    return points[int(np.argmin(points @ up))]


def plantar_frame(bones: dict[str, trimesh.Trimesh], head_radius_mm: float = 15.0) -> FootAxes:
    """An anatomical frame from the bones' plantar landmarks, the same on any patient whatever its pose or scale.

    ``up`` is the normal of the plantar plane through the lowest points of the calcaneus and of the first
    and fifth metatarsal heads (lowest along the coarse :func:`foot_axes` up; a head is the part of its
    metatarsal within ``head_radius_mm`` of :func:`metatarsal_heads`); ``long`` runs from the heel point
    toward the second metatarsal head, in that plane; ``medial`` = up × long points toward the first ray
    (patients are stored as right feet). The origin is the heel point.
    """
    coarse = foot_axes(bones)
    heads = metatarsal_heads(coarse, bones)

    def head_low(k: int) -> np.ndarray:
        v = bones[canon.METATARSALS[k]].vertices
        return _lowest(v[np.linalg.norm(v - heads[k], axis=1) < head_radius_mm], coarse.up)

    heel = _lowest(bones["calcaneus"].vertices, coarse.up)
    mt1, mt5 = head_low(0), head_low(4)
    up = np.cross(mt1 - heel, mt5 - heel)
    up /= np.linalg.norm(up)
    if up @ coarse.up < 0:
        up = -up
    long = heads[1] - heel
    long -= (long @ up) * up
    long /= np.linalg.norm(long)
    return FootAxes(heel, up, long, np.cross(up, long))


def seen_from_above(v_mm: np.ndarray, side: str) -> tuple[np.ndarray, str]:
    """A plantar map's x and its label, the foot seen from above with the heel at the bottom (as a pressure
    platform shows it): medial on the left for a right foot, on the right for a left one (the pipeline builds a
    left foot as its mirror image, a right foot, so the same ``v_mm`` serves both). ``v_mm``: (n,) toward the
    medial side (mm)."""
    if side not in ("right", "left"):
        raise ValueError(f"side = {side!r}: 'right' or 'left'")
    v = np.asarray(v_mm, float)
    return (-v, "medial ← → lateral (mm)") if side == "right" else (v, "lateral ← → medial (mm)")
