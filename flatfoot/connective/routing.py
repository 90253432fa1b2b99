"""Tendon paths through the soft tissue: shortest paths on a voxel grid of the free space (paper §II.B, Fig. 2).

The free space for a tendon of radius r is every grid point inside the skin by more than r + ``skin_margin_mm``
and outside every bone and earlier structure by more than r + ``margin_mm`` (inside/outside from the nearest
surface sample's face normal). A path runs from the insertion through each landmark (snapped to the nearest free
point) to the top of the free space under the shank cut, by Dijkstra's algorithm on the 26-neighbour graph, is
smoothed, and is continued straight along the cut normal to ``end_gap_mm`` below the cut plane.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np
import scipy.sparse as sp
import trimesh
from scipy import ndimage
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import cKDTree

from flatfoot.geometry import levelset, proximity
from flatfoot.geometry.intersect import box_meets
from flatfoot.surfaces import shank


class RouteError(ValueError):
    """No path through the free soft tissue."""


@dataclass(frozen=True)
class RouteParams:
    voxel_mm: float = 1.25  #: grid spacing
    margin_mm: float = 0.6  #: free tissue between a tendon and bones / other structures
    skin_margin_mm: float = 1.0  #: free tissue between a tendon and the skin
    box_margin_mm: float = 20.0  #: the grid reaches this far beyond the insertion and landmarks
    ring_spacing_mm: float = 4.0  #: distance between the rings of the tendon's tube where its route bends
    max_ring_spacing_mm: float = 4.0  #: where it runs straight, rings may lie this far apart
    chord_tolerance_mm: float = 0.2  #: a straight piece between two rings stays this close to the route
    ring_vertices: int = 6
    end_gap_mm: float = 1.0  #: the tube ends this far below the shank cut plane
    smoothing_passes: int = 8


class _MeshSamples(NamedTuple):
    """A surface's routing samples (:func:`_mesh_samples`), with what finds those in a box quickly."""
    x: np.ndarray  #: samples every ``step`` on the surface, shared edge points once
    normals: np.ndarray  #: their normals (an edge's pseudonormal where faces share the point)
    by_face: np.ndarray  #: the samples' order by face
    first: np.ndarray  #: each face's first position in that order (and the total at the end)
    f_lo: np.ndarray  #: each face's bounding box, low corner
    f_hi: np.ndarray  #: and high corner
    face: np.ndarray  #: the face each sample is kept with


