"""Healing of TetGen's output: tets given to the wrong region across an interface, soft-tissue pockets closed in by
bones, and flat tets removed by 2-2 flips (the FE assembly refuses them)."""

from __future__ import annotations

import numpy as np
import trimesh
from scipy import sparse
from scipy.sparse.csgraph import connected_components

from flatfoot.geometry import proximity
from flatfoot.geometry.tets import degenerate, tet_volumes
from flatfoot.mesh.containers import PLC, SOFT_TISSUE, VolumeMesh, VolumeMeshError


def region_components(tets: np.ndarray, region: np.ndarray, n_regions: int) -> np.ndarray:
    """Number of face-connected components of each region's tets."""
    a, b, _, _ = face_neighbours(tets)
    same = region[a] == region[b]
    label = _joined(len(tets), a[same], b[same])
    return np.array([len(np.unique(label[region == r])) for r in range(n_regions)], dtype=int)


def face_neighbours(tets: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Pairs of tets sharing a face, and the boundary faces: ``(a, b, shared, boundary)``. ``shared`` (k, 3) holds
    the sorted vertices of the face between ``a[i]`` and ``b[i]``; ``boundary`` (j, 4) holds a tet and its face
    on the boundary, ordered so that the face normal points out of the tet (tets positively oriented)."""
    local = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])  # face opposite vertex k, outward
    faces = np.vstack([tets[:, f] for f in local])
    owner = np.tile(np.arange(len(tets)), 4)
    key = np.sort(faces, axis=1).astype(np.int64)
    n = int(key.max()) + 1 if len(key) else 1
    if n ** 3 < 2 ** 63:  # one int64 per face, ordered as its sorted vertex triple: a 1-D sort (10x faster)
        code = (key[:, 0] * n + key[:, 1]) * n + key[:, 2]
    else:
        code = np.unique(key, axis=0, return_inverse=True)[1].ravel()
    order = np.argsort(code, kind="stable")
    sc = code[order]
    first = np.flatnonzero(np.r_[True, sc[1:] != sc[:-1]])  # where each face's run of copies starts
    cnt = np.diff(np.r_[first, len(sc)])
    if cnt.max(initial=0) > 2:
        raise VolumeMeshError(f"{int((cnt > 2).sum())} faces are shared by more than two tets: not a manifold mesh")
    pos = first[cnt == 2]
    once = order[first[cnt == 1]]
    return owner[order[pos]], owner[order[pos + 1]], key[order[pos]], np.c_[owner[once], faces[once]]


def _joined(n_tets: int, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Component label of every tet, tets ``a[i]`` and ``b[i]`` being joined."""
    g = sparse.coo_matrix((np.ones(len(a)), (a, b)), shape=(n_tets, n_tets))
    return connected_components(g, directed=False)[1]


def _rows_in(rows: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Whether each row of ``rows`` (k, 3) is a row of ``table`` (both sorted within rows)."""
    view = lambda a: np.ascontiguousarray(a, dtype=np.int64).view([("", np.int64)] * 3).ravel()  # noqa: E731
    return np.isin(view(rows), view(table))


def heal_regions(mesh: VolumeMesh, plc: PLC, neighbours=None) -> int:
    """Make every tet carry the region of the tets it is joined to without crossing an input face.

    Region borders are input (PLC) faces, so tets joined through other faces belong to one region. TetGen's
    refinement now and then leaves a tet with another region's attribute (seen: one soft-tissue tet inside a
    tendon). Each such group takes the region that holds most of its volume. Returns the number of tets changed
    (``mesh.region`` is changed in place).

    An input face is not always a tet face: where TetGen cannot recover an input triangle as it is, it splits it
    with a Steiner point on the surface (seen on two long coplanar triangles of the phantom's prism-shaped fibula,
    whose tets were then all joined to the soft tissue). So a tet face whose nodes and centroid lie on the input
    surface (within 1e-6 mm) counts as a border too. ``neighbours``: :func:`face_neighbours` of ``mesh.tets``, when
    the caller has it."""
    a, b, shared, _ = neighbours or face_neighbours(mesh.tets)
    border = _rows_in(shared, np.sort(plc.faces, axis=1))
    n_in = len(plc.points_mm)
    on_surface = np.arange(len(mesh.nodes_mm)) < n_in
    surface = None
    if len(mesh.nodes_mm) > n_in:
        surface = proximity.polydata(trimesh.Trimesh(plc.points_mm, plc.faces, process=False))
        on_surface[n_in:] = proximity.unsigned_distance(mesh.nodes_mm[n_in:], surface) < 1e-6
    maybe = np.flatnonzero(~border & on_surface[shared].all(axis=1) & (shared >= n_in).any(axis=1))
    if len(maybe):
        centroid = mesh.nodes_mm[shared[maybe]].mean(axis=1)
        border[maybe[proximity.unsigned_distance(centroid, surface) < 1e-6]] = True
    free = ~border
    label = _joined(len(mesh.tets), a[free], b[free])
    vol = tet_volumes(mesh.nodes_mm, mesh.tets)
    n_regions = max(len(mesh.regions), int(mesh.region.max()) + 1)
    share = sparse.coo_matrix((vol, (label, mesh.region)), shape=(label.max() + 1, n_regions)).toarray()
    best = share.argmax(axis=1)[label]
    changed = int((best != mesh.region).sum())
    mesh.region = best
    return changed


def split_pockets(mesh: VolumeMesh, neighbours=None) -> int:
    """Give every soft-tissue component but the largest its own region (``soft_tissue_pocket_<k>``, material soft
    tissue), so that each region is one connected component. A pocket is tissue closed in by bones and structures,
    e.g. under a ligament that bridges a joint gap. Returns the number of pockets (``mesh`` is changed in place).
    ``neighbours``: as for :func:`heal_regions`."""
    a, b, _, _ = neighbours or face_neighbours(mesh.tets)
    soft = np.flatnonzero(np.asarray(mesh.materials) == SOFT_TISSUE)
    in_soft = np.isin(mesh.region, soft)
    keep = in_soft[a] & in_soft[b]
    label = _joined(len(mesh.tets), a[keep], b[keep])
    vol = tet_volumes(mesh.nodes_mm, mesh.tets)
    comps = np.unique(label[in_soft])
    size = np.array([vol[label == c].sum() for c in comps])
    pockets = comps[np.argsort(-size, kind="stable")][1:]
    for k, c in enumerate(pockets, 1):
        mesh.region[label == c] = len(mesh.regions)
        mesh.regions.append(f"soft_tissue_pocket_{k}")
        mesh.materials.append(SOFT_TISSUE)
    return len(pockets)


def flip_flat_tets(mesh: VolumeMesh, neighbours=None) -> int:
    """Remove flat tets (:func:`assembly.degenerate`; the FE assembly refuses them) by a 2-2 flip.

    TetGen leaves one now and then where two input faces of one surface lie in one plane: it meshes the two sides of
    their quad ABCD with different diagonals and glues them with the flat tet ABCD (one tet of 72,396 in a surgical
    variant of the default foot, on a ligament strap's side wall, whatever ``q`` or ``T``). When the two tets on one
    side of the flat tet (across its faces with diagonal AC) share their apex p and their region, the three tets
    fill the pyramid ABCD–p; it is split again along the other diagonal, BD, into ABD–p and BCD–p, which meet the
    tets on the other side face to face. The pyramid, its region and every node stay where they are; only that
    quad's diagonal on the region interface changes. Returns the number of flat tets removed (``mesh`` is changed
    in place); :class:`VolumeMeshError` if a flat tet is left, naming its regions. Call it after the regions are
    healed: the two new interface faces are not input faces."""
    flat = np.flatnonzero(degenerate(mesh.nodes_mm, mesh.tets))
    if not len(flat):
        return 0
    a, b, shared, _ = neighbours or face_neighbours(mesh.tets)
    tets, region, drop, new, new_region, left = mesh.tets, mesh.region, [], [], [], []
    for f in flat:  # a handful at most: a loop over them, not over the mesh
        across = {tuple(sh): int(o) for x, o, sh in ((a, b, shared), (b, a, shared)) for o, sh in zip(o[x == f],
                                                                                              sh[x == f])}
        done, v = False, tets[f]
        for i, j, k, l in ((0, 2, 1, 3), (1, 3, 0, 2), (0, 1, 2, 3), (2, 3, 0, 1), (0, 3, 1, 2), (1, 2, 0, 3)):
            n1, n2 = across.get(tuple(sorted((v[i], v[j], v[k])))), across.get(tuple(sorted((v[i], v[j], v[l]))))
            if n1 is None or n2 is None or region[n1] != region[n2] or n1 in drop or n2 in drop:
                continue
            p1, p2 = np.setdiff1d(tets[n1], v), np.setdiff1d(tets[n2], v)
            if len(p1) != 1 or p1[0] != p2[0]:
                continue
            cand = np.array([[v[k], v[l], v[i], p1[0]], [v[k], v[l], v[j], p1[0]]])
            flip = tet_volumes(mesh.nodes_mm, cand) < 0
            cand[flip] = cand[flip][:, [0, 2, 1, 3]]
            pyramid = tet_volumes(mesh.nodes_mm, tets[[n1, n2]]).sum()
            # the new tets must fill the same pyramid (a quad that is not convex would make them overlap)
            if degenerate(mesh.nodes_mm, cand).any() or not np.isclose(tet_volumes(mesh.nodes_mm, cand).sum(),
                                                                      pyramid, rtol=1e-9, atol=0.0):
                continue
            drop += [int(f), n1, n2]
            new.append(cand)
            new_region += [region[n1]] * 2
            done = True
            break
        if not done:
            left.append(int(f))
    if left:
        near = sorted({mesh.regions[region[t]] for t in left})
        raise VolumeMeshError(f"TetGen left {len(left)} flat tet(s) that no 2-2 flip removes, in: {', '.join(near)}")
    keep = np.setdiff1d(np.arange(len(tets)), drop)
    mesh.tets = np.vstack([tets[keep]] + new)
    mesh.region = np.r_[region[keep], np.asarray(new_region, dtype=region.dtype)]
    return len(flat)
