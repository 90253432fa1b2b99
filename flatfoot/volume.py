"""One conforming, region-tagged tetrahedral mesh of the whole foot (paper §II.C).

All closed surfaces — the skin (whose cap on the shank cut includes the tibia and fibula caps), the bones and the
ligaments, tendons and fascia bands of chapter 2 — are merged into one piecewise-linear complex (PLC): coincident
vertices become one node and a face shared by two surfaces (a structure's end face is a bone face; a bone cap is
also a face of the skin's cap) appears once, as the interface of the two regions. TetGen meshes it with one seed
per region (``A``: region attribute per tet) and without splitting the input faces (``Y``), so every interface
keeps its input nodes and the regions share them (tooling.md §4.1).

Units: the mesh boundary is in mm (``nodes_mm``); :attr:`VolumeMesh.nodes_m` gives SI for the solver.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import trimesh
from scipy import sparse
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from .assembly import degenerate
from .intersect import box_meets, boxes_overlap

SOFT_TISSUE = "soft_tissue"


#: How TetGen's own failures begin (``Internal TetGen error within `<function>`.``)
INTERNAL_ERROR = "Internal TetGen error"


class VolumeMeshError(RuntimeError):
    """TetGen refused or failed on the input; names the surfaces involved where they are known."""


@dataclass(frozen=True)
class MeshParams:
    """TetGen quality and size controls (profile parameters)."""

    radius_edge: float = 1.6  #: bound on a tet's circumradius / shortest edge (TetGen ``q``)
    min_dihedral_deg: float = 10.0  #: TetGen's dihedral-angle bound (the ``/`` part of ``q``)
    max_dihedral_deg: float = 150.0  #: TetGen's optimisation target for the largest dihedral angle (``o/``)
    #: TetGen's coplanarity tolerance (``T``). Its default, 1e-8, took nearly coplanar faces at the shank cut for
    #: crossing ones ("self-intersections") on the default foot, and any one tendon less made it pass; 1e-10 meshes
    coplanar_tolerance: float = 1e-10
    soft_tissue_max_volume_mm3: float = 0.0  #: largest soft-tissue tet (0: no bound)
    bone_max_volume_mm3: float = 0.0  #: largest bone tet (0: no bound)


@dataclass
class PLC:
    points_mm: np.ndarray  #: (n, 3)
    faces: np.ndarray  #: (m, 3)
    face_marker: np.ndarray  #: (m,) 1 skin, 2 bone, 3 structure (the first surface a face came from)
    face_surface: np.ndarray  #: (m,) index into ``regions`` of the surface each face came from
    regions: list[str]  #: region names; region id = index + 1
    materials: list[str]  #: material per region
    seeds_mm: np.ndarray  #: (len(regions), 3) a point inside each region
    surface_volume_mm3: np.ndarray  #: per region: the volume its closed surface encloses (soft tissue: the rest)
    vertex_of: dict[str, np.ndarray]  #: per surface: its vertices' node ids


@dataclass
class VolumeMesh:
    nodes_mm: np.ndarray  #: (n, 3)
    tets: np.ndarray  #: (m, 4), positively oriented
    region: np.ndarray  #: (m,) region index into ``regions``
    regions: list[str]
    materials: list[str]  #: material per region (``data/materials.csv`` names)
    #: named node sets: ``fixed`` (tibia and fibula caps), ``plantar`` (contact candidates), ``tendon:<name>``
    node_sets: dict[str, np.ndarray] = field(default_factory=dict)
    plantar_area_mm2: np.ndarray = field(default_factory=lambda: np.zeros(0))  #: tributary area per plantar node

    @property
    def nodes_m(self) -> np.ndarray:
        return self.nodes_mm * 1e-3

    def material_of_tet(self) -> np.ndarray:
        return np.asarray(self.materials, dtype=object)[self.region]


def _ray_distances(mesh: trimesh.Trimesh, origin: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Distances along the ray to every face it crosses (Möller–Trumbore over all faces)."""
    T = mesh.triangles
    e1, e2 = T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]
    pv = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, pv)
    ok = np.abs(det) > 1e-14
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tv = origin - T[:, 0]
    u = np.einsum("ij,ij->i", tv, pv) * inv
    qv = np.cross(tv, e1)
    v = (qv @ direction) * inv
    t = np.einsum("ij,ij->i", e2, qv) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-9)
    return t[hit]


