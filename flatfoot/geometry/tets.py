"""Tetrahedra: signed volumes and the test for inverted or flat elements, shared by the mesher and the FE assembly."""

from __future__ import annotations

import numpy as np


def tet_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volume ``(m,)`` of each tet ``(m, 4)`` of ``nodes`` ``(n, 3)``: (d_1 × d_2) · d_3 / 6 with
    d_k = x_k − x_0, in the cube of the nodes' unit (mm³ for mesh nodes); positive for positively oriented tets."""
    X = nodes[tets]
    return np.einsum("ij,ij->i", np.cross(X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]), X[:, 3] - X[:, 0]) / 6.0


def degenerate(nodes: np.ndarray, tets: np.ndarray, det: np.ndarray | None = None, rel: float = 1e-12) -> np.ndarray:
    """Tets that are inverted or flat: 6V ≤ ``rel`` × (largest corner offset)³ — scale-free, so the same in mm and
    in m. ``det`` (6V per tet) may be given when already computed."""
    X = nodes[tets]
    if det is None:
        det = np.einsum("ij,ij->i", X[:, 1] - X[:, 0], np.cross(X[:, 2] - X[:, 0], X[:, 3] - X[:, 0]))
    return det <= rel * np.max(np.abs(X - X[:, :1]), axis=(1, 2)) ** 3
