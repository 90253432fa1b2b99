"""A coarse anatomical frame computed from the bones themselves, whatever the scan's position and orientation.

``up`` points from the talus toward the tibia, ``long`` from the heel toward the toes (perpendicular
to ``up``), and ``medial`` = up × long for a right foot (patients are always stored as right feet).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from . import bones as canon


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