def _inside(mesh: trimesh.Trimesh, p: np.ndarray) -> bool:
    """Whether p lies inside the closed mesh (odd number of crossings along two skew rays, both agreeing)."""
    votes = [len(_ray_distances(mesh, p, d / np.linalg.norm(d))) % 2 == 1
             for d in (np.array([0.5773, 0.5774, 0.5775]), np.array([-0.3, 0.8, -0.52]))]
    return votes[0] and votes[1]


def _interior_point(mesh: trimesh.Trimesh, others: list[trimesh.Trimesh]) -> np.ndarray:
    """A point well inside the closed ``mesh`` (halfway through it, inward from one of its largest faces) and
    inside none of ``others``."""
    for f in np.argsort(-mesh.area_faces, kind="stable")[:64]:
        c, n = mesh.triangles_center[f], mesh.face_normals[f]
        d = _ray_distances(mesh, c - 1e-7 * n, -n)
        d = d[d > 1e-6]
        if not len(d):
            continue
        p = c - 0.5 * d.min() * n
        if _inside(mesh, p) and not any(_inside(o, p) for o in others if box_meets(o, p, p)):
            return p
    raise VolumeMeshError("no interior point found")


def build_plc(skin: trimesh.Trimesh, bones: dict[str, trimesh.Trimesh],
              structures: dict[str, tuple[str, trimesh.Trimesh]]) -> PLC:
    """The merged PLC of the skin, the bones and the structures (``name -> (material, closed mesh)``)."""
    surfaces = [("skin", SOFT_TISSUE, skin, 1)] + [(n, "bone", m, 2) for n, m in bones.items()] \
        + [(n, mat, m, 3) for n, (mat, m) in structures.items()]
    offs = np.cumsum([0] + [len(s[2].vertices) for s in surfaces])
    V = np.vstack([s[2].vertices for s in surfaces])
    # vertices that coincide to 1e-9 mm become one node, at coordinates rounded to 1e-9 mm: TetGen fails to locate
    # points on the shank-cut caps when they are off by round-off (``locate_point_walk``), not when rounded
    nodes, inv = np.unique(np.round(V, 9), axis=0, return_inverse=True)
    inv = inv.ravel()
    F = np.vstack([inv[s[2].faces + o] for s, o in zip(surfaces, offs[:-1])])
    marker = np.concatenate([np.full(len(s[2].faces), s[3]) for s in surfaces])
    owner = np.concatenate([np.full(len(s[2].faces), k) for k, s in enumerate(surfaces)])
    degenerate = (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])
    if degenerate.any():
        bad = sorted({surfaces[owner[i]][0] for i in np.flatnonzero(degenerate)})
        raise VolumeMeshError(f"faces collapse when coincident vertices are merged, in: {', '.join(bad)}")
    _, first = np.unique(np.sort(F, axis=1), axis=0, return_index=True)
    first = np.sort(first)  # a face shared by two surfaces is kept once (the first surface's copy)
    vertex_of = {s[0]: inv[o:o + len(s[2].vertices)] for s, o in zip(surfaces, offs[:-1])}
    inner = [s[2] for s in surfaces[1:]]
    seeds, vols = [], []
    for k, (name, _, mesh, _) in enumerate(surfaces[1:]):
        near = [m for j, m in enumerate(inner) if j != k and boxes_overlap(m, mesh)]
        try:
            seeds.append(_interior_point(mesh, near))
        except VolumeMeshError as exc:
            raise VolumeMeshError(f"{name}: {exc} (is the surface closed and outward?)") from exc
        vols.append(mesh.volume)
    seeds.insert(0, _soft_tissue_seed(skin, inner))
    vols.insert(0, skin.volume - sum(vols))
    names = [SOFT_TISSUE] + [s[0] for s in surfaces[1:]]  # the skin's region is the soft tissue
    return PLC(nodes, F[first], marker[first], owner[first], names, [s[1] for s in surfaces],
               np.array(seeds), np.array(vols), vertex_of)


