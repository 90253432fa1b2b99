"""The rigid ground block and penalty contact of the plantar nodes (paper eq. 4).

The ground is a rigid block with one degree of freedom, its height z_g along the ground normal n,
pushed towards the foot by a constant force (body weight). A candidate plantar node i at position
x_i penetrates by δ_i = max(0, z_g − n·x_i) and receives the penalty force F_i = k_i δ_i along n; the
block receives −Σ F_i. No gravity, as in the paper.

Two forms of k_i:

* ``paper`` (eq. 4): k_i = p_coef · E_tissue, the same for every node. In SI units — E_tissue in Pa,
  δ in m, F in N — this is 0.1 × 2.49 MPa = 2.49e5 N/m per node. p_coef · E has units of Pa, so eq. 4
  implicitly multiplies by a unit area (1 m²): the value of p_coef depends on the unit system. In
  mm–N–MPa units the same p_coef would give 0.249 N/mm = 249 N/m, 1000× softer. The Hirai-lab code
  and this package use SI, so p_coef = 0.1 means 2.49e5 N/m per node.
* ``area``: a pressure-penetration law p = k_p δ (Pa/m) with force p × tributary area A_i, so
  k_i = k_p A_i; this makes the result independent of the plantar mesh density.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Ground:
    force_N: float  #: constant push of the block towards the foot (body weight)
    mass_kg: float = 1.0  #: the block's mass: a numerical parameter (the paper gives none)
    height_m: float | None = None  #: initial surface height along ``normal``; None: touching the lowest node
    normal: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))

    def __post_init__(self):
        self.normal = np.asarray(self.normal, dtype=float) / np.linalg.norm(self.normal)
        if self.mass_kg <= 0:
            raise ValueError(f"ground mass must be positive, got {self.mass_kg} kg")


@dataclass
class PenaltyContact:
    nodes: np.ndarray  #: candidate node indices (plantar skin nodes)
    k_N_per_m: np.ndarray  #: penalty stiffness per candidate node

    def __post_init__(self):
        self.nodes = np.asarray(self.nodes, dtype=np.int64)
        self.k_N_per_m = np.broadcast_to(np.asarray(self.k_N_per_m, dtype=float), self.nodes.shape).copy()
        if (self.k_N_per_m <= 0).any():
            raise ValueError("penalty stiffness must be positive at every candidate node")


def paper_penalty(nodes: np.ndarray, p_coef: float = 0.1, E_tissue_Pa: float = 2.49e6) -> PenaltyContact:
    """Eq. 4 in SI: k = p_coef · E_tissue (N/m) at every candidate node."""
    return PenaltyContact(nodes, np.full(len(nodes), p_coef * E_tissue_Pa))


def area_penalty(nodes: np.ndarray, areas_m2: np.ndarray, k_pressure_Pa_per_m: float) -> PenaltyContact:
    """Pressure = k_p δ; force = pressure × tributary area, so k_i = k_p A_i (N/m)."""
    areas_m2 = np.asarray(areas_m2, dtype=float)
    if areas_m2.shape != np.shape(nodes) or (areas_m2 <= 0).any():
        raise ValueError("one positive tributary area per candidate node is needed for the area form")
    return PenaltyContact(nodes, k_pressure_Pa_per_m * areas_m2)


def penetration(heights_m: np.ndarray, ground_height_m: float) -> np.ndarray:
    """δ = max(0, z_g − x) per node (m)."""
    return np.maximum(0.0, ground_height_m - np.asarray(heights_m))


def solve_penalty(c: np.ndarray, k: np.ndarray, H: np.ndarray, active: np.ndarray | None = None,
                  max_iter: int = 100) -> tuple[np.ndarray, np.ndarray, int]:
    """Solve f = k ⊙ max(0, c − H f) for the contact forces f by active-set (semi-smooth Newton) iteration.

    ``H`` (symmetric positive semi-definite) is how the penetrations respond to the contact forces
    (compliance of the body plus the ground block); ``c`` the penetrations with no contact force.
    Returns (f, active set, iterations). The active set starts from ``active`` (the previous step's).
    """
    n = len(c)
    active = (c > 0) if active is None else active.copy()
    f = np.zeros(n)
    for it in range(1, max_iter + 1):
        f[:] = 0.0
        idx = np.flatnonzero(active)
        if len(idx):
            A = H[np.ix_(idx, idx)]
            A[np.diag_indices_from(A)] += 1.0 / k[idx]
            f[idx] = np.linalg.solve(A, c[idx])
        delta = c - H @ f
        new = delta > 0
        if np.array_equal(new, active):
            return f, active, it
        active = new
    raise RuntimeError(f"contact active set did not settle in {max_iter} iterations "
                       f"({int(active.sum())} of {n} nodes active); reduce the time step or the penalty")
