"""libigl, wrapped in one place: exact point–triangle distances and ray casts over AABB trees of triangles.

Arrays cross this boundary as float64 vertices ``(n, 3)`` and int64 faces ``(m, 3)``, in mm.
"""

from __future__ import annotations

import igl
import numpy as np

#: Distance kinds of :func:`signed_distance`.
UNSIGNED = igl.SIGNED_DISTANCE_TYPE_UNSIGNED
PSEUDONORMAL = igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL


def signed_distance(points: np.ndarray, V: np.ndarray, F: np.ndarray, kind) -> np.ndarray:
    """Distance ``(k,)`` from each point ``(k, 3)`` to the triangles (V, F): libigl's exact point–triangle distance,
    signed by ``kind`` (:data:`PSEUDONORMAL`: by the angle-weighted pseudonormal of the closest feature;
    :data:`UNSIGNED`: not signed)."""
    return np.asarray(igl.signed_distance(points, V, F, kind)[0], dtype=float)


def signed_distance_and_closest(points: np.ndarray, V: np.ndarray, F: np.ndarray,
                                kind) -> tuple[np.ndarray, np.ndarray]:
    """:func:`signed_distance` ``(k,)`` and each point's closest point on the triangles ``(k, 3)``."""
    S, _, C = igl.signed_distance(points, V, F, kind)[:3]
    return np.asarray(S, dtype=float), np.asarray(C, dtype=float)


class RayTree:
    """libigl's AABB tree of one surface's triangles, for first hits of rays."""
    def __init__(self, V: np.ndarray, F: np.ndarray):
        self.V, self.F = V, F
        self.tree = igl.AABB()
        self.tree.init(V, F)

    def first_hit(self, origins: np.ndarray, directions: np.ndarray):
        """libigl's ``intersect_ray_first``: (face hit or −1, ray parameter, barycentric coordinates) per ray."""
        return self.tree.intersect_ray_first(self.V, self.F, origins, directions)
