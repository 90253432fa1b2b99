"""Surface simplification toward a node budget (paper §II.A: MeshLab), with pymeshlab's quadric edge collapse."""

from __future__ import annotations

import multiprocessing as mp
from concurrent.futures import ProcessPoolExecutor

import numpy as np
import trimesh

from flatfoot.geometry import intersect
from flatfoot.interfaces import pymeshlab as vcg


def decimate(mesh: trimesh.Trimesh, target_vertices: int) -> trimesh.Trimesh:
    """Quadric edge collapse to about ``target_vertices``, keeping topology and boundaries, no new holes."""
    if target_vertices >= len(mesh.vertices):
        return mesh.copy()
    closed = mesh.is_watertight
    target_faces = int(2 * target_vertices - 4) if closed else int(2 * target_vertices)
    out = vcg.quadric_decimate(mesh, target_faces)
    out.remove_unreferenced_vertices()
    return out


def restore_volume(mesh: trimesh.Trimesh, volume: float, rounds: int = 3,
                   weight: np.ndarray | None = None) -> trimesh.Trimesh:
    """Offset a closed surface along its vertex normals by the uniform distance that gives it ``volume``.

    Quadric edge collapse replaces curved patches by chords, so a simplified convex bone encloses less
    than its source (up to 10 % for a 60-node toe). A uniform normal offset δ ≈ ΔV / area undoes that
    bias without changing the shape; a few rounds absorb the curvature term.

    ``weight`` (per vertex, 0–1, optional) scales the offset: vertices of weight 0 stay where they are, and
    δ ≈ ΔV / Σ wᵢ Aᵢ over the vertex areas Aᵢ (a third of the adjacent faces' areas).
    """
    out = mesh.copy()
    w = np.ones(len(mesh.vertices)) if weight is None else np.asarray(weight, dtype=float)
    for _ in range(rounds):
        vertex_area = np.bincount(out.faces.ravel(), np.repeat(out.area_faces / 3, 3), len(out.vertices))
        active = float(w @ vertex_area)
        if active <= 0:
            break
        delta = (volume - out.volume) / active
        if abs(delta) < 1e-9:
            break
        out = trimesh.Trimesh(out.vertices + delta * w[:, None] * out.vertex_normals, out.faces, process=False)
    return out


def hausdorff_mm(a: trimesh.Trimesh, b: trimesh.Trimesh, seed: int = 0) -> float:
    """Symmetric Hausdorff distance between two surfaces (mm), sampled on vertices, edges and faces.

    The face samples are drawn here with a seeded generator (area-weighted, as MeshLab's Monte Carlo sampling),
    because MeshLab's own face sampling draws from one generator per process that earlier calls have moved on: the
    same pair of surfaces then gave distances differing in the third digit, depending on what ran before.
    """
    samplenum = max(len(a.faces), len(b.faces)) * 4
    clouds = [trimesh.sample.sample_surface(m, samplenum, seed=seed)[0] for m in (a, b)]
    return vcg.hausdorff_sampled_mm(a, b, clouds[0], clouds[1], samplenum)


#: Fewest nodes a simplified surface keeps.
MIN_VERTICES = 60


def node_budget(meshes: dict[str, trimesh.Trimesh], total_vertices: int, min_vertices: int = MIN_VERTICES,
                weights: dict[str, float] | None = None, floors: dict[str, int] | None = None) -> dict[str, int]:
    """Split a total surface-node budget over the surfaces in proportion to weighted area (≥ ``min_vertices``).

    ``weights`` lowers the node density of smooth surfaces (the skin) in favour of the curved bones.
    Surfaces whose share falls below ``min_vertices`` get the minimum and the others share the rest,
    so the total stays on budget. ``floors`` then raises some surfaces to a least number of nodes (bones that carry
    many attachment patches) on top of the budget: the others keep their shares.
    """
    weights = weights or {}
    area = {n: m.area * weights.get(n, 1.0) for n, m in meshes.items()}
    floor: set[str] = set()
    while True:
        left = total_vertices - min_vertices * len(floor)
        free_area = sum(a for n, a in area.items() if n not in floor)
        share = {n: left * a / free_area for n, a in area.items() if n not in floor}
        low = {n for n, v in share.items() if v < min_vertices}
        if not low:
            break
        floor |= low
    budget = {n: min_vertices if n in floor else int(round(share[n])) for n in area}
    return {n: max(v, int((floors or {}).get(n, 0))) for n, v in budget.items()}


def _simplified(name: str, mesh: trimesh.Trimesh, target: int, fix=None) -> tuple[trimesh.Trimesh, bool]:
    """:func:`decimate` to ``target`` nodes; a closed surface keeps its volume (:func:`restore_volume`); then ``fix``
    (see :func:`decimate_within`). Returns the surface and whether it is usable."""
    out = decimate(mesh, target)
    if mesh.is_watertight and len(out.vertices) < len(mesh.vertices):
        out = restore_volume(out, mesh.volume)
    if fix is not None:
        fixed = fix(name, out)
        return (out, False) if fixed is None else (fixed, True)
    return out, True