def _soft_tissue_seed(skin: trimesh.Trimesh, inner: list[trimesh.Trimesh]) -> np.ndarray:
    """A point just inside the skin (0.5, 0.3 or 0.15 mm inward from one of its largest faces) and outside every
    bone and structure."""
    for f in np.argsort(-skin.area_faces, kind="stable")[:64]:
        c, n = skin.triangles_center[f], skin.face_normals[f]
        for depth in (0.5, 0.3, 0.15):
            p = c - depth * n
            if _inside(skin, p) and not any(_inside(m, p) for m in inner if box_meets(m, p, p)):
                return p
    raise VolumeMeshError("skin: no point found inside the skin and outside every bone and structure")


_PREAMBLE = """
import resource, sys, numpy as np, tetgen
soft, hard = resource.getrlimit(resource.RLIMIT_AS)
limit = int(float(sys.argv[3]) * 2**30)
limit = limit if hard == resource.RLIM_INFINITY else min(limit, hard)
resource.setrlimit(resource.RLIMIT_AS, (limit, hard))  # TetGen on bad input can take all memory
"""

_TETGEN = _PREAMBLE + """
d = np.load(sys.argv[1])
gen = tetgen.TetGen(d["points"], d["faces"].astype(np.int32))
for k, (seed, vmax) in enumerate(zip(d["seeds"], d["max_volume"])):
    gen.add_region(k + 1, seed, float(vmax))
try:
    nodes, tets, attr, _ = gen.tetrahedralize(switches=str(d["switches"]))
except RuntimeError as exc:
    print("TETGEN-ERROR", exc)
    sys.exit(3)
np.savez(sys.argv[2] + ".part.npz", nodes=nodes, tets=tets, attr=attr)
"""


def _run_tetgen(script: str, arrays: dict, timeout_s: float, memory_GiB: float) -> tuple[dict | None, str, Path]:
    """Run a TetGen script in a subprocess inside a temporary folder (TetGen can abort the interpreter on bad
    input, and some switches write files into the working directory)."""
    import subprocess  # noqa: PLC0415
    import sys  # noqa: PLC0415
    import tempfile  # noqa: PLC0415

    tmp = Path(tempfile.mkdtemp(prefix="flatfoot-tetgen-"))
    np.savez(tmp / "plc.npz", **arrays)
    try:
        r = subprocess.run([sys.executable, "-c", script, str(tmp / "plc.npz"), str(tmp / "mesh"), str(memory_GiB)],
                           cwd=tmp, capture_output=True, text=True, timeout=timeout_s)
        log = (r.stdout + r.stderr).strip()
    except subprocess.TimeoutExpired:
        log = f"TETGEN-ERROR no answer within {timeout_s:.0f} s"
    out = tmp / "mesh.part.npz"
    result = dict(np.load(out)) if out.exists() else None
    return result, log, tmp


def _tetgen_moved(arrays: dict, shift: np.ndarray, timeout_s: float, memory_GiB: float) -> tuple[dict | None, str]:
    """:data:`_TETGEN` on the PLC ``arrays`` moved by ``-shift`` (mm), its nodes moved back; TetGen's ``Y`` keeps the
    input nodes first, and they are given back bit for bit. Returns the result (or None) and TetGen's output."""
    import shutil  # noqa: PLC0415

    moved = dict(arrays, points=arrays["points"] - shift, seeds=arrays["seeds"] - shift)
    result, log, tmp = _run_tetgen(_TETGEN, moved, timeout_s, memory_GiB)
    shutil.rmtree(tmp, ignore_errors=True)
    if result is not None and shift.any():
        nodes, n_in = np.asarray(result["nodes"], float) + shift, len(arrays["points"])
        if len(nodes) >= n_in and np.abs(nodes[:n_in] - arrays["points"]).max() < 1e-9:
            nodes[:n_in] = arrays["points"]
        result["nodes"] = nodes
    return result, log


