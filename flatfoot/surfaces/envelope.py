"""A soft-tissue envelope generated around the bones when a patient folder has no skin (issue 3, item 6).

The bones are first closed morphologically with a ball of radius R (dilated by R, then eroded by R),
which bridges joint spaces, the gaps between the metatarsals and part of the plantar arch as soft
tissue does. The envelope is the level set {d_C(x) ≤ t(x)} of the signed distance d_C to that closed
shape against a tissue thickness t that varies over the foot: a uniform layer everywhere,
thicker around the shank, and plantar fat pads under the calcaneal tuberosity and under the metatarsal
heads. The pads thicken the tissue only *below* the bone: their weight is the squared cosine between
the downward direction and the direction from the nearest bone point, so the heel is not also padded
sideways. Thicknesses are read from ``data/anatomy/soft_tissue.csv``, with their sources. The envelope also
encloses a tube around the course of each tendon and fascia band (:mod:`flatfoot.surfaces.corridors`), of the
structure's half-size plus the general layer, so that chapter 2 finds them room inside the skin as a real skin
gives it. The tubes join the bones' layer by a smooth maximum, and the field is smoothed over one grid cell before
its level set is taken: a sharp crease is where the simplified skin folds into itself.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage

from flatfoot.geometry import levelset, proximity
from flatfoot.io import paths
from flatfoot.patient import bones as canon
from flatfoot.patient import frame
from flatfoot.patient.frame import FootAxes
from flatfoot.surfaces import corridors
from flatfoot.surfaces.corridors import Course


def tissue_table(path: Path | None = None) -> dict[str, float]:
    """Region → soft-tissue thickness (mm)."""
    with open(path or paths.DATA / "anatomy" / "soft_tissue.csv", newline="") as fh:
        return {r["region"]: float(r["thickness_mm"]) for r in csv.DictReader(fh)}


def generate_envelope(bones: dict[str, trimesh.Trimesh], axes: FootAxes, top_mm: float,
                      spacing_mm: float = 2.0, thickness: dict[str, float] | None = None,
                      pad_width_mm: float = 15.0, courses: list[Course] = (),
                      margin_mm: float = 0.0) -> trimesh.Trimesh:
    """A closed, smooth soft-tissue surface around ``bones``, up to ``top_mm`` above the lowest bone point.

    ``pad_width_mm`` is the radius over which a fat pad fades out in the plantar plane. ``courses``: structures
    the envelope encloses with the general layer around their half-size (a tendon's continued up past the top and
    joined to the shank, :func:`flatfoot.surfaces.corridors.points`). ``margin_mm``: what the surface may lose
    after it is made (chapter 1's simplification, at most its Hausdorff bound), added to every thickness and to the
    tubes' radius, so the simplified skin keeps the table's layers; the smoothing's pull on a tube (:func:`_around`)
    is added too.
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
    # the envelope's level set lies within max(R, t_max + margin - R) of A's boundary; beyond that plus the
    # smoothing's reach (4σ, σ = one cell) only the sign of the field counts, which a capped distance keeps (the
    # distances to 20 mm took 12 s on the default foot's grid, to R + t_max = 34 mm 30 s)
    cap_A = max(R, t_max + margin_mm - R) + 4 * spacing_mm
    dA, _ = levelset.nearest(levelset.surface_samples(dilated, spacing_mm / 2), P, cap_A)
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
    around = _around(courses, bones, P, axes, floor + top_mm + spacing_mm, t["general"], spacing_mm / 4,
                     margin_mm, spacing_mm)
    field = smooth_max(thick + margin_mm - sd_closed, around, t["general"])
    # smoothed over a grid cell: what creases remain between near-parallel tubes (the sole's) are rounded too
    field = ndimage.gaussian_filter(field.reshape(shape), 1.0).ravel()
    field = np.minimum(field, top_mm - (axes.heights(P) - floor))  # flat top at top_mm
    mesh = levelset.closed_level_set(field.reshape(shape), origin, spacing_mm)
    if mesh is None:
        raise ValueError("envelope: the level set is empty or not closed")
    parts = mesh.split(only_watertight=True)
    return max(parts, key=lambda p: p.volume) if len(parts) > 1 else mesh


def _around(courses: list[Course], bones: dict[str, trimesh.Trimesh], P: np.ndarray, axes: FootAxes, top: float,
            layer_mm: float, step_mm: float, margin_mm: float = 0.0, sigma_mm: float = 0.0) -> np.ndarray:
    """The level-set field (n,) of the union of the tubes of radius half-size + ``layer_mm`` around the points of
    ``courses`` (:func:`flatfoot.surfaces.corridors.points`) and of the thinnest tendon's around the leg's section
    between the tendons (:func:`flatfoot.surfaces.corridors.rims`); positive inside, −inf far from all. Each radius
    R is widened by ``margin_mm`` and by σ²/2R, how far a Gaussian smoothing of width ``sigma_mm`` pulls a
    cylinder's level set in (its distance field's Laplacian is 1/R)."""
    out = np.full(len(P), -np.inf)
    tendons = [c for c in courses if c.to_shank]
    groups = [(corridors.points(c, bones, axes, top, step_mm), c.radius_mm) for c in courses]
    if tendons:
        groups.append((corridors.rims(tendons, bones, axes, top, step_mm, 4 * step_mm),
                       min(c.radius_mm for c in tendons)))
    for pts, radius in groups:
        if not len(pts):
            continue
        R = radius + layer_mm
        R += margin_mm + sigma_mm**2 / (2 * R)
        near = np.all((P >= pts.min(axis=0) - R) & (P <= pts.max(axis=0) + R), axis=1)
        d, _ = levelset.nearest(pts, P[near], 2 * R)
        out[near] = smooth_max(out[near], R - d, layer_mm)
    return out


def smooth_max(a: np.ndarray, b: np.ndarray, k: float) -> np.ndarray:
    """The union of two level sets (positive inside) with the crease where they meet rounded over about ``k``
    (mm): max(a, b) + ⟨k − |a − b|⟩² / 4k, the polynomial smooth maximum (equal to max where |a − b| ≥ k). A sharp
    crease between two tubes, or a tube and the bones' layer, is where a simplified skin folds."""
    with np.errstate(invalid="ignore"):
        h = np.maximum(k - np.abs(a - b), 0.0)
    return np.maximum(a, b) + np.nan_to_num(h) ** 2 / (4 * k)