def _mesh_samples(mesh, step, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> _MeshSamples:
    """Samples every ``step`` on the mesh with their normals; then, to find the samples in a box quickly, the
    samples' order by face (with each face's first position in it) and each face's bounding box. Kept in trimesh's
    cache of the mesh (valid while its geometry is), so that every route of one build samples each surface once;
    not in ``mesh.metadata``, which trimesh deep-copies into every concatenation.

    With a box [lo, hi]: the first time a step is asked of a mesh, only the faces whose bounding boxes come within
    1e-6 mm of the box are sampled, and that is not kept; the whole surface is sampled and kept from the second time
    on. A step used once is common (a band's grid follows its length: the phantom's 30 steps made 485 surfaces
    sampled whole for one box each, 21 s of its 97 s). The samples in the box are the same either way, in the same
    order, with the same faces and normals: a point within the box lies on faces that all come within 1e-6 mm of it
    (a face holds its lattice points up to rounding), so every sample that shares the point is there to be merged
    with it, in the same order (a face's lattice does not depend on the other faces)."""
    key = ("flatfoot_route_samples", round(float(step), 9))
    got = mesh._cache[key]
    if got is not None:
        return got
    tri = mesh.triangles
    f_lo, f_hi = tri.min(axis=1), tri.max(axis=1)
    asked = ("flatfoot_route_samples_asked", key[1])
    if lo is not None and mesh._cache[asked] is None:
        mesh._cache[asked] = True
        faces = np.flatnonzero(np.all((f_hi >= lo - 1e-6) & (f_lo <= hi + 1e-6), axis=1))
        return _samples_of(mesh, levelset.lattice_samples(mesh, step, faces=faces), f_lo, f_hi)
    got = _samples_of(mesh, levelset.lattice_samples(mesh, step, cache=True), f_lo, f_hi)
    mesh._cache[key] = got
    return got


def _samples_of(mesh, lattice: tuple[np.ndarray, np.ndarray], f_lo: np.ndarray, f_hi: np.ndarray) -> _MeshSamples:
    """:class:`_MeshSamples` of lattice samples (points, their faces) of ``mesh``."""
    x, f, normals = _merge_shared_samples(*lattice, mesh.face_normals)
    by_face = np.argsort(f, kind="stable")
    first = np.searchsorted(f[by_face], np.arange(len(mesh.faces) + 1))
    return _MeshSamples(x, normals, by_face, first, f_lo, f_hi, f)


def _merge_shared_samples(x: np.ndarray, f: np.ndarray, face_normals: np.ndarray):
    """One sample for each point that several faces' lattices share (their common edges and vertices), with the
    normalised sum of those faces' normals: the edge's pseudonormal, which tells the side of a point nearest that
    edge correctly. Each face samples its own edges, so a shared point had come once per face, a few 1e-14 mm
    apart, and which of them was nearest to a grid point — and so whose normal gave the side — was decided by
    rounding: near a crease, a change of 1e-11 mm in the surfaces turned 463 grid points of a tendon's free space
    (of 1.4 million) from outside a bone to inside. Returns the samples (the first of each shared point, in order),
    the face each is kept with, and the normals."""
    n = face_normals[f]
    pairs = cKDTree(x).query_pairs(1e-9, output_type="ndarray")
    if not len(pairs):
        return x, f, n
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(x), len(x)))
    _, label = connected_components(graph, directed=False)
    total = np.zeros((label.max() + 1, 3))
    np.add.at(total, label, n)
    keep = np.zeros(len(x), dtype=bool)
    keep[np.unique(label, return_index=True)[1]] = True  # the first sample of each point
    merged = total[label[keep]]
    length = np.linalg.norm(merged, axis=1, keepdims=True)
    merged = np.where(length > 1e-12, merged / np.maximum(length, 1e-12), n[keep])  # opposite faces: keep one's
    return x[keep], f[keep], merged