def tetrahedralize(plc: PLC, params: MeshParams | None = None, timeout_s: float = 900.0,
                   memory_GiB: float = 8.0, frame: str = "input") -> tuple[VolumeMesh, dict]:
    """Mesh the PLC with TetGen (``pq…/…o/…AYQT…``, ``a`` with per-region volume bounds) in a subprocess. Returns the
    mesh and timing figures; a TetGen failure or crash is raised as :class:`VolumeMeshError`.

    ``frame``: ``"input"`` runs TetGen on the PLC's own coordinates and, after an internal TetGen error, once more
    centred on its bounding box; ``"centred"`` runs it centred at once. Either way the mesh comes back in the input's
    coordinates, with the input nodes bit for bit."""
    if frame not in ("input", "centred"):
        raise ValueError(f"frame must be 'input' or 'centred', got {frame!r}")
    p = params or MeshParams()
    t0 = time.perf_counter()
    vmax = [p.soft_tissue_max_volume_mm3 if m == SOFT_TISSUE else p.bone_max_volume_mm3 if m == "bone" else 0.0
            for m in plc.materials]
    switches = (f"pq{p.radius_edge}/{p.min_dihedral_deg}o/{p.max_dihedral_deg}AY" + ("a" if max(vmax) > 0 else "")
                + f"QT{p.coplanar_tolerance:g}")
    arrays = {"points": plc.points_mm, "faces": plc.faces, "seeds": plc.seeds_mm,
              "max_volume": np.where(np.array(vmax) > 0, vmax, -1.0), "switches": np.array(switches)}
    shift = 0.5 * (plc.points_mm.min(axis=0) + plc.points_mm.max(axis=0))
    result, log = _tetgen_moved(arrays, shift if frame == "centred" else np.zeros(3), timeout_s, memory_GiB)
    if result is None and INTERNAL_ERROR in log and frame == "input":
        # TetGen's refinement can stop on a point it fails to locate (``locate_point_walk``) where the same PLC
        # moved by a few mm meshes: the rounding of its predicates' inputs decides it. Once more, then, in
        # coordinates centred on the PLC's bounding box (the input nodes come back exactly).
        result, log = _tetgen_moved(arrays, shift, timeout_s, memory_GiB)
        frame = "centred"
    if result is None:
        why = next((line.split("TETGEN-ERROR", 1)[1].strip() for line in log.splitlines() if "TETGEN-ERROR" in line),
                   "the TetGen process ended without a mesh: " + (log.splitlines()[-1] if log else "no output"))
        raise VolumeMeshError(f"TetGen failed on the merged surfaces ({why}); run flatfoot.volume.diagnose(plc) "
                              "to list the surfaces that intersect")
    nodes, tets = np.asarray(result["nodes"], float), np.asarray(result["tets"], dtype=np.int64)
    n_in = len(plc.points_mm)
    if len(nodes) < n_in or not np.array_equal(nodes[:n_in], plc.points_mm):
        raise VolumeMeshError("TetGen moved or renumbered input nodes (the node sets rely on ``Y`` keeping them)")
    region = np.rint(np.asarray(result["attr"]).ravel()).astype(int) - 1
    # TetGen numbers a space that no seed reaches on its own (past the seeds' ids): such a space is closed in by
    # bones and structures and is soft tissue (split_pockets makes it a region of its own)
    region[(region < 0) | (region >= len(plc.regions))] = 0
    flip = tet_volumes(nodes, tets) < 0
    tets[flip] = tets[flip][:, [0, 2, 1, 3]]
    mesh = VolumeMesh(nodes, tets, region, list(plc.regions), list(plc.materials))
    return mesh, {"meshing_time_s": time.perf_counter() - t0, "switches": switches, "tetgen_frame": frame}


