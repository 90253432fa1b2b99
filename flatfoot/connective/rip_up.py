"""Rip-up and re-place: a structure still missing lifts a placed ligament near it, is placed, and the lifted one is
placed again; kept only when both are clean, else undone exactly."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from flatfoot.connective.attachments import Obstacles
from flatfoot.connective.placement import _joint_site, _ladder, _Placer
from flatfoot.connective.structures import ConnectiveError, Structure
from flatfoot.patient import anatomy


def _rip_up(name: str, place, site: np.ndarray, bones: set | None, rows: dict, out: dict[str, Structure],
            placer: _Placer, obstacles: Obstacles, k: int, log=lambda msg: None):
    """Place the missing structure ``name`` (``place()``: its structure and why its earlier shapes failed, or
    ConnectiveError) by lifting one of the ``k`` placed ligaments (not interosseous plugs; with ``bones``, only those
    on one of them) whose centre lines pass nearest the points ``site``, nearest first, and placing the lifted one
    again after it (:func:`_ladder`, its row in ``rows``). The first swap where both are placed is kept:
    ``((new structure, why), (the lifted one placed again, why), the lifted one's shape before)``; None where no
    swap works, with ``out``, the obstacles and the used faces as they were. ``log`` is told each try's outcome."""
    tree = cKDTree(np.atleast_2d(site))
    near = sorted((float(tree.query(s.centreline)[0].min()), n) for n, s in out.items()
                  if s.kind == "ligament" and s.shape != "plug" and (bones is None or bones & set(s.bones)))

    def lift(what: str) -> Structure:
        s = out.pop(what)
        obstacles.remove(what)
        placer.release(s.patches)
        return s

    def put(s: Structure) -> None:  # the patches are committed already (first_clean) or again here
        out[s.name] = s
        obstacles.add(s.name, s.mesh, s.patch_ranges)
        placer.commit(s.patches)

    for _, other in near[:k]:
        old = lift(other)
        try:
            new = place()
        except ConnectiveError:
            put(old)
            log(f"{name}: no room with {other} lifted")
            continue
        put(new[0])
        try:
            again = _ladder(rows[other], placer)
        except ConnectiveError:
            lift(name)
            put(old)
            log(f"{name}: placed with {other} lifted, but {other} then finds no room")
            continue
        put(again[0])
        log(f"{name}: placed as a {new[0].shape} with {other} lifted ({old.shape}) and placed again as a "
            f"{again[0].shape}")
        return new, again, old.shape
    return None


def _rip_up_ligament(row, rows: dict, out: dict[str, Structure], placer: _Placer, obstacles: Obstacles, k: int,
                     log=lambda msg: None):
    """:func:`_rip_up` for the missing ligament ``row``: among the ligaments on its two bones, nearest its site on
    the joint (:func:`_joint_site`), placed by :func:`_ladder`."""
    a, b = row.bone_a, row.bone_b
    site = _joint_site(placer.bones[a].vertices, placer.bones[b].vertices,
                       anatomy.direction(placer.axes, row.side), placer.p.max_plug_gap_mm * placer.scale)
    return _rip_up(row.ligament, lambda: _ladder(row, placer), site, {a, b}, rows, out, placer, obstacles, k, log)
