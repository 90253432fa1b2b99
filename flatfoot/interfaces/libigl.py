"""libigl, wrapped in one place: exact point–triangle distances and ray casts over AABB trees of triangles.

Arrays cross this boundary as float64 vertices ``(n, 3)`` and int64 faces ``(m, 3)``, in mm.
"""

from __future__ import annotations

import igl
import numpy as np

#: Distance kinds of :meth:`DistanceTree.query`.
UNSIGNED = igl.SIGNED_DISTANCE_TYPE_UNSIGNED
PSEUDONORMAL = igl.SIGNED_DISTANCE_TYPE_PSEUDONORMAL


class DistanceTree:
    """libigl's AABB tree of one surface's triangles, with the normals of its pseudonormal side test, built once for
    many queries. :meth:`query` gives what libigl's ``signed_distance`` gives, bit for bit (a test), which builds
    both on every call (1,883 calls on 252 surfaces in the default foot's chapter 1: 38.9 s, 17.5 s with a kept
    tree).

    The side follows libigl's ``pseudonormal_test``: the closest point's barycentric coordinates in its face (libigl's
    ``barycentric_coordinates``) with those ≤ 1e-12 counted as zero pick the face's normal, the normal of the edge
    (uniform weights) or of the vertex (angle weights) it lies on; the point is outside where (p − c)·n ≥ 0.
    Not pickled (a process that receives the surface builds its own: :attr:`ready` is then False)."""

    def __init__(self, V: np.ndarray, F: np.ndarray):
        self.V, self.F = np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64)
        self.tree = igl.AABB()
        self.tree.init(self.V, self.F)
        self.normals = None  #: (face, vertex, edge normals, edge map), built when a side is first asked

    @property
    def ready(self) -> bool:
        return self.tree is not None

    def __getstate__(self):
        return {}

    def __setstate__(self, state):
        self.tree = None

    def query(self, points: np.ndarray, kind) -> tuple[np.ndarray, np.ndarray]:
        """libigl's exact point–triangle distance ``(k,)`` of each point ``(k, 3)``, signed by ``kind``
        (:data:`PSEUDONORMAL`: by the angle-weighted pseudonormal of the closest feature, negative inside;
        :data:`UNSIGNED`: not signed), and its closest point ``(k, 3)``."""
        sq, face, C = self.tree.squared_distance(self.V, self.F, points)
        d = np.sqrt(sq)
        if kind == UNSIGNED:
            return d, C
        if kind != PSEUDONORMAL:
            raise ValueError(f"DistanceTree: no side rule {kind}")
        if self.normals is None:
            FN = igl.per_face_normals(self.V, self.F)
            VN = igl.per_vertex_normals(self.V, self.F, igl.PER_VERTEX_NORMALS_WEIGHTING_TYPE_ANGLE)
            EN, _, EMAP = igl.per_edge_normals(self.V, self.F, igl.PER_EDGE_NORMALS_WEIGHTING_TYPE_UNIFORM)
            self.normals = FN, VN, EN, EMAP.ravel()
        FN, VN, EN, EMAP = self.normals
        a, b, c = (self.V[self.F[face, k]] for k in range(3))
        v0, v1, v2 = b - a, c - a, C - a
        d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
        d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
        den = d00 * d11 - d01 * d01
        l1 = (d11 * d20 - d01 * d21) / den
        l2 = (d00 * d21 - d01 * d20) / den
        zero = np.c_[1.0 - l1 - l2, l1, l2] <= 1e-12
        kind_of = zero.sum(axis=1)  # 0: inside the face, 1: on an edge, 2: at a vertex
        n = FN[face]
        on_edge = kind_of == 1  # the edge opposite the zero coordinate's corner
        n[on_edge] = EN[EMAP[len(self.F) * np.argmax(zero[on_edge], axis=1) + face[on_edge]]]
        at_vertex = kind_of == 2  # the corner whose coordinate is not zero
        n[at_vertex] = VN[self.F[face[at_vertex], np.argmax(~zero[at_vertex], axis=1)]]
        side = np.where(np.einsum("ij,ij->i", points - C, n) >= 0, 1.0, -1.0)
        return side * d, C


class RayTree:
    """libigl's AABB tree of one surface's triangles, for first hits of rays."""
    def __init__(self, V: np.ndarray, F: np.ndarray):
        self.V, self.F = V, F
        self.tree = igl.AABB()
        self.tree.init(V, F)

    def first_hit(self, origins: np.ndarray, directions: np.ndarray):
        """libigl's ``intersect_ray_first``: (face hit or −1, ray parameter, barycentric coordinates) per ray."""
        return self.tree.intersect_ray_first(self.V, self.F, origins, directions)