# ----------------------------------------------------------------------------- quality


def tet_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    X = nodes[tets]
    return np.einsum("ij,ij->i", np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), X[:, 3] - X[:, 0]) / 6.0


def dihedral_angles_deg(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """The six dihedral angles of every tet (degrees), (m, 6)."""
    X = nodes[tets]
    faces = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])  # face k opposite vertex k, outward
    nrm = np.stack([np.cross(X[:, f[1]] - X[:, f[0]], X[:, f[2]] - X[:, f[0]]) for f in faces], axis=1)
    nrm /= np.linalg.norm(nrm, axis=2, keepdims=True)
    pairs = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
    cos = np.stack([-np.einsum("ij,ij->i", nrm[:, a], nrm[:, b]) for a, b in pairs], axis=1)
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def radius_edge_ratio(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Circumradius / shortest edge of every tet (√(3/8) ≈ 0.612 for the regular tet)."""
    X = nodes[tets]
    a, b, c = X[:, 1] - X[:, 0], X[:, 2] - X[:, 0], X[:, 3] - X[:, 0]
    num = (np.einsum("ij,ij->i", a, a)[:, None] * np.cross(b, c) + np.einsum("ij,ij->i", b, b)[:, None]
           * np.cross(c, a) + np.einsum("ij,ij->i", c, c)[:, None] * np.cross(a, b))
    R = np.linalg.norm(num, axis=1) / (2 * np.abs(np.einsum("ij,ij->i", a, np.cross(b, c))))
    edges = np.stack([np.linalg.norm(X[:, i] - X[:, j], axis=1)
                      for i, j in ((0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3))], axis=1)
    return R / edges.min(axis=1)


def region_components(tets: np.ndarray, region: np.ndarray, n_regions: int) -> np.ndarray:
    """Number of face-connected components of each region's tets."""
    a, b, _, _ = face_neighbours(tets)
    same = region[a] == region[b]
    label = _joined(len(tets), a[same], b[same])
    return np.array([len(np.unique(label[region == r])) for r in range(n_regions)], dtype=int)


def duplicate_nodes(nodes: np.ndarray, tol_mm: float = 1e-6) -> int:
    """Number of node pairs closer than ``tol_mm``."""
    return len(cKDTree(nodes).query_pairs(tol_mm))


# ----------------------------------------------------------------------------- pockets and node sets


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
    from . import proximity  # noqa: PLC0415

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


@dataclass(frozen=True)
class NodeSetParams:
    """Which nodes are fixed, contact candidates or tendon loading nodes (mm at the reference foot length)."""

    plantar_max_height_mm: float = 25.0  #: contact candidates lie at most this far above the lowest skin node
    plantar_min_cos: float = 0.3  #: and on outer faces facing the ground at least this much (−normal · up)
    on_cut_mm: float = 1e-6  #: distance from the shank cut plane within which a node is on a cap


def node_sets(mesh: VolumeMesh, plc: PLC, cut_point: np.ndarray, cut_normal: np.ndarray, up: np.ndarray,
              tendon_vertices: dict[str, np.ndarray], params: NodeSetParams | None = None, scale: float = 1.0,
              neighbours=None) -> None:
    """Fill ``mesh.node_sets`` and ``mesh.plantar_area_mm2`` (in place).

    * ``fixed``: nodes of tibia and fibula tets on the shank cut plane (the caps: the paper's fixed boundary).
    * ``plantar``: nodes of the outer boundary whose faces face the ground (−n·up ≥ ``plantar_min_cos``) and lie
      within ``plantar_max_height_mm`` (× ``scale``) above the lowest skin node — the contact candidates — with
      their tributary areas: a third of each such face's area, projected onto the ground plane (mm²).
    * ``tendon:<name>``: the nodes of each tendon's end face (``tendon_vertices``: that tendon's surface vertex ids,
      as in ``tendons.json``), where its force is applied.

    ``neighbours``: as for :func:`heal_regions`.
    """
    p = params or NodeSetParams()
    cut_normal = np.asarray(cut_normal, float) / np.linalg.norm(cut_normal)
    up = np.asarray(up, float) / np.linalg.norm(up)
    sets = {}
    shank = [k for k, n in enumerate(mesh.regions) if n in ("tibia", "fibula")]
    if not shank:
        raise VolumeMeshError("no tibia or fibula region: the fixed boundary (their caps on the shank cut) is missing")
    nodes = np.unique(mesh.tets[np.isin(mesh.region, shank)])
    sets["fixed"] = nodes[np.abs((mesh.nodes_mm[nodes] - cut_point) @ cut_normal) < p.on_cut_mm]
    *_, bnd = neighbours or face_neighbours(mesh.tets)
    X = mesh.nodes_mm[bnd[:, 1:]]
    cross = np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    facing = -(cross @ up) / np.maximum(2 * area, 1e-300)
    skin_nodes = np.unique(bnd[:, 1:])
    low = (mesh.nodes_mm[skin_nodes] @ up).min()
    high = (X @ up).max(axis=1) - low <= p.plantar_max_height_mm * scale
    plantar = (facing >= p.plantar_min_cos) & high
    tributary = np.zeros(len(mesh.nodes_mm))
    np.add.at(tributary, bnd[plantar, 1:].ravel(), np.repeat(area[plantar] * facing[plantar] / 3.0, 3))
    sets["plantar"] = np.unique(bnd[plantar, 1:])
    mesh.plantar_area_mm2 = tributary[sets["plantar"]]
    for name, ids in tendon_vertices.items():
        if name not in plc.vertex_of:
            raise VolumeMeshError(f"tendon '{name}': no such surface in the mesh")
        sets[f"tendon:{name}"] = np.unique(plc.vertex_of[name][np.asarray(ids, dtype=np.int64)])
    mesh.node_sets = sets


def shared_nodes(mesh: VolumeMesh) -> np.ndarray:
    """(r, r) number of nodes each pair of regions shares (the diagonal: each region's own node count)."""
    n_regions = len(mesh.regions)
    pairs = np.unique(np.c_[mesh.tets.ravel(), np.repeat(mesh.region, 4)], axis=0)
    B = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(mesh.nodes_mm), n_regions))
    return (B.T @ B).toarray().astype(int)


