"""Tendon pull forces F_tendon of eq. 3 as a nodal load vector.

Each tendon's force (paper Table II scaled to the subject's body weight:
:func:`flatfoot.patient.anatomy.scaled_tendon_forces`) is shared equally by its loading nodes and points along
its line of action.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class TendonLoad:
    name: str
    nodes: np.ndarray  #: loading node indices
    direction: np.ndarray  #: unit vector of the pull
    force_N: float


def tendon_load_vector(n_nodes: int, loads: list[TendonLoad]) -> np.ndarray:
    """F_tendon (3n,): each tendon's force split equally over its nodes, along its direction."""
    f = np.zeros((n_nodes, 3))
    for load in loads:
        nodes = np.asarray(load.nodes, dtype=np.int64)
        if len(nodes) == 0:
            raise ValueError(f"tendon '{load.name}' has no loading nodes")
        d = np.asarray(load.direction, dtype=float)
        d = d / np.linalg.norm(d)
        np.add.at(f, nodes, load.force_N / len(nodes) * d)
    return f.ravel()
