"""The rigid motion that fits a displacement field best: a bone's translation and small rotation."""

from __future__ import annotations

import numpy as np


def small_rigid_motion(points: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(t (3,), θ (3,) rad): the least-squares u_i ≈ t + θ × (X_i − c) over ``points`` (k, 3) and their
    displacements ``u`` (k, 3), c the points' centroid. With the translation eliminated (centred), θ solves
    Σ (|d|² I − d dᵀ) θ = Σ d × (u − ū), d = X − c. Any length unit, as given."""
    d = points - points.mean(axis=0)
    U = np.asarray(u, float)
    A = (d ** 2).sum() * np.eye(3) - d.T @ d
    return U.mean(axis=0), np.linalg.solve(A, np.cross(d, U - U.mean(axis=0)).sum(axis=0))