def region_table(mesh: VolumeMesh, plc: PLC):
    """Per region: material, tets, nodes, meshed volume against the volume its surface encloses (mm³, %), connected
    components and the bones it shares nodes with. Pocket regions are counted with the soft tissue, whose
    enclosed volume is the skin's minus everything inside it."""
    import pandas as pd  # noqa: PLC0415

    vol = np.bincount(mesh.region, weights=tet_volumes(mesh.nodes_mm, mesh.tets), minlength=len(mesh.regions))
    n_tets = np.bincount(mesh.region, minlength=len(mesh.regions))
    shared = shared_nodes(mesh)
    bone = [k for k, m in enumerate(mesh.materials) if m == "bone"]
    comps = region_components(mesh.tets, mesh.region, len(mesh.regions))
    rows = []
    for k, name in enumerate(mesh.regions):
        if k < len(plc.regions):
            enclosed = plc.surface_volume_mm3[k]
            meshed = vol[k] + (vol[len(plc.regions):].sum() if k == 0 else 0.0)  # soft tissue with its pockets
        else:
            enclosed = meshed = np.nan
        rows.append({"region": name, "material": mesh.materials[k], "tets": int(n_tets[k]), "nodes": int(shared[k, k]),
                     "volume_mm3": vol[k], "enclosed_volume_mm3": enclosed,
                     "volume_error_pct": 100 * (meshed - enclosed) / enclosed, "components": int(comps[k]),
                     "bones_touched": " – ".join(mesh.regions[b] for b in bone if b != k and shared[k, b])})
    return pd.DataFrame(rows).set_index("region")