def _first_pass(name: str, mesh: trimesh.Trimesh, target: int, fix=None) -> tuple[trimesh.Trimesh, bool, float]:
    """:func:`_simplified` and its Hausdorff distance from ``mesh`` (one surface, for a worker process)."""
    out, usable = _simplified(name, mesh, target, fix)
    return out, usable, hausdorff_mm(mesh, out)


def decimate_within(meshes: dict[str, trimesh.Trimesh], budget: dict[str, int], max_hausdorff_mm: float,
                    donor: str | None = None, grow: float = 1.3, max_rounds: int = 4,
                    fix=None, workers: int = 1, min_parallel_faces: int = 100_000
                    ) -> tuple[dict[str, trimesh.Trimesh], dict[str, int], dict[str, float]]:
    """:func:`decimate` every surface to its budget, then give more nodes to the surfaces that need them.

    ``fix(name, mesh)`` returns the simplified surface made usable (e.g. with self-intersections cut out
    and re-closed) or None when it cannot be; such a surface is redone with ``grow``
    × more nodes, and so is one whose faces cross another's (the donor's aside; exact test, issue 39: the
    posed morph's cuboid and lateral cuneiform, apart after the joint-gap carving, crossed in 2 + 2 faces after
    their simplification at the ci profile, which the vertex-moving gap repair after it does not see), and one
    farther than ``max_hausdorff_mm`` from its source — the latter only while
    the ``donor`` surface (the smooth skin), which gives up the extra nodes so the total stays on budget,
    itself stays within ``max_hausdorff_mm``. Up to ``max_rounds`` rounds. Closed surfaces keep their
    volume (:func:`restore_volume`). Returns the surfaces, the per-surface budgets and the Hausdorff
    distances (mm).

    ``workers`` > 1: the first pass (every surface to its budget, and its distance) runs in that many processes;
    each surface is simplified on its own, so the result is the one-process result (``fix`` must then be a
    module-level function). Only for at least ``min_parallel_faces`` faces in all: starting the processes takes
    2–3 s, which the phantom's 43k faces (1.4 s in one process) do not repay; the default foot's 200k faces on the
    ci profile went from 10 s to 8 s, and on the paper profile from 23 s to 12 s.
    """
    budget = dict(budget)

    def simplified(name, target):
        return _simplified(name, meshes[name], target, fix)

    if workers > 1 and len(meshes) > 1 and sum(len(m.faces) for m in meshes.values()) >= min_parallel_faces:

        names = sorted(meshes, key=lambda n: -len(meshes[n].faces))  # largest first: the last to finish is small
        with ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn")) as pool:
            first = dict(zip(names, pool.map(_first_pass, names, [meshes[n] for n in names],
                                             [budget[n] for n in names], [fix] * len(names))))
    else:  # any order gives the same distances: hausdorff_mm draws its face samples from its own seed
        first = {n: _first_pass(n, meshes[n], budget[n], fix) for n in meshes}
    out = {n: first[n][0] for n in meshes}
    usable = {n: first[n][1] for n in meshes}
    dist = {n: first[n][2] for n in meshes}
    for _ in range(max_rounds):
        can_grow = [n for n in meshes if n != donor and len(out[n].vertices) < len(meshes[n].vertices)]
        crossed = crossing_neighbours({n: m for n, m in out.items() if n != donor})
        must = [n for n in can_grow if not usable[n] or n in crossed]
        coarse = [n for n in can_grow if n not in must and dist[n] > max_hausdorff_mm]
        donated = None
        for redo in (must + coarse, must):
            if not redo:
                continue
            extra = sum(int(round(budget[n] * grow)) - budget[n] for n in redo)
            if donor is None:
                donated = (redo, None)
                break
            smaller = max(MIN_VERTICES, budget[donor] - extra)
            trial, _ = simplified(donor, smaller)
            trial_dist = hausdorff_mm(meshes[donor], trial)
            if trial_dist <= max_hausdorff_mm or redo == must:
                donated = (redo, (smaller, trial, trial_dist))
                break
        if donated is None:
            break
        redo, gift = donated
        for n in redo:
            budget[n] = int(round(budget[n] * grow))
            out[n], usable[n] = simplified(n, budget[n])
            dist[n] = hausdorff_mm(meshes[n], out[n])
        if gift is not None:
            budget[donor], out[donor], dist[donor] = gift
    return out, budget, dist


def crossing_neighbours(meshes: dict[str, trimesh.Trimesh]) -> set[str]:
    """The surfaces with a face that crosses a face of another of ``meshes`` (exact test, pairs whose bounding boxes
    meet)."""
    names = list(meshes)
    out: set[str] = set()
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            if intersect.boxes_overlap(meshes[a], meshes[b]) and intersect.crossing_faces(meshes[a], [meshes[b]]):
                out |= {a, b}
    return out
