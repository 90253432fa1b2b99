"""One conforming, region-tagged tetrahedral mesh of the whole foot (paper §II.C).

All closed surfaces — the skin (whose cap on the shank cut includes the tibia and fibula caps), the bones and the
ligaments, tendons and fascia bands of chapter 2 — are merged into one piecewise-linear complex (PLC): coincident
vertices become one node and a face shared by two surfaces (a structure's end face is a bone face; a bone cap is
also a face of the skin's cap) appears once, as the interface of the two regions. TetGen meshes it with one seed
per region (``A``: region attribute per tet) and without splitting the input faces (``Y``), so every interface
keeps its input nodes and the regions share them (tooling.md §4.1).

Units: the mesh boundary is in mm (``nodes_mm``); :attr:`VolumeMesh.nodes_m` gives SI for the solver."""

from __future__ import annotations

import shutil
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from flatfoot.geometry.intersect import box_meets, boxes_overlap
from flatfoot.geometry.tets import tet_volumes
from flatfoot.interfaces import tetgen
from flatfoot.mesh import sole
from flatfoot.mesh.containers import (
    PLC,
    SOFT_TISSUE,
    MeshParams,
    VolumeMesh,
    VolumeMeshError,
)
from flatfoot.mesh.heal import (
    face_neighbours,
    flip_flat_tets,
    heal_regions,
    split_pockets,
)
from flatfoot.mesh.node_sets import NodeSetParams, node_sets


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


#: The factor on the coplanar tolerance of the last run after internal TetGen errors (:func:`tetrahedralize`)
TIGHTER_COPLANAR = 0.01


def tetrahedralize(plc: PLC, params: MeshParams | None = None, timeout_s: float = 900.0,
                   memory_GiB: float = 8.0, frame: str = "input") -> tuple[VolumeMesh, dict]:
    """Mesh the PLC with TetGen (``pq…/…o/…AYQT…``, ``a`` with per-region volume bounds) in a subprocess. Returns the
    mesh and timing figures; a TetGen failure or crash is raised as :class:`VolumeMeshError`.

    ``frame``: ``"input"`` runs TetGen on the PLC's own coordinates and, after an internal TetGen error, once more
    centred on its bounding box; ``"centred"`` runs it centred at once. Either way the mesh comes back in the input's
    coordinates, with the input nodes bit for bit. An internal error left in both is met by one more run with the
    coplanar tolerance (``T``) a hundredth of the profile's (:data:`TIGHTER_COPLANAR`): the ci profile's short morph
    (×0.85, issue 39) stopped in ``repair_tet`` in both frames at ``T1e-10`` and at ``T1e-11``, and meshed at
    ``T1e-12`` and ``T1e-13``. The figures say which run gave the mesh (``tetgen_frame``, ``switches``)."""
    if frame not in ("input", "centred"):
        raise ValueError(f"frame must be 'input' or 'centred', got {frame!r}")
    p = params or MeshParams()
    t0 = time.perf_counter()
    vmax = [p.soft_tissue_max_volume_mm3 if m == SOFT_TISSUE else p.bone_max_volume_mm3 if m == "bone" else 0.0
            for m in plc.materials]

    def switches_at(tolerance: float) -> str:
        return (f"pq{p.radius_edge}/{p.min_dihedral_deg}o/{p.max_dihedral_deg}AY" + ("a" if max(vmax) > 0 else "")
                + f"QT{tolerance:g}")

    switches = switches_at(p.coplanar_tolerance)
    arrays = {"points": plc.points_mm, "faces": plc.faces, "seeds": plc.seeds_mm,
              "max_volume": np.where(np.array(vmax) > 0, vmax, -1.0), "switches": np.array(switches)}
    shift = 0.5 * (plc.points_mm.min(axis=0) + plc.points_mm.max(axis=0))
    asked = frame, shift if frame == "centred" else np.zeros(3)
    result, log = tetgen.run_moved(arrays, asked[1], timeout_s, memory_GiB)
    if result is None and tetgen.INTERNAL_ERROR in log and frame == "input":
        # TetGen's refinement can stop on a point it fails to locate (``locate_point_walk``) where the same PLC
        # moved by a few mm meshes: the rounding of its predicates' inputs decides it. Once more, then, in
        # coordinates centred on the PLC's bounding box (the input nodes come back exactly).
        result, log = tetgen.run_moved(arrays, shift, timeout_s, memory_GiB)
        frame = "centred"
    if result is None and tetgen.INTERNAL_ERROR in log:
        # the ci profile's short morph stopped in ``repair_tet`` (after boundary recovery, with one boundary Steiner
        # point left that Y forbids) in both frames, and meshed with a tighter coplanar tolerance
        switches = switches_at(p.coplanar_tolerance * TIGHTER_COPLANAR)
        frame = asked[0]
        result, log = tetgen.run_moved(dict(arrays, switches=np.array(switches)), asked[1], timeout_s, memory_GiB)
    if result is None:
        why = next((line.split("TETGEN-ERROR", 1)[1].strip() for line in log.splitlines() if "TETGEN-ERROR" in line),
                   "the TetGen process ended without a mesh: " + (log.splitlines()[-1] if log else "no output"))
        tried = (f" in the input's coordinates, centred, and with the coplanar tolerance T{p.coplanar_tolerance:g} × "
                 f"{TIGHTER_COPLANAR:g}" if tetgen.INTERNAL_ERROR in log else "")
        raise VolumeMeshError(f"TetGen failed on the merged surfaces ({why}){tried}; run "
                              "flatfoot.mesh.volume.diagnose(plc) to list the surfaces that intersect")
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


