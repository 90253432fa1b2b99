"""Articulations: the joints of the foot opened in the conforming mesh, so that bones meet in contact instead of
being bonded through the soft tissue filling their joint gaps.

Chapter 3's mesh fills every joint gap with encapsulating soft tissue bonded to both bones. For each joint of
``data/anatomy/joints.csv`` (a bone pair, the proximal bone first) whose bones face each other across the gap,
:func:`articulate`

1. finds the **articular faces**: the faces between a bone's tets and the soft tissue whose centroid lies within
   ``max_gap_mm`` of the other bone's such faces, facing it (the direction to the other face within 60° of the
   face's normal, the two normals opposed);
2. makes the soft tissue **in the gap** — its tets whose four nodes lie within ``max_gap_mm`` of both bones'
   articular faces — a cartilage layer (region ``cartilage:<joint>``, material ``cartilage`` of
   ``data/materials.csv``), bonded to the distal bone;
3. **unzips** the mesh along the proximal bone's articular face: its nodes get a copy for the tissue on the other
   side (cartilage, soft tissue), the bone keeping the originals, except nodes that a ligament, tendon, fascia
   band or third bone also holds (they stay bonded); the copies' faces are the joint's slave face, the bone's face
   its master (:class:`flatfoot.fe.articulation.Interface`), closed at rest. Beyond the face the soft tissue stays
   bonded to the bone (the capsule). Keeping the face's rim bonded as well (``keep_rim``) leaves almost no face
   free on chapter 3's mesh (2 of 77 faces of the subtalar joint): its faces are a few mm across.

Copies are appended after the mesh's nodes, so every node set keeps its ids. Lengths in mm at this boundary.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from flatfoot.io import paths
from flatfoot.mesh.containers import SOFT_TISSUE, VolumeMesh, VolumeMeshError
from flatfoot.mesh.heal import face_neighbours

#: the local faces of a tet opposite each vertex (as in :func:`flatfoot.mesh.heal.face_neighbours`)
_FACES = np.array([[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]])


@dataclass(frozen=True)
class Joint:
    """One opened joint: its faces by node id (in the articulated mesh)."""
    name: str
    proximal: str
    distal: str
    master_faces: np.ndarray  #: (m, 3) the proximal bone's articular face, normals out of the bone
    slave_faces: np.ndarray  #: (s, 3) the copies' faces (the tissue's side of the unzipped face)
    area_mm2: float  #: the master face's area
    n_cartilage_tets: int


def load_joints(path: str | Path | None = None) -> list[dict]:
    with open(path or paths.DATA / "anatomy" / "joints.csv", newline="") as fh:
        return list(csv.DictReader(fh))


def bone_faces(mesh: VolumeMesh) -> dict[str, np.ndarray]:
    """Per bone region: its faces against the soft tissue (k, 3), oriented out of the bone."""
    a, b, _, _ = face_neighbours(mesh.tets)
    reg = mesh.region
    soft = {i for i, m in enumerate(mesh.materials) if m == SOFT_TISSUE}
    out = {}
    for r, (name, mat) in enumerate(zip(mesh.regions, mesh.materials)):
        if mat != "bone":
            continue
        faces = []
        for own, other in ((a, b), (b, a)):
            pick = (reg[own] == r) & np.isin(reg[other], list(soft))
            t = mesh.tets[own[pick]]
            # the face of the bone's tet that its neighbour shares: the local face opposite the vertex not shared
            shared = (t[:, :, None] == mesh.tets[other[pick]][:, None, :]).any(axis=2)
            opposite = np.argmin(shared, axis=1)
            faces.append(t[np.arange(len(t))[:, None], _FACES[opposite]])
        out[name] = np.vstack(faces) if faces else np.zeros((0, 3), np.int64)
    return out


def _facing(x: np.ndarray, faces: np.ndarray, other: np.ndarray, max_gap_mm: float) -> np.ndarray:
    """The faces of ``faces`` (k, 3) facing the faces ``other`` across at most ``max_gap_mm`` (mask (k,))."""
    if not len(faces) or not len(other):
        return np.zeros(len(faces), bool)
    c, co = x[faces].mean(axis=1), x[other].mean(axis=1)
    n = np.cross(x[faces[:, 1]] - x[faces[:, 0]], x[faces[:, 2]] - x[faces[:, 0]])
    no = np.cross(x[other[:, 1]] - x[other[:, 0]], x[other[:, 2]] - x[other[:, 0]])
    n /= np.linalg.norm(n, axis=1)[:, None]
    no /= np.linalg.norm(no, axis=1)[:, None]
    d, j = cKDTree(co).query(c)
    towards = np.einsum("ij,ij->i", co[j] - c, n) > 0.5 * d
    return (d <= max_gap_mm) & towards & (np.einsum("ij,ij->i", n, no[j]) < -0.5)


def articulate(mesh: VolumeMesh, max_gap_mm: float = 3.0, min_area_mm2: float = 5.0,
               table: list[dict] | None = None, keep_rim: bool = False) -> tuple[VolumeMesh, list[Joint]]:
    """The mesh with the joints of ``table`` (default ``data/anatomy/joints.csv``) opened (module docstring), and
    the joints. A joint whose bones are missing or whose articular face is under ``min_area_mm2`` is left
    bonded. Raises :class:`VolumeMeshError` naming a bone that the opening left held by contact alone."""
    table = load_joints() if table is None else table
    faces = bone_faces(mesh)
    x = mesh.nodes_mm
    tets, region = mesh.tets.copy(), mesh.region.copy()
    regions, materials = list(mesh.regions), list(mesh.materials)
    nodes = [x]
    n_next = len(x)
    copy_of = np.full(len(x), -1, np.int64)  #: each opened node's copy
    joints = []
    bone_of = {name: r for r, name in enumerate(mesh.regions) if mesh.materials[r] == "bone"}
    for row in table:
        p, d = row["proximal"], row["distal"]
        if p not in bone_of or d not in bone_of:
            continue
        fp, fd = faces[p], faces[d]
        mp, md = _facing(x, fp, fd, max_gap_mm), _facing(x, fd, fp, max_gap_mm)
        master = fp[mp]
        area = float(0.5 * np.linalg.norm(np.cross(x[master[:, 1]] - x[master[:, 0]],
                                                   x[master[:, 2]] - x[master[:, 0]]), axis=1).sum())
        if area < min_area_mm2 or not md.any():
            continue
        # unzip: the master face's nodes off any other structure get a copy for the tissue side (with
        # keep_rim, its rim's nodes stay shared too: in a coarse mesh that leaves almost no face free)
        structure = np.array([m not in ("bone", SOFT_TISSUE, "cartilage") for m in materials])[region]
        other_bone = np.isin(region, list(bone_of.values())) & (region != bone_of[p])
        held = np.unique(tets[structure | other_bone])
        if keep_rim:
            held = np.r_[held, fp[~mp].ravel()]
        free = np.setdiff1d(np.unique(master), held)
        whole = np.isin(master, free).all(axis=1)
        if not whole.any():
            continue
        # the gap's tissue: soft tets with all four nodes near both articular faces
        xs = np.vstack(nodes)  # with the copies made so far (at their originals' places)
        near_p = cKDTree(x[np.unique(master)]).query(xs)[0] <= max_gap_mm
        near_d = cKDTree(x[np.unique(fd[md])]).query(xs)[0] <= max_gap_mm
        soft = np.isin(region, [i for i, m in enumerate(materials) if m == SOFT_TISSUE])
        gap = soft & (near_p[tets] & near_d[tets]).all(axis=1)
        regions.append(f"cartilage:{row['joint']}")
        materials.append("cartilage")
        region[gap] = len(regions) - 1
        new = free[copy_of[free] < 0]  # a node on two of the bone's faces is opened once, for the first
        copy_of[new] = n_next + np.arange(len(new))
        n_next += len(new)
        nodes.append(x[new])
        tissue = region != bone_of[p]
        t = tets[tissue]
        moved = np.isin(t, new)
        t[moved] = copy_of[t[moved]]
        tets[tissue] = t
        joints.append(Joint(row["joint"], p, d, master, copy_of[master[whole]], area, int(gap.sum())))
    out = replace(mesh, nodes_mm=np.vstack(nodes), tets=tets, region=region, regions=regions, materials=materials)
    _check_held(out, bone_of)
    return out, joints


def _check_held(mesh: VolumeMesh, bone_of: dict[str, int]) -> None:
    """Every bone still shares nodes with tissue beyond its joints (else a rigid-body mode is held by contact)."""
    for name, r in bone_of.items():
        own = np.unique(mesh.tets[mesh.region == r])
        others = np.unique(mesh.tets[mesh.region != r])
        if np.intersect1d(own, others).size < 3:
            raise VolumeMeshError(f"bone '{name}': opening its joints left it bonded to nothing (fewer than 3 "
                                  "shared nodes), so only contact would hold it; check data/anatomy/joints.csv "
                                  "and standing.joint_max_gap_mm")
