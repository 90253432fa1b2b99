"""The node sets the FE model needs: the fixed shank nodes at the cut, the plantar contact candidates with their
tributary areas, and each tendon's loading nodes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse

from flatfoot.mesh.containers import PLC, VolumeMesh, VolumeMeshError
from flatfoot.mesh.heal import face_neighbours


@dataclass(frozen=True)
class NodeSetParams:
    """Which nodes are fixed, contact candidates or tendon loading nodes (mm at the reference foot length)."""
    plantar_max_height_mm: float = 25.0  #: contact candidates lie at most this far above the lowest skin node
    plantar_min_cos: float = 0.3  #: and on outer faces facing the ground at least this much (−normal · up)
    on_cut_mm: float = 1e-6  #: distance from the shank cut plane within which a node is on a cap


def ground_facing(nodes: np.ndarray, faces: np.ndarray, up: np.ndarray, min_cos: float, max_height: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The outer faces ``faces`` ``(k, 3)`` (of ``nodes`` ``(n, 3)``) that face the ground (−n·up ≥ ``min_cos``) and
    lie within ``max_height`` above the lowest of their nodes along ``up`` (unit): their mask ``(k,)``, and each
    node's tributary area ``(n,)``: a third of each such face's area projected onto the ground plane (in the
    square of the nodes' unit) — the contact candidates of the sole, or of any body on the ground."""
    X = nodes[faces]
    cross = np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0])
    area = 0.5 * np.linalg.norm(cross, axis=1)
    facing = -(cross @ up) / np.maximum(2 * area, 1e-300)
    low = (nodes[np.unique(faces)] @ up).min()
    selected = (facing >= min_cos) & ((X @ up).max(axis=1) - low <= max_height)
    tributary = np.zeros(len(nodes))
    np.add.at(tributary, faces[selected].ravel(), np.repeat(area[selected] * facing[selected] / 3.0, 3))
    return selected, tributary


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
    plantar, tributary = ground_facing(mesh.nodes_mm, bnd[:, 1:], up, p.plantar_min_cos,
                                       p.plantar_max_height_mm * scale)
    sets["plantar"] = np.unique(bnd[plantar, 1:])
    mesh.plantar_area_mm2 = tributary[sets["plantar"]]
    for name, ids in tendon_vertices.items():
        if name not in plc.vertex_of:
            raise VolumeMeshError(f"tendon '{name}': no such surface in the mesh")
        sets[f"tendon:{name}"] = np.unique(plc.vertex_of[name][np.asarray(ids, dtype=np.int64)])
    mesh.node_sets = sets


def plantar_faces(mesh: VolumeMesh, neighbours=None) -> np.ndarray:
    """The outer faces ``(k, 3)`` whose three nodes are all contact candidates, as indices into
    ``mesh.node_sets["plantar"]``: the sole's triangles, over which a nodal field (pressure) is drawn."""
    plantar = mesh.node_sets["plantar"]
    *_, bnd = neighbours or face_neighbours(mesh.tets)
    local = np.full(len(mesh.nodes_mm), -1)
    local[plantar] = np.arange(len(plantar))
    tri = local[bnd[:, 1:]]
    return tri[(tri >= 0).all(axis=1)]


def shared_nodes(mesh: VolumeMesh) -> np.ndarray:
    """(r, r) number of nodes each pair of regions shares (the diagonal: each region's own node count)."""
    n_regions = len(mesh.regions)
    pairs = np.unique(np.c_[mesh.tets.ravel(), np.repeat(mesh.region, 4)], axis=0)
    B = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(mesh.nodes_mm), n_regions))
    return (B.T @ B).toarray().astype(int)