def quality(mesh: VolumeMesh) -> dict:
    """Whole-mesh quality figures: dihedral angles (deg), radius–edge ratio, tet volumes (mm³), inverted and flat
    tets (:func:`assembly.degenerate`), duplicate nodes."""
    vol = tet_volumes(mesh.nodes_mm, mesh.tets)
    dih = dihedral_angles_deg(mesh.nodes_mm, mesh.tets)
    return {"min_dihedral_deg": float(dih.min()), "max_dihedral_deg": float(dih.max()),
            "n_tets_below_5_deg": int((dih.min(axis=1) < 5).sum()),
            "max_radius_edge": float(radius_edge_ratio(mesh.nodes_mm, mesh.tets).max()),
            "min_tet_volume_mm3": float(vol.min()), "n_inverted_tets": int((vol <= 0).sum()),
            "n_degenerate_tets": int(degenerate(mesh.nodes_mm, mesh.tets).sum()),  # the FE assembly refuses these
            "n_duplicate_nodes": duplicate_nodes(mesh.nodes_mm)}


def mesh_foot(skin: trimesh.Trimesh, bones: dict[str, trimesh.Trimesh],
              structures: dict[str, tuple[str, trimesh.Trimesh]], tendons: dict[str, dict], cut_point: np.ndarray,
              cut_normal: np.ndarray, up: np.ndarray, params: MeshParams | None = None,
              node_params: NodeSetParams | None = None, scale: float = 1.0) -> tuple[VolumeMesh, PLC, dict]:
    """The whole step: PLC, TetGen, regions healed and pockets split, node sets. Returns the mesh, its PLC and
    figures (times in s, TetGen switches, healed tets, pockets)."""
    t0 = time.perf_counter()
    plc = build_plc(skin, bones, structures)
    t1 = time.perf_counter()
    mesh, info = refine(plc, tendons, cut_point, cut_normal, up, params, node_params, scale)
    info.update(plc_time_s=t1 - t0, meshing_time_s=time.perf_counter() - t0)
    return mesh, plc, info


def refine(plc: PLC, tendons: dict[str, dict], cut_point: np.ndarray, cut_normal: np.ndarray, up: np.ndarray,
           params: MeshParams | None = None, node_params: NodeSetParams | None = None,
           scale: float = 1.0) -> tuple[VolumeMesh, dict]:
    """:func:`mesh_foot` after the PLC: TetGen with ``params``, regions healed, pockets split, node sets. A finer
    level of a convergence study is this on the PLC of the profile's mesh. Returns the mesh and its figures."""
    t0 = time.perf_counter()
    mesh, info, nb = _tetgen_healed(plc, params, "input")
    retried = mesh is None and info["tetgen_frame"] == "input"
    if retried:
        # a flat tet no 2-2 flip removes is TetGen's rounding too (the default foot's 4 mm³ level at q 3.2 with 53
        # ligaments left one; centred, the same level meshed without): once more in centred coordinates
        mesh, info, nb = _tetgen_healed(plc, params, "centred")
    if mesh is None:
        raise VolumeMeshError(f"{info['error']}" + (" (in the input's coordinates, and again centred on the PLC's "
                                                     "bounding box)" if retried else "")) from info["error"]
    node_sets(mesh, plc, cut_point, cut_normal, up, {n: t["end_vertices"] for n, t in tendons.items()},
              node_params, scale, nb)
    info.update(tetgen_time_s=info["meshing_time_s"], meshing_time_s=time.perf_counter() - t0)
    return mesh, info