def mesh_foot(skin: trimesh.Trimesh, bones: dict[str, trimesh.Trimesh],
              structures: dict[str, tuple[str, trimesh.Trimesh]], tendons: dict[str, dict], cut_point: np.ndarray,
              cut_normal: np.ndarray, up: np.ndarray, params: MeshParams | None = None,
              node_params: NodeSetParams | None = None, scale: float = 1.0,
              reference_skin: trimesh.Trimesh | None = None) -> tuple[VolumeMesh, PLC, dict]:
    """The whole step: the sole refined (if ``params.plantar_edge_mm``; its new nodes put on ``reference_skin``,
    the patient's own skin), PLC, TetGen, regions healed and pockets split, node sets. Returns the mesh, its PLC
    and figures (times in s, TetGen switches, healed tets, pockets, the sole's refinement)."""
    t0 = time.perf_counter()
    sole_info = {}
    if params is not None and params.plantar_edge_mm > 0:
        skin, sole_info = sole.refine_sole(skin, up, params.plantar_edge_mm, reference_skin, node_params, scale)
    plc = build_plc(skin, bones, structures)
    t1 = time.perf_counter()
    mesh, info = refine(plc, tendons, cut_point, cut_normal, up, params, node_params, scale)
    info.update(plc_time_s=t1 - t0, meshing_time_s=time.perf_counter() - t0, sole=sole_info)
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
    def one(mp):
        return refine(plc, tendons, cut_point, cut_normal, up, mp, node_params, scale)

    if workers <= 1 or len(levels) < 2:
        return [one(mp) for mp in levels]
    with ThreadPoolExecutor(workers) as pool:
        return list(pool.map(one, levels))


def diagnose(plc: PLC, timeout_s: float = 600.0, memory_GiB: float = 6.0) -> dict:
    """TetGen's intersection check (``d``), run in a subprocess in a temporary folder (the switch can crash the
    interpreter and writes ``tetgen-tmpfile_skipped.*`` into the working directory): the input faces it skips,
    by surface. Returns ``{"n_faces": k, "surfaces": {name: k_name}, "output": TetGen's last lines}``."""
    arrays = {"points": plc.points_mm, "faces": plc.faces}
    _, log, tmp = tetgen.run(tetgen.DIAGNOSE_SCRIPT, arrays, timeout_s, memory_GiB)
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
