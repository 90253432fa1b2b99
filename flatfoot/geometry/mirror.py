"""The mirror x → −x, which turns a left foot into the right foot the pipeline builds (``flatfoot.patient.folder``)
and turns what leaves the pipeline — the ParaView files, the FEBio file — back into the patient's own frame.

A reflection reverses orientation: a tet, triangle, quad or hex whose corners are mirrored keeps its positive
volume (or its outward normal) only with its corners' order reversed as well, which :func:`cells` does. Mirroring
is a change of sign, exact in floating point, so a mirrored file mirrored again is the original to the last bit.
"""

from __future__ import annotations

import numpy as np

#: x → −x
MIRROR_X = np.array([-1.0, 1.0, 1.0])
#: per cell type: the corner order that keeps a mirrored cell positively oriented
_REVERSED = {"tet4": [0, 2, 1, 3], "tri3": [2, 1, 0], "quad4": [0, 3, 2, 1], "hex8": [0, 3, 2, 1, 4, 7, 6, 5]}


def points(xyz: np.ndarray, on: bool = True) -> np.ndarray:
    """Points or vectors (..., 3) mirrored x → −x (a copy; ``on`` false: unchanged)."""
    xyz = np.asarray(xyz, float)
    return xyz * MIRROR_X if on else xyz


def cells(conn: np.ndarray, kind: str, on: bool = True) -> np.ndarray:
    """Cell connectivity (k, corners) of ``kind`` ('tet4', 'tri3', 'quad4', 'hex8') in the order that keeps the
    cells positively oriented after their corners are mirrored (``on`` false: unchanged)."""
    conn = np.asarray(conn)
    if kind not in _REVERSED:
        raise ValueError(f"cell type {kind!r}: one of {', '.join(_REVERSED)}")
    return conn[..., _REVERSED[kind]] if on else conn
