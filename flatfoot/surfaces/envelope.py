"""A soft-tissue envelope generated around the bones when a patient folder has no skin (issue 3, item 6).

The bones are first closed morphologically with a ball of radius R (dilated by R, then eroded by R),
which bridges joint spaces, the gaps between the metatarsals and part of the plantar arch as soft
tissue does. The envelope is the level set {d_C(x) ≤ t(x)} of the signed distance d_C to that closed
shape against a tissue thickness t that varies over the foot: a uniform layer everywhere,
thicker around the shank, and plantar fat pads under the calcaneal tuberosity and under the metatarsal
heads. The pads thicken the tissue only *below* the bone: their weight is the squared cosine between
the downward direction and the direction from the nearest bone point, so the heel is not also padded
sideways. Thicknesses are read from ``data/anatomy/soft_tissue.csv``, with their sources.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import trimesh

from flatfoot.geometry import levelset, proximity
from flatfoot.io import paths
from flatfoot.patient import bones as canon
from flatfoot.patient import frame
from flatfoot.patient.frame import FootAxes


def tissue_table(path: Path | None = None) -> dict[str, float]:
    """Region → soft-tissue thickness (mm)."""
    with open(path or paths.DATA / "anatomy" / "soft_tissue.csv", newline="") as fh:
        return {r["region"]: float(r["thickness_mm"]) for r in csv.DictReader(fh)}


def generate_envelope(bones: dict[str, trimesh.Trimesh], axes: FootAxes, top_mm: float,
                      spacing_mm: float = 2.0, thickness: dict[str, float] | None = None,
                      pad_width_mm: float = 15.0) -> trimesh.Trimesh:
    """A closed, smooth soft-tissue surface around ``bones``, up to ``top_mm`` above the lowest bone point.

    ``pad_width_mm`` is the radius over which a fat pad fades out in the plantar plane.
    """
    t = dict(thickness or tissue_table())
    R = t.pop("closing_radius")
    t_max = max(t.values())
    floor = float(min(axes.heights(m.vertices).min() for m in bones.values()))
    keep = {n: m for n, m in bones.items() if axes.heights(m.vertices).min() < floor + top_mm}
    pts = np.vstack([m.vertices[axes.heights(m.vertices) <= floor + top_mm] for m in keep.values()])
    pad = R + t_max + 3 * spacing_mm
    origin = pts.min(axis=0) - pad
    dims = np.ceil((pts.max(axis=0) + pad - origin) / spacing_mm).astype(int) + 1
    shape = tuple(int(x) for x in dims)
    inside = np.zeros(shape, dtype=bool)
    for m in keep.values():
        inside |= proximity.grid_inside(m, origin, spacing_mm, dims)
    inside = inside.ravel()
    P = levelset.grid_points(origin, spacing_mm, dims).reshape(-1, 3)
    hi = origin + spacing_mm * (dims - 1)
    # distance to the bones, and which bone is nearest (for the shank layer and the pads)
    samples = [levelset.surface_tree(m, origin, hi, spacing_mm / 2).data for m in keep.values()]
    owner_of = np.repeat(np.arange(len(samples)), [len(x) for x in samples])
    all_samples = np.vstack(samples)
    d0, i0 = levelset.nearest(all_samples, P, R + t_max + 2 * spacing_mm)  # every envelope point has a bone
    # closing: dilate by R (A = {d0 ≤ R}), then erode by R using the distance to A's boundary
    dilated = levelset.closed_level_set((R - np.where(inside, -d0, d0)).reshape(shape), origin, spacing_mm)
    in_A = inside | (d0 <= R)
    dA, _ = levelset.nearest(levelset.surface_samples(dilated, spacing_mm / 2), P, R + t_max + 2 * spacing_mm)
    sd_closed = np.where(in_A, R - dA, R + dA)  # signed distance to the closed bones (negative inside)
    # tissue thickness: uniform layer, thicker around the shank, pads below the calcaneus and the MT heads
    names = list(keep)
    owner = np.where(i0 >= 0, owner_of[np.maximum(i0, 0)], -1)
    nearest = np.where((i0 >= 0)[:, None], all_samples[np.maximum(i0, 0)], P)
    near_d = np.maximum(np.linalg.norm(nearest - P, axis=1), 1e-9)
    shank = np.isin(owner, [names.index(n) for n in canon.SHANK if n in names])
    down = np.where(i0 >= 0, np.clip(((nearest - P) @ axes.up) / near_d, 0.0, 1.0) ** 2, 0.0)
    s = axes.lengths(P)
    m_ = (P - axes.origin) @ axes.medial
    s_tuber = axes.lengths(bones["calcaneus"].vertices).mean()  # the heel pad covers the calcaneus behind its centroid
    heel = 1.0 / (1.0 + np.exp((s - s_tuber) / (pad_width_mm / 4)))
    heads = frame.metatarsal_heads(axes, bones)
    hs, hm = axes.lengths(heads), (heads - axes.origin) @ axes.medial
    met = np.exp(-((s[:, None] - hs) ** 2 + (m_[:, None] - hm) ** 2) / (2 * pad_width_mm**2)).max(axis=1)
    general = np.where(shank, t["shank"], t["general"])
    thick = general + down * (np.maximum(t["heel_pad"] - general, 0) * heel
                              + np.maximum(t["metatarsal_pad"] - general, 0) * met * (1 - heel))
    field = np.minimum(thick - sd_closed, top_mm - (axes.heights(P) - floor))  # flat top at top_mm
    mesh = levelset.closed_level_set(field.reshape(shape), origin, spacing_mm)
    if mesh is None:
        raise ValueError("envelope: the level set is empty or not closed")
    parts = mesh.split(only_watertight=True)
    return max(parts, key=lambda p: p.volume) if len(parts) > 1 else mesh

