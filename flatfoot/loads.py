"""Tendon pull forces (F_tendon of eq. 3): paper Table II scaled to the subject's body weight.

Table II gives mid-stance tendon forces for a 683 N body weight (``data/anatomy/tendons.csv``); the
paper scales them to its 62 kg subject. Each tendon's force is shared equally by its loading nodes
and points along its line of action.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import paths

#: Body weight of Table II's source (N).
TABLE_II_BODY_WEIGHT_N = 683.0


def table_ii(path: str | Path | None = None) -> dict[str, float]:
    """Tendon → force (N) at 683 N body weight."""
    path = Path(path or paths.DATA / "anatomy" / "tendons.csv")
    with open(path, newline="") as fh:
        return {r["tendon"]: float(r["force_at_683N_N"]) for r in csv.DictReader(fh)}


def scaled_tendon_forces(body_weight_N: float, share: float = 1.0) -> dict[str, float]:
    """Table II forces × (share · body weight / 683 N); ``share`` = 1 (paper: the whole body weight on one
    foot) or 0.5 (half the body weight per foot)."""
    if body_weight_N <= 0 or not 0 < share <= 1:
        raise ValueError(f"body weight must be positive and share in (0, 1], got {body_weight_N}, {share}")
    scale = share * body_weight_N / TABLE_II_BODY_WEIGHT_N
    return {name: force * scale for name, force in table_ii().items()}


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