def _in_box(samples, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Indices, in order, of the samples (from :func:`_mesh_samples`) inside the box [lo, hi]. A sample lies in its
    face's bounding box, so only the samples of faces whose bounding box meets the box are tested."""
    x, by_face, first, f_lo, f_hi = samples.x, samples.by_face, samples.first, samples.f_lo, samples.f_hi
    faces = np.flatnonzero(np.all((f_hi >= lo) & (f_lo <= hi), axis=1))
    counts = first[faces + 1] - first[faces]
    if not counts.sum():
        return np.zeros(0, dtype=np.int64)
    offsets = np.repeat(first[faces] - np.r_[0, np.cumsum(counts)[:-1]], counts)
    idx = by_face[offsets + np.arange(counts.sum())]
    return np.sort(idx[np.all((x[idx] >= lo) & (x[idx] <= hi), axis=1)])


def _samples(meshes, lo, hi, step, shared=None):
    """Fine samples (with their face normals) of the surfaces near the box, and every vertex (with its vertex
    normal) of those surfaces: the fine ones give distances near a surface, the coarse ones the side far away
    (also when no surface comes near the box: a box deep inside the skin is inside it).

    ``shared`` (optional, one entry per surface): the vertex ranges of a structure copied from its bones (its end
    faces are those bones' faces, facing the other way). Their samples and vertices are left out: where a structure
    meets its bone, the bone's side holds (a point there is inside the bone, not outside the structure). With them
    in, the bone's and the structure's samples at the same point tied, and rounding chose which normal gave the side
    of the points inside the bone near a patch (597 grid points of one tendon on the default foot were called free
    there by one run and not by another)."""
    pts, nrm, vx, vn = [], [], [], []
    for k, m in enumerate(meshes):
        v, n = np.asarray(m.vertices), np.asarray(m.vertex_normals)
        on_bone = np.zeros(len(v), dtype=bool)
        for a, b in (shared[k] if shared is not None else ()):
            on_bone[a:b] = True
        vx.append(v[~on_bone])
        vn.append(n[~on_bone])
        if not box_meets(m, lo, hi):  # far surfaces give their vertices only: no need to sample them at this step
            continue
        box = (lo - 2 * step, hi + 2 * step)  # one box for both: the samples are exact only inside the one asked for
        samples = _mesh_samples(m, step, *box)
        keep = _in_box(samples, *box)
        if on_bone.any():
            keep = keep[~on_bone[m.faces[samples.face[keep]]].all(axis=1)]
        pts.append(samples.x[keep])
        nrm.append(samples.normals[keep])
    if not vx:
        return None
    fine = np.vstack(pts) if pts else np.zeros((0, 3))
    return (levelset.tree(fine) if len(fine) else None), (np.vstack(nrm) if pts else np.zeros((0, 3))), \
        levelset.tree(np.vstack(vx)), np.vstack(vn)


def _near_query(tree, P, cap, dims, mask=None):
    """``tree.query(P, distance_upper_bound=cap)`` for grid points P (C order, shape ``dims``), exactly, with the
    far ones screened out first: every second point along each axis is queried with the bound cap + h√3 (h: the
    spacing), and a point whose screening point (the one at its even-rounded index, at most h√3 away) found
    nothing within that bound has nothing within cap (triangle inequality), so it is not queried again.
    ``mask`` (optional, bool per point): only those points are queried; the others are returned as found nothing."""
    n = len(P)
    d, i = np.full(n, np.inf), np.full(n, len(tree.data), dtype=np.int64)
    idx = np.arange(n).reshape(dims)
    if min(dims) < 3:
        if mask is None:
            return tree.query(P, distance_upper_bound=cap, workers=-1)
        d[mask], i[mask] = tree.query(P[mask], distance_upper_bound=cap, workers=-1)
        return d, i
    h = float(np.linalg.norm(P[idx[1, 0, 0]] - P[idx[0, 0, 0]]))
    screen = idx[::2, ::2, ::2]
    ijk = np.indices(dims).reshape(3, -1)
    if mask is None:
        ds, _ = tree.query(P[screen.ravel()], distance_upper_bound=cap + h * np.sqrt(3.0), workers=-1)
        hit = np.isfinite(ds).reshape(screen.shape)
    else:  # only the screening points of some masked point
        wanted = np.zeros(screen.shape, dtype=bool)
        m = np.flatnonzero(mask)
        wanted[ijk[0, m] // 2, ijk[1, m] // 2, ijk[2, m] // 2] = True
        hit = np.zeros(screen.shape, dtype=bool)
        ds, _ = tree.query(P[screen[wanted]], distance_upper_bound=cap + h * np.sqrt(3.0), workers=-1)
        hit[wanted] = np.isfinite(ds)
    maybe = hit[ijk[0] // 2, ijk[1] // 2, ijk[2] // 2]
    maybe = np.flatnonzero(maybe if mask is None else maybe & mask)
    if len(maybe):
        d[maybe], i[maybe] = tree.query(P[maybe], distance_upper_bound=cap, workers=-1)
    return d, i


def _signed(samples, P, cap, dims=None, mask=None):
    """Distance to the nearest surface (≥ cap where it is farther) and whether P lies outside it (``dims``: P is
    a grid of that shape, which lets far points be screened out cheaply, with the same result). ``mask``
    (optional, bool per point; with ``dims``): the points wanted; each gets exactly the values it gets without a
    mask, and the rest distance ``cap`` and outside True, whatever they are."""
    if samples is None:
        return np.full(len(P), np.inf), np.ones(len(P), dtype=bool)
    fine, fine_n, coarse, coarse_n = samples
    screened = dims is not None and min(dims) >= 3
    sub = _screen_index(dims) if screened else None
    if mask is not None and screened:  # with their screening points, whose sides far points may take
        mask = mask.copy()
        mask[sub[mask]] = True
    elif mask is not None:
        mask = None if dims is None else mask
    if fine is None:
        d, i = np.full(len(P), np.inf), np.zeros(len(P), dtype=int)
    elif dims is not None:
        d, i = _near_query(fine, P, cap, dims, mask)
    else:
        d, i = fine.query(P, distance_upper_bound=cap, workers=-1)
    near = np.isfinite(d)
    outside = np.ones(len(P), dtype=bool)
    ii = i[near]
    if near.any():
        outside[near] = np.einsum("ij,ij->i", P[near] - fine.data[ii], fine_n[ii]) > 0
    far = ~near if mask is None else ~near & mask
    if screened and cap > (np.sqrt(3.0) + 1.0) * _spacing(P, dims):
        # A far point and its screening point (at its even-rounded index, at most h√3 away) lie on one side: no
        # surface sample comes within cap of the far one, so (samples every h/2) no surface crosses the segment
        # between them. So the side is looked up for the far screening points only; the other far points take theirs.
        lead = far & far[sub]
        own = lead & (sub == np.arange(len(P)))
        outside[own] = _coarse_side(coarse, coarse_n, P[own])
        outside[lead & ~own] = outside[sub[lead & ~own]]
        far = far & ~lead
    outside[far] = _coarse_side(coarse, coarse_n, P[far])
    return np.where(near, d, cap), outside


def _coarse_side(coarse, coarse_n, X: np.ndarray) -> np.ndarray:
    """Outside (True) by the normal of the nearest surface vertex: the side of points far from every surface."""
    _, j = coarse.query(X, workers=-1)
    return np.einsum("ij,ij->i", X - coarse.data[j], coarse_n[j]) > 0


def _spacing(P: np.ndarray, dims) -> float:
    """Grid spacing of the grid points P (C order, shape ``dims``)."""
    return float(np.linalg.norm(P[dims[1] * dims[2]] - P[0]))


def _screen_index(dims) -> np.ndarray:
    """For every point of a C-order grid of shape ``dims``, the flat index of its screening point (even-rounded)."""
    ijk = np.indices(dims).reshape(3, -1)
    return np.ravel_multi_index((ijk[0] // 2 * 2, ijk[1] // 2 * 2, ijk[2] // 2 * 2), dims)


def _graph(free: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray]:
    """26-neighbour graph of the free voxels and the voxel id of each node. Edge weight: the step's length in
    micro-voxels, rounded to a whole number (1,000,000, 1,414,214 or 1,732,051), so that path lengths are sums of
    whole numbers, exact in floating point. With lengths in mm, paths of the same length (there are many on a grid)
    differed by rounding, and which of them Dijkstra's algorithm returned changed with the last bit of the voxel
    size: a change of 1e-11 mm in chapter 1's surfaces moved the default foot's tendons by up to 11 mm. The grid is
    regular, so the shortest paths in voxels are the shortest in mm."""
    ids = np.flatnonzero(free.ravel())
    node = -np.ones(free.size, dtype=np.int64)
    node[ids] = np.arange(len(ids))
    shape = np.array(free.shape)
    ijk = np.column_stack(np.unravel_index(ids, free.shape))
    rows, cols, w = [], [], []
    for off in np.array(np.meshgrid([-1, 0, 1], [-1, 0, 1], [-1, 0, 1], indexing="ij")).reshape(3, -1).T:
        if tuple(off) <= (0, 0, 0):  # each undirected edge once
            continue
        nb = ijk + off
        ok = np.all((nb >= 0) & (nb < shape), axis=1)
        tgt = node[np.ravel_multi_index(nb[ok].T, free.shape)]
        good = tgt >= 0
        rows.append(np.arange(len(ids))[ok][good])
        cols.append(tgt[good])
        w.append(np.full(good.sum(), np.rint(1e6 * np.linalg.norm(off))))
    r, c, ww = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    g = sp.coo_matrix((ww, (r, c)), shape=(len(ids), len(ids))).tocsr()
    return g, ids


def _without_loops(path: np.ndarray, tol: float) -> np.ndarray:
    """The path with every detour cut out: from each point jump to the last later point within ``tol`` of it
    (a leg that runs to a landmark and back the same way leaves a spike otherwise)."""
    keep, i = [0], 0
    while i < len(path) - 1:
        near = np.flatnonzero(np.linalg.norm(path[i + 1:] - path[i], axis=1) <= tol)
        i = i + 1 + (int(near[-1]) if len(near) else 0)
        keep.append(i)
    return path[keep]


def _smooth(path: np.ndarray, passes: int) -> np.ndarray:
    p = path.copy()
    for _ in range(passes):
        p[1:-1] = 0.25 * p[:-2] + 0.5 * p[1:-1] + 0.25 * p[2:]
    return p


def _resample(path: np.ndarray, step: float) -> np.ndarray:
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    n = max(int(np.ceil(s[-1] / step)), 1)
    t = np.linspace(0.0, s[-1], n + 1)
    return np.column_stack([np.interp(t, s, path[:, k]) for k in range(3)])


def _rings(path: np.ndarray, params: RouteParams, scale: float) -> np.ndarray:
    """Ring centres along ``path``: every ``ring_spacing_mm`` where it bends, up to ``max_ring_spacing_mm`` apart
    where the chord between two rings stays within ``chord_tolerance_mm`` of the route (fewer surface nodes)."""
    fine = _resample(path, params.ring_spacing_mm * scale)
    longest, tol = params.max_ring_spacing_mm * scale, params.chord_tolerance_mm * scale
    if longest <= params.ring_spacing_mm * scale or len(fine) < 3:
        return fine
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    t = np.linspace(0.0, s[-1], len(fine))  # arc length of each ring of ``fine``
    keep, i = [0], 0
    while i < len(fine) - 1:
        j = i + 1
        while j + 1 < len(fine):
            a, b = fine[i], fine[j + 1]
            if np.linalg.norm(b - a) > longest * (1 + 1e-9):  # a straight run's chords are whole multiples of
                break  # the ring spacing, and rounding alone must not decide whether one of them is too long
            inner = path[(s > t[i]) & (s < t[j + 1])]  # the route between the two candidate rings
            u = (b - a) / np.linalg.norm(b - a)
            off = inner - a
            if len(inner) and np.linalg.norm(off - (off @ u)[:, None] * u, axis=1).max() > tol:
                break
            j += 1
        keep.append(j)
        i = j
    return fine[keep]


def _free_grid(anchors: np.ndarray, radius: float, obstacles, skin, params: RouteParams, scale: float,
               R: np.ndarray, allowed=None):
    """Grid points (world coordinates, axes ``R``) of a box around ``anchors`` and which of them are free for a
    tube of ``radius``: outside every obstacle by radius + margin, inside the skin by radius + skin margin, and
    (optionally) where ``allowed(P)`` holds."""
    h = params.voxel_mm * scale
    keep_out = radius + params.margin_mm * scale
    keep_in = radius + params.skin_margin_mm * scale
    pts = anchors @ R.T  # grid coordinates
    lo_g = pts.min(0) - params.box_margin_mm * scale
    hi_g = pts.max(0) + params.box_margin_mm * scale
    dims = np.ceil((hi_g - lo_g) / h).astype(int) + 1
    P = levelset.grid_points(lo_g, h, dims).reshape(-1, 3) @ R
    lo, hi = P.min(0), P.max(0)
    # the next attempt of a structure often asks for the same grid again (dense rings, a wider margin: the skin's
    # side is the same), so the distance grids are kept with the obstacles while no surface is added
    cache = obstacles.grid_cache
    grid = hashlib.sha1(np.ascontiguousarray(P).tobytes()).hexdigest()

    def signed(key, surfaces, cap, mask=None, shared=None):
        key = (key, grid, float(cap))
        if key not in cache:
            while len(cache) >= 8:
                cache.pop(next(iter(cache)))
            cache[key] = _signed(_samples(surfaces, lo, hi, h / 2, shared), P, cap, tuple(dims), mask)
        return cache[key]

    d_skin, out_skin = signed(("skin", id(skin)), [skin], keep_in + 2 * h)
    in_skin = ~out_skin & (d_skin >= keep_in)
    # the obstacles are measured only where the skin leaves room (on the default foot's tendon grids, about half of
    # the points): the free points are the same, and the distances kept are those of that skin and margin
    d_obs, out_obs = signed(("obstacles", obstacles.version, id(skin), float(keep_in)), list(obstacles.meshes.values()),
                            keep_out + 2 * h, in_skin, [obstacles.shared.get(n, ()) for n in obstacles.meshes])
    free = out_obs & (d_obs >= keep_out) & in_skin
    if allowed is not None:
        free &= allowed(P)
    return P, free.reshape(dims), h, keep_out


def _component_graph(P: np.ndarray, free: np.ndarray, h: float, start: np.ndarray, keep_out: float, what: str):
    """The connected free region around ``start``: its graph, its grid point ids and a KD-tree of its points."""
    labels, _ = ndimage.label(free, structure=np.ones((3, 3, 3)))
    flat = labels.ravel()
    fp = np.flatnonzero(flat)
    if not len(fp):
        raise RouteError(f"no soft tissue {keep_out:.1f} mm clear of bones and structures around {what}")
    _, i0 = cKDTree(P[fp]).query(start)
    if np.linalg.norm(P[fp[i0]] - start) > 4 * h + keep_out:
        raise RouteError(f"{what} lies {np.linalg.norm(P[fp[i0]] - start):.1f} mm from any free soft tissue")
    region = flat == flat[fp[i0]]
    g, ids = _graph(region.reshape(free.shape))
    return g, ids, cKDTree(P[ids])


def _leg(g, src: int, dst_choices: np.ndarray, P_ids: np.ndarray, to: str, radius: float) -> np.ndarray:
    """Shortest path on ``g`` from node ``src`` to the nearest of ``dst_choices`` (points, in order)."""
    dist, pred = dijkstra(g, directed=False, indices=src, return_predecessors=True)
    dst = int(dst_choices[np.argmin(dist[dst_choices])])
    if not np.isfinite(dist[dst]):
        raise RouteError(f"no free path of radius {radius:.1f} mm to {to}")
    leg = [dst]
    while leg[-1] != src:
        leg.append(int(pred[leg[-1]]))
    return P_ids[np.array(leg[::-1])]


def route_between(start: np.ndarray, end: np.ndarray, radius: float, obstacles, skin, params: RouteParams,
                  scale: float = 1.0, basis: np.ndarray | None = None) -> np.ndarray:
    """Centre line from ``start`` to ``end`` (both included) through the free soft tissue, points as in
    :func:`_rings` (at least three points): a ligament or fascia band run as a tube."""
    R = np.eye(3) if basis is None else np.asarray(basis, float)
    # a long band gets a coarser grid (about 60 voxels from end to end), never coarser than a tendon's
    h = np.clip(np.linalg.norm(end - start) / 60, params.voxel_mm * scale, RouteParams.voxel_mm * scale)
    params = replace(params, voxel_mm=h / scale)
    P, free, h, keep_out = _free_grid(np.vstack([start, end]), radius, obstacles, skin, params, scale, R)
    g, ids, tree = _component_graph(P, free, h, start, keep_out, "the first attachment")
    i_end = int(tree.query(end)[1])
    if np.linalg.norm(P[ids[i_end]] - end) > 4 * h + keep_out:
        raise RouteError("the second attachment is not reachable through free soft tissue")
    leg = _leg(g, int(tree.query(start)[1]), np.array([i_end]), P[ids], "the second attachment", radius)
    path = _without_loops(np.vstack([start, leg, end]), 1.01 * np.sqrt(3) * h)
    path = _smooth(path, params.smoothing_passes)
    length = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())
    if length < 2 * params.ring_spacing_mm * scale:
        return _resample(path, length / 2)
    return _rings(path, params, scale)


def _tails_clear(ends: np.ndarray, cut_point: np.ndarray, cut_normal: np.ndarray, end_depth: float, skin,
                 clearance: float, samples: int = 4) -> np.ndarray:
    """Which of the route's possible last grid points ``ends`` (k, 3) have a straight tail up the cut normal to
    ``end_depth`` below the cut that keeps ``clearance`` from the skin's sides everywhere (the free grid stops
    ``end_depth`` below the cut, so nothing else measures that piece; the skin's cap on the cut plane, which every
    tendon ends under, is left out)."""
    rise = -end_depth - (ends - cut_point) @ cut_normal
    s = np.linspace(0.0, 1.0, samples + 1)[1:]
    pts = ends[:, None, :] + (rise[:, None] * s[None, :])[:, :, None] * cut_normal
    cap = shank.cap_faces(skin, cut_normal, float(cut_point @ cut_normal))
    sides = trimesh.Trimesh(skin.vertices, np.delete(skin.faces, cap, axis=0), process=False)
    d = proximity.unsigned_distance(pts.reshape(-1, 3), sides).reshape(len(ends), samples)
    return d.min(axis=1) >= clearance


def route(start: np.ndarray, landmarks: list[np.ndarray], cut_point: np.ndarray, cut_normal: np.ndarray,
          radius: float, obstacles, skin, params: RouteParams, scale: float = 1.0,
          basis: np.ndarray | None = None, tail_clear: bool = False) -> np.ndarray:
    """Centre line (points as in :func:`_rings`) from ``start`` via the landmarks to just under the cut.

    ``basis`` (rows: three orthonormal directions, e.g. the foot frame's long, medial and up axes) orients the grid,
    so that the path does not depend on how the scan is oriented; without it the grid follows x, y, z.
    ``tail_clear``: end only at a grid point whose straight tail to the cut keeps the tube's radius and skin margin
    from the skin (:func:`_tails_clear`), where any has (issue 39: on the long morph the tibialis anterior's last
    piece crossed the skin in 5 faces 1.2–4.5 mm below the cut in 20 of its 24 placements)."""
    R = np.eye(3) if basis is None else np.asarray(basis, float)
    end_depth = params.end_gap_mm * scale
    top = [start] + list(landmarks)
    last = top[-1]
    foot_on_cut = last - ((last - cut_point) @ cut_normal) * cut_normal
    P, free, h, keep_out = _free_grid(np.vstack(top + [foot_on_cut]), radius, obstacles, skin, params, scale, R,
                                      lambda X: (X - cut_point) @ cut_normal < -end_depth)
    g, ids, tree_region = _component_graph(P, free, h, start, keep_out, "the insertion")
    path_nodes = [int(tree_region.query(start)[1])]
    for mark in landmarks:
        path_nodes.append(int(tree_region.query(mark)[1]))
    heights = (P[ids] - cut_point) @ cut_normal
    targets = np.flatnonzero(heights >= heights.max() - 1.5 * h)
    if tail_clear:
        clear = _tails_clear(P[ids][targets], cut_point, cut_normal, end_depth, skin,
                             radius + params.skin_margin_mm * scale)
        targets = targets[clear] if clear.any() else targets
    legs = []
    for k in range(len(path_nodes)):
        dst = np.array([path_nodes[k + 1]]) if k + 1 < len(path_nodes) else targets
        to = f"landmark {k + 1}" if k + 1 < len(path_nodes) else "the shank cut"
        legs.append(_leg(g, path_nodes[k], dst, P[ids], to, radius))
    path = np.vstack([start[None]] + [leg if i == 0 else leg[1:] for i, leg in enumerate(legs)])
    path = _without_loops(path, 1.01 * np.sqrt(3) * h)
    if heights[path_nodes[0]] >= heights.max() - 1.5 * h and len(path) < 2:
        raise RouteError("the insertion is already at the cut")
    end = path[-1]
    rise = -end_depth - (end - cut_point) @ cut_normal
    tail = end + np.linspace(0.0, rise, max(int(np.ceil(rise / h)), 1) + 1)[1:, None] * cut_normal
    path = _smooth(np.vstack([path, tail]), params.smoothing_passes)
    out = _rings(path, params, scale)
    # the last ring lies in a plane parallel to the cut: end with a straight piece along the cut normal
    while len(out) > 2 and -end_depth - (out[-2] - cut_point) @ cut_normal < 0.5 * h:
        out = np.delete(out, -2, axis=0)
    out[-1] = out[-2] + (-end_depth - (out[-2] - cut_point) @ cut_normal) * cut_normal
    return out