def _tetgen_healed(plc: PLC, params: MeshParams | None, frame: str):
    """:func:`tetrahedralize` in ``frame``, regions healed, pockets split, flat tets flipped; returns the mesh (None
    where a flat tet was left, the error then in the figures' ``"error"``), its figures and face neighbours."""
    mesh, info = tetrahedralize(plc, params, frame=frame)
    nb = face_neighbours(mesh.tets)  # found once: only a flat-tet flip below changes the tets (then found again)
    info["n_healed_tets"] = heal_regions(mesh, plc, nb)
    info["n_soft_tissue_pockets"] = split_pockets(mesh, nb)
    try:
        info["n_flat_tets_flipped"] = flip_flat_tets(mesh, nb)
    except VolumeMeshError as exc:
        return None, dict(info, error=exc), nb
    if info["n_flat_tets_flipped"]:
        nb = face_neighbours(mesh.tets)
    return mesh, info, nb


def refine_levels(plc: PLC, levels: list[MeshParams], tendons: dict[str, dict], cut_point: np.ndarray,
                  cut_normal: np.ndarray, up: np.ndarray, node_params: NodeSetParams | None = None,
                  scale: float = 1.0, workers: int = 2) -> list[tuple[VolumeMesh, dict]]:
    """:func:`refine` for each of ``levels``, ``workers`` at a time (TetGen runs in a subprocess of its own, so a
    small level is meshed while a large one is). Returns (mesh, figures) per level, in order; each level's
    ``meshing_time_s`` is its own wall time, with the others running beside it."""
    from concurrent.futures import ThreadPoolExecutor  # noqa: PLC0415

    def one(mp):
        return refine(plc, tendons, cut_point, cut_normal, up, mp, node_params, scale)

    if workers <= 1 or len(levels) < 2:
        return [one(mp) for mp in levels]
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(one, levels))


# ----------------------------------------------------------------------------- diagnosis


_DIAGNOSE = _PREAMBLE + """
d = np.load(sys.argv[1])
gen = tetgen.TetGen(d["points"], d["faces"].astype(np.int32))
gen.tetrahedralize(switches="pdQ")
"""


def diagnose(plc: PLC, timeout_s: float = 600.0, memory_GiB: float = 6.0) -> dict:
    """TetGen's intersection check (``d``), run in a subprocess in a temporary folder (the switch can crash the
    interpreter and writes ``tetgen-tmpfile_skipped.*`` into the working directory): the input faces it skips,
    by surface. Returns ``{"n_faces": k, "surfaces": {name: k_name}, "output": TetGen's last lines}``."""
    import shutil  # noqa: PLC0415

    _, log, tmp = _run_tetgen(_DIAGNOSE, {"points": plc.points_mm, "faces": plc.faces}, timeout_s, memory_GiB)
    try:
        face_file, node_file = tmp / "tetgen-tmpfile_skipped.face", tmp / "tetgen-tmpfile_skipped.node"
        out = log.splitlines()[-5:]
        if not face_file.exists():
            return {"n_faces": 0, "surfaces": {}, "output": out}
        table = np.loadtxt(node_file, skiprows=1, comments="#", ndmin=2)
        nodes, base = table[:, 1:4], int(table[0, 0])  # the node file says whether numbering starts at 0 or 1
        faces = np.loadtxt(face_file, skiprows=1, comments="#", ndmin=2)[:, 1:4].astype(int)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    tri = nodes[faces - base]
    # back to the PLC's faces by their vertex coordinates
    ids = cKDTree(plc.points_mm).query(tri.reshape(-1, 3))[1].reshape(-1, 3)
    key = {tuple(sorted(f)): i for i, f in enumerate(plc.faces.tolist())}
    hit = [key.get(tuple(sorted(f)), -1) for f in ids.tolist()]
    names: dict[str, int] = {}
    for i in hit:
        name = ("(not an input face)" if i < 0 else "skin" if plc.face_surface[i] == 0
                else plc.regions[plc.face_surface[i]])
        names[name] = names.get(name, 0) + 1
    return {"n_faces": len(hit), "surfaces": names, "output": out}
