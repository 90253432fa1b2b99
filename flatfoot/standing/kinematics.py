"""Bone and joint kinematics of a standing state: each bone's small rotation fitted to its nodes' displacement,
the rotation of one bone relative to another across a joint, and the navicular's drop.

A bone is stiff (Table I: E = 7.3 GPa) against everything around it, so its nodes move nearly rigidly:
u_i ≈ t + θ × (X_i − c) with c the nodes' centroid. The least-squares (t, θ) over the bone's nodes is its
translation and small rotation (rad); a joint's rotation is |θ_distal − θ_proximal| (deg). SI inside; degrees and
mm in the figures.
"""

from __future__ import annotations

import numpy as np

from flatfoot.geometry.rigid import small_rigid_motion
from flatfoot.mesh.volume import VolumeMesh

#: the joints whose rotations chapters 5 and 7 report: (key, proximal bone, distal bone)
REPORTED = (("subtalar", "talus", "calcaneus"), ("talonavicular", "talus", "navicular"),
            ("calcaneocuboid", "calcaneus", "cuboid"), ("first_tmt", "medial_cuneiform", "metatarsal_1"),
            ("talocrural", "tibia", "talus"))


def bone_motion(mesh: VolumeMesh, u: np.ndarray, bone: str) -> tuple[np.ndarray, np.ndarray]:
    """(t (3,) m, θ (3,) rad): the rigid motion fitted to the displacement ``u`` (3n,) of the bone's nodes."""
    nodes = np.unique(mesh.tets[mesh.region == mesh.regions.index(bone)])
    return small_rigid_motion(mesh.nodes_m[nodes], u.reshape(-1, 3)[nodes])


def joint_rotation_deg(mesh: VolumeMesh, u: np.ndarray, proximal: str, distal: str) -> float:
    """|θ_distal − θ_proximal| (deg)."""
    return float(np.degrees(np.linalg.norm(bone_motion(mesh, u, distal)[1] - bone_motion(mesh, u, proximal)[1])))


def navicular_drop_mm(mesh: VolumeMesh, u: np.ndarray, up: np.ndarray) -> float:
    """How far the navicular's lowest node sinks along ``up`` under ``u`` (mm; > 0: down)."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    nodes = np.unique(mesh.tets[mesh.region == mesh.regions.index("navicular")])
    low = nodes[np.argmin(mesh.nodes_m[nodes] @ up)]
    return float(-(u.reshape(-1, 3)[low] @ up) * 1e3)


def figures(mesh: VolumeMesh, u: np.ndarray, up: np.ndarray, prefix: str = "articulated_") -> dict:
    """The reported joints' rotations and the navicular drop under their summary names (bones the mesh lacks
    are left out)."""
    out = {f"{prefix}{key}_rotation_deg": joint_rotation_deg(mesh, u, a, b)
           for key, a, b in REPORTED if a in mesh.regions and b in mesh.regions}
    if "navicular" in mesh.regions:
        out[f"{prefix}navicular_drop_mm"] = navicular_drop_mm(mesh, u, up)
    return out
