"""Frictionless penalty contact between two deformable bodies: the slave face's quadrature points against the
master face, with the pairing searched anew at every evaluation, so that the faces may slide by millimetres.

An :class:`Interface` pairs the triangles of one face (the *slave* face, e.g. a joint's cartilage) with the
triangles of the facing one (the *master* facets, the other bone's surface, oriented out of their body). The slave
face carries quadrature points q (each slave triangle split ``level`` times into four, a point at each small
triangle's centroid, weight its area A_q): x_q = Σ_a N_a(q) x_a. At the deformed positions x = X + u each point is
projected on its closest master facet: the closest point x_p = Σ_j w_j x_j (barycentric weights w, clamped onto the
triangle), the facet's unit normal n and the signed gap g_q = n·(x_q − x_p), negative where the slave face has
passed through. The closest point is stationary in w, so the gap's gradient below is exact wherever the point
projects inside its facet. (Normals interpolated from the facets' corners, continuous over edges, were tried: on
a dimpled face they differ from the facet's by a few hundredths of a radian, the gradient then misses the sliding
of x_p by as much, and the line search rejects Newton's steps near equilibrium — seen on the sphere on a block.
Lumping the penalty on the slave nodes, node-to-surface, puts slave nodes exactly on master edges where the grids
align and Newton stalls there; the quadrature points seldom are.) With the pressure penalty k_p (Pa/m) the
energy and its derivatives are

    Π_c = ½ Σ_q k_p A_q ⟨−g_q⟩²,    f_int = −Σ_q k_p A_q ⟨−g_q⟩ b_q,    K_c = Σ_q k_p A_q [g_q < 0] b_q b_qᵀ,

with b_q the gap's gradient: N_a(q) n on the slave triangle's DOFs, −w_j n on the master facet's. Integrating
the penalty over the slave face (rather than lumping it on the slave nodes, node-to-surface) is what lets a
uniform pressure cross non-matching meshes nearly uniformly (the contact patch test: stacked blocks, 5 × 5 cells
on 7 × 7, node-to-surface 27 % off the uniform pressure at its worst node). K_c leaves out the terms of the
normal's and the projection's change, which scale with the penetration itself (small for a stiff penalty): the
tangent of the small-sliding formulation, exact for flat faces that do not change their pairing.

:class:`ContactBody` adds interfaces to a body (the linear one of eq. 1, :class:`LinearBody`, or the hyperelastic
:class:`flatfoot.fe.large_strain.Body`): it has the same ``energy`` / ``evaluate`` protocol, so the static Newton
solve of :mod:`flatfoot.fe.newton` (line search, load steps, the ground) takes it as it is. SI units.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

#: facets tried per quadrature point (the nearest by centroid); the closest of them is taken
CANDIDATES = 8


def _subdivision(level: int) -> tuple[np.ndarray, np.ndarray]:
    """Barycentric centroids (k, 3) of a triangle split ``level`` times into four, and their area shares (k,)."""
    tri = [np.eye(3)]
    for _ in range(level):
        out = []
        for t in tri:
            m = 0.5 * (t[[0, 1, 2]] + t[[1, 2, 0]])  # midpoints of edges 01, 12, 20
            out += [np.array([t[0], m[0], m[2]]), np.array([m[0], t[1], m[1]]), np.array([m[2], m[1], t[2]]), m]
        tri = out
    return np.array([t.mean(axis=0) for t in tri]), np.full(len(tri), 1.0 / len(tri))


@dataclass
class Interface:
    """One contact pair of faces."""
    name: str
    slave_facets: np.ndarray  #: (ms, 3) the slave face's triangles' node ids
    facets: np.ndarray  #: (m, 3) master triangles' node ids, ordered so that their normals leave the master body
    k_p_Pa_per_m: float  #: the pressure penalty: contact pressure per penetration
    level: int = 1  #: the slave triangles' quadrature: 4**level points each
    #: a point farther than this from the master face (before or after sliding) is not paired (m)
    search_m: float = 5e-3
    #: a paired point closer than this (m) counts in the tangent though it carries no force yet, so that faces that
    #: start closed (an unzipped joint, stacked blocks) have a contact stiffness at their first step
    touching_m: float = 1e-9
    N: np.ndarray = field(init=False, repr=False)  #: (k, 3) the points' shape-function values in their triangle

    def __post_init__(self):
        self.slave_facets = np.asarray(self.slave_facets, np.int64).reshape(-1, 3)
        self.facets = np.asarray(self.facets, np.int64).reshape(-1, 3)
        if self.k_p_Pa_per_m <= 0:
            raise ValueError(f"interface '{self.name}': the penalty must be positive")
        if np.isin(self.slave_facets, self.facets).any():
            raise ValueError(f"interface '{self.name}': a node is on both the slave and the master face")
        self.N, self._share = _subdivision(self.level)

    @property
    def slave(self) -> np.ndarray:
        """The slave face's nodes."""
        return np.unique(self.slave_facets)

    def points(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The quadrature points' positions (ms·k, 3) at ``x`` and their areas (ms·k,) there (m, m²)."""
        T = x[self.slave_facets]  # (ms, 3, 3)
        area = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
        xq = np.einsum("ka,sai->ski", self.N, T).reshape(-1, 3)
        return xq, (area[:, None] * self._share).ravel()


@dataclass
class Pairing:
    """Each quadrature point's closest master facet at the positions it was searched at."""
    facet: np.ndarray  #: (s,) facet index
    w: np.ndarray  #: (s, 3) barycentric weights of the closest point
    normal: np.ndarray  #: (s, 3) the facet's unit normal (out of the master body)
    gap_m: np.ndarray  #: (s,) signed gap; < 0: penetration
    paired: np.ndarray  #: (s,) within ``search_m`` of the master face


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Barycentric weights (…, 3) of the point of each triangle (a, b, c) closest to ``p`` (all (…, 3)): the
    projection on the plane where it falls inside, else the closest point of the nearest edge (Ericson, *Real-Time
    Collision Detection*, 2005, §5.1.5, written over arrays)."""
    ab, ac, ap = b - a, c - a, p - a
    d00, d01, d11 = (np.einsum("...i,...i", u, v) for u, v in ((ab, ab), (ab, ac), (ac, ac)))
    d20, d21 = np.einsum("...i,...i", ap, ab), np.einsum("...i,...i", ap, ac)
    den = d00 * d11 - d01 ** 2
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    inside = (v >= 0) & (w >= 0) & (v + w <= 1)
    out = np.stack([1 - v - w, v, w], axis=-1)
    # outside: the closest point of each edge (clamped segment parameter), the nearest of the three
    dist = np.full(p.shape[:-1], np.inf)
    P = (a, b, c)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        e = P[j] - P[i]
        t = np.clip(np.einsum("...i,...i", p - P[i], e) / np.einsum("...i,...i", e, e), 0.0, 1.0)
        d = np.linalg.norm(P[i] + t[..., None] * e - p, axis=-1)
        take = ~inside & (d < dist)
        dist = np.where(take, d, dist)
        cand = np.zeros(out.shape)
        cand[..., i], cand[..., j] = 1 - t, t
        out = np.where(take[..., None], cand, out)
    return out


def search(x: np.ndarray, itf: Interface) -> Pairing:
    """The closest master facet of every quadrature point of the slave face at positions ``x`` (n, 3) (m)."""
    tri = x[itf.facets]  # (m, 3, 3)
    xs, _ = itf.points(x)
    k = min(CANDIDATES, len(tri))
    _, cand = cKDTree(tri.mean(axis=1)).query(xs, k=k)
    cand = cand.reshape(len(xs), k)
    T = tri[cand]  # (s, k, 3, 3)
    P = np.repeat(xs[:, None, :], k, axis=1)
    w = closest_on_triangles(P, T[..., 0, :], T[..., 1, :], T[..., 2, :])
    xp = np.einsum("skj,skji->ski", w, T)
    d = np.linalg.norm(P - xp, axis=-1)
    pick = np.argmin(d, axis=1)
    rows = np.arange(len(xs))
    facet, w, Tp = cand[rows, pick], w[rows, pick], T[rows, pick]
    n = np.cross(Tp[:, 1] - Tp[:, 0], Tp[:, 2] - Tp[:, 0])
    n /= np.linalg.norm(n, axis=1)[:, None]
    g = np.einsum("si,si->s", n, xs - xp[rows, pick])
    return Pairing(facet, w, n, g, d[rows, pick] <= itf.search_m)


def gap_operator(itf: Interface, pr: Pairing, n_nodes: int, rows: np.ndarray | None = None) -> sp.csr_matrix:
    """B (len(rows) × 3 n): B u is the change of the gap of the quadrature points ``rows`` (default: all) for a
    small displacement u at the pairing ``pr``: n·(Σ_a N_a u_a − Σ_j w_j u_j)."""
    rows = np.arange(len(pr.facet)) if rows is None else np.asarray(rows, np.int64)
    k = len(itf.N)
    n = pr.normal[rows]
    nodes = np.c_[itf.slave_facets[rows // k], itf.facets[pr.facet[rows]]]  # (r, 6)
    coef = np.c_[itf.N[rows % k], -pr.w[rows]]  # (r, 6)
    r = np.repeat(np.arange(len(rows)), 18)
    c = (3 * nodes[:, :, None] + np.arange(3)).reshape(-1)
    v = (coef[:, :, None] * n[:, None, :]).reshape(-1)
    return sp.csr_matrix((v, (r, c)), shape=(len(rows), 3 * n_nodes))


@dataclass
class LinearBody:
    """The small-strain body of eq. 1: Π = ½ uᵀ K u."""
    nodes: np.ndarray  #: (n, 3) reference positions (m)
    K: sp.csr_matrix

    @property
    def n_dof(self) -> int:
        return 3 * len(self.nodes)

    def energy(self, u: np.ndarray) -> float:
        return 0.5 * float(u @ (self.K @ u))

    def evaluate(self, u: np.ndarray, tangent: bool = True):
        return self.K @ u, (self.K if tangent else None)


@dataclass
class ContactBody:
    """A body and its deformable contact interfaces, with the body's ``energy`` / ``evaluate`` protocol."""
    body: object  #: :class:`LinearBody` or :class:`flatfoot.fe.large_strain.Body`
    interfaces: list[Interface]
    last: dict = field(default_factory=dict, repr=False)  #: the last evaluation's pairings, by interface name
    _k: dict = field(default_factory=dict, repr=False)

    @property
    def nodes(self) -> np.ndarray:
        return self.body.nodes

    @property
    def n_dof(self) -> int:
        return self.body.n_dof

    def pairings(self, u: np.ndarray) -> dict[str, Pairing]:
        x = self.nodes + u.reshape(-1, 3)
        return {itf.name: search(x, itf) for itf in self.interfaces}

    def _penalty(self, itf: Interface, pr: Pairing, u: np.ndarray) -> np.ndarray:
        """k_p A_q per quadrature point (N/m), with the areas of the reference configuration (so that the force is
        the energy's gradient)."""
        if itf.name not in self._k:
            self._k[itf.name] = itf.k_p_Pa_per_m * itf.points(self.nodes)[1]
        return self._k[itf.name]

    def energy(self, u: np.ndarray) -> float:
        e = self.body.energy(u)
        for itf, pr in zip(self.interfaces, self.pairings(u).values()):
            pen = np.where(pr.paired, np.maximum(-pr.gap_m, 0.0), 0.0)
            e += 0.5 * float(self._penalty(itf, pr, u) @ pen ** 2)
        return e

    def evaluate(self, u: np.ndarray, tangent: bool = True):
        f, K = self.body.evaluate(u, tangent=tangent)
        f = np.array(f, float)
        prs = self.pairings(u)
        self.last = prs
        blocks = []
        for itf, pr in zip(self.interfaces, prs.values()):
            act = np.flatnonzero(pr.paired & (pr.gap_m < itf.touching_m))
            if not len(act):
                continue
            B = gap_operator(itf, pr, len(self.nodes), act)
            k = self._penalty(itf, pr, u)[act]
            f -= B.T @ (k * np.maximum(-pr.gap_m[act], 0.0))  # each point's normal force (N)
            if tangent:
                blocks.append(B.T @ sp.diags(k) @ B)
        if tangent and blocks:
            K = (K + sum(blocks)).tocsr()
        return f, K

    def forces(self, u: np.ndarray) -> dict[str, np.ndarray]:
        """Each interface's normal contact force on its slave nodes (n_slave,) (N, ≥ 0; in the order of
        :attr:`Interface.slave`) at ``u``: the points' forces shared by their shape functions."""
        out = {}
        for itf, pr in zip(self.interfaces, self.pairings(u).values()):
            fq = self._penalty(itf, pr, u) * np.where(pr.paired, np.maximum(-pr.gap_m, 0.0), 0.0)
            k = len(itf.N)
            per_node = np.zeros(len(self.nodes))
            np.add.at(per_node, itf.slave_facets[np.arange(len(fq)) // k].ravel(),
                      (itf.N[np.arange(len(fq)) % k] * fq[:, None]).ravel())
            out[itf.name] = per_node[itf.slave]
        return out
