"""Plantar pressure as clinicians read it (paper §IV, Fig. 4; tooling.md §5).

The solver gives a contact force per plantar node (N); each node carries a tributary area (mm², chapter 3). From
these: nodal pressure (kPa), peak and mean pressure, contact area and force; regions by percentage of foot length
along the foot axis (``data/pressure_masks.csv``); the load share and peak per region; a pressure platform's view
(forces summed into square sensors, e.g. Emed-M's 4 sensors/cm², drawn with a banded colour scale); and the
Cavanagh–Rodgers arch index of the toe-less contact footprint.

Coordinates on the ground: ``s`` = fraction of foot length from the heel (0) to the longest toe (1) along the foot
axis, ``v`` = mm toward the medial side.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flatfoot.io import paths

#: Pressure-platform style colour bands (kPa), tooling.md §5; stated in every caption that uses them.
BANDS_KPA = (0, 15, 40, 60, 100, 150, 200, 300, 400, 600)


def nodal_pressure_kPa(force_N: np.ndarray, area_mm2: np.ndarray) -> np.ndarray:
    """p_i = F_i / A_i (kPa): contact force over tributary area; 0 where the area is 0."""
    force_N, area_mm2 = np.asarray(force_N, float), np.asarray(area_mm2, float)
    if force_N.shape != area_mm2.shape:
        raise ValueError(f"one force per area: {force_N.shape} forces, {area_mm2.shape} areas")
    if (area_mm2 < 0).any():
        raise ValueError("tributary areas must not be negative")
    return np.divide(force_N, area_mm2 * 1e-6, out=np.zeros_like(force_N), where=area_mm2 > 0) * 1e-3


def contact_summary(force_N: np.ndarray, area_mm2: np.ndarray, min_force_N: float = 0.0) -> dict:
    """Peak and mean pressure (kPa), contact area (cm²), contact force (N) and node count of the nodes in contact
    (force above ``min_force_N``). The mean pressure is the contact force over the contact area."""
    force_N, area_mm2 = np.asarray(force_N, float), np.asarray(area_mm2, float)
    on = force_N > min_force_N
    p = nodal_pressure_kPa(force_N, area_mm2)
    area = float(area_mm2[on].sum())
    force = float(force_N[on].sum())
    return {"peak_pressure_kPa": float(p[on].max()) if on.any() else 0.0,
            "mean_pressure_kPa": force / (area * 1e-6) * 1e-3 if area > 0 else 0.0,
            "contact_area_cm2": area / 100.0, "contact_force_N": force, "n_contact_nodes": int(on.sum())}


@dataclass(frozen=True)
class FootAxis:
    """The ground coordinates of a footprint: heel point, unit long axis and medial axis (mm)."""
    heel_mm: np.ndarray
    long: np.ndarray
    medial: np.ndarray
    length_mm: float

    def s(self, points_mm: np.ndarray) -> np.ndarray:
        """Fraction of foot length from the heel."""
        return ((np.asarray(points_mm) - self.heel_mm) @ self.long) / self.length_mm

    def v(self, points_mm: np.ndarray) -> np.ndarray:
        """Distance toward the medial side (mm)."""
        return (np.asarray(points_mm) - self.heel_mm) @ self.medial


def foot_axis(sole_points_mm: np.ndarray, long: np.ndarray, up: np.ndarray) -> FootAxis:
    """The foot axis of a sole: ``long`` projected onto the ground (normal ``up``); the heel and toe ends are the
    sole's extreme points along it, so ``s`` runs from 0 at the heel to 1 at the longest toe."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    long = np.asarray(long, float) - (np.asarray(long, float) @ up) * up
    long /= np.linalg.norm(long)
    u = np.asarray(sole_points_mm) @ long
    heel = np.asarray(sole_points_mm)[np.argmin(u)]
    return FootAxis(heel, long, np.cross(up, long), float(u.max() - u.min()))


def masks_table(path: str | Path | None = None) -> list[tuple[str, float, float]]:
    """The regions of ``data/pressure_masks.csv``: (name, from, to) as fractions of foot length, checked to tile
    0–1 in order."""
    path = Path(path or paths.DATA / "pressure_masks.csv")
    with open(path, newline="") as fh:
        rows = [(r["region"], float(r["from_pct"]) / 100, float(r["to_pct"]) / 100) for r in csv.DictReader(fh)]
    edges = [rows[0][1]] + [r[2] for r in rows]
    if edges[0] != 0 or edges[-1] != 1 or any(r[1] != e for r, e in zip(rows, edges[:-1])) or \
            any(r[2] <= r[1] for r in rows):
        raise ValueError(f"{path}: the regions must run from 0 to 100 % of foot length, in order, without gaps")
    return rows


def region_of(s: np.ndarray, masks: list[tuple[str, float, float]] | None = None) -> np.ndarray:
    """The mask region name of every point (by its fraction of foot length; beyond the ends: the end regions)."""
    masks = masks or masks_table()
    inner = np.array([m[2] for m in masks[:-1]])
    return np.array([m[0] for m in masks], dtype=object)[np.searchsorted(inner, np.asarray(s), side="right")]


def region_loads(s: np.ndarray, force_N: np.ndarray, area_mm2: np.ndarray,
                 masks: list[tuple[str, float, float]] | None = None) -> dict[str, dict]:
    """Per region: load share (% of the contact force), force (N), contact area (cm²) and peak pressure (kPa)."""
    masks = masks or masks_table()
    force_N, area_mm2 = np.asarray(force_N, float), np.asarray(area_mm2, float)
    where = region_of(s, masks)
    total = force_N.sum()
    p = nodal_pressure_kPa(force_N, area_mm2)
    out = {}
    for name, _, _ in masks:
        sel = (where == name) & (force_N > 0)
        out[name] = {"share_pct": 100 * force_N[sel].sum() / total if total > 0 else 0.0,
                     "force_N": float(force_N[sel].sum()), "contact_area_cm2": float(area_mm2[sel].sum() / 100),
                     "peak_pressure_kPa": float(p[sel].max()) if sel.any() else 0.0}
    return out


def medial_share(s: np.ndarray, v_mm: np.ndarray, force_N: np.ndarray, region: str = "forefoot",
                 masks: list[tuple[str, float, float]] | None = None) -> float:
    """The share (% of the whole contact force) carried in ``region`` medial of the foot axis (v > 0): e.g. the
    medial forefoot, which flat feet load more (literature.md §4.1)."""
    force_N = np.asarray(force_N, float)
    total = force_N.sum()
    sel = (region_of(s, masks) == region) & (np.asarray(v_mm) > 0)
    return float(100 * force_N[sel].sum() / total) if total > 0 else 0.0


def arch_index(s: np.ndarray, area_mm2: np.ndarray, toes_from: float | None = None) -> float:
    """Cavanagh & Rodgers' arch index of a contact footprint: with the toes left out (``s`` ≥ ``toes_from``, default
    the start of the ``toes`` mask), the footprint's length is cut into thirds and AI = area of the middle third /
    whole toe-less area. ``s``, ``area_mm2``: the points in contact and their areas."""
    if toes_from is None:
        toes_from = next(m[1] for m in masks_table() if m[0] == "toes")
    s, area_mm2 = np.asarray(s, float), np.asarray(area_mm2, float)
    keep = s < toes_from
    if not keep.any():
        raise ValueError("no contact behind the toes: the arch index is undefined")
    s, a = s[keep], area_mm2[keep]
    lo = s.min()
    third = (toes_from - lo) / 3
    middle = (s >= lo + third) & (s < lo + 2 * third)
    return float(a[middle].sum() / a.sum())


@dataclass
class SensorGrid:
    """A pressure platform's picture: square sensors of side ``pitch_mm`` on the ground (s along the foot axis)."""
    pitch_mm: float
    v_edges_mm: np.ndarray  #: sensor edges across the foot (medial +)
    u_edges_mm: np.ndarray  #: sensor edges along the foot axis from the heel
    force_N: np.ndarray  #: (len(u)-1, len(v)-1) force in each sensor
    pressure_kPa: np.ndarray  #: force / sensor area

    @property
    def contact_area_cm2(self) -> float:
        return float((self.force_N > 0).sum() * self.pitch_mm ** 2 / 100)


def _overlaps(x: np.ndarray, half: np.ndarray, edges: np.ndarray, width: int):
    """For intervals [x − half, x + half] on a grid of ``edges``: the first bin each interval touches and, for the
    next ``width`` bins, the length of the interval inside each (one row per interval)."""
    first = np.clip(np.searchsorted(edges, x - half, side="right") - 1, 0, len(edges) - 2)
    k = first[:, None] + np.arange(width)
    lo = edges[np.clip(k, 0, len(edges) - 1)]
    hi = edges[np.clip(k + 1, 0, len(edges) - 1)]
    inside = np.clip(np.minimum(hi, (x + half)[:, None]) - np.maximum(lo, (x - half)[:, None]), 0.0, None)
    return k, np.where(k < len(edges) - 1, inside, 0.0)


def sensor_grid(u_mm: np.ndarray, v_mm: np.ndarray, force_N: np.ndarray, pitch_mm: float = 5.0,
                area_mm2: np.ndarray | None = None) -> SensorGrid:
    """The forces on square sensors of side ``pitch_mm`` (Emed-M: 4 sensors/cm², 5 mm), aligned with the foot axis
    (``u`` along it from the heel, ``v`` medial, mm); each sensor reads its force over its area. With
    ``area_mm2`` (the nodes' tributary areas) each node's force is spread evenly over a square of its area centred
    on it, as the pressure it stands for would be, and shared among the sensors that square overlaps; without,
    each force goes to the sensor under its node, which is right only for nodes much denser than the sensors. The
    total force is kept exactly either way."""
    u_mm, v_mm, force_N = (np.asarray(x, float) for x in (u_mm, v_mm, force_N))
    if pitch_mm <= 0:
        raise ValueError(f"sensor pitch must be positive, got {pitch_mm} mm")
    half = np.zeros_like(u_mm) if area_mm2 is None else 0.5 * np.sqrt(np.asarray(area_mm2, float))
    lo_u, hi_u = (u_mm - half).min(), (u_mm + half).max()
    lo_v, hi_v = (v_mm - half).min(), (v_mm + half).max()
    ue = np.arange(np.floor(lo_u / pitch_mm), np.ceil(hi_u / pitch_mm) + 1.5) * pitch_mm
    ve = np.arange(np.floor(lo_v / pitch_mm), np.ceil(hi_v / pitch_mm) + 1.5) * pitch_mm
    if area_mm2 is None:
        F, _, _ = np.histogram2d(u_mm, v_mm, bins=[ue, ve], weights=force_N)
    else:
        width = int(np.ceil(2 * half.max() / pitch_mm)) + 2
        ku, lu = _overlaps(u_mm, half, ue, width)
        kv, lv = _overlaps(v_mm, half, ve, width)
        share = lu[:, :, None] * lv[:, None, :]  # (n, width, width) overlap areas
        total = share.sum(axis=(1, 2))
        point = total <= 0  # a node without area: all of its force under it
        share[point] = 0.0
        share[point, 0, 0] = 1.0
        w = share / share.sum(axis=(1, 2))[:, None, None] * force_N[:, None, None]
        F = np.zeros((len(ue) - 1, len(ve) - 1))
        iu = np.broadcast_to(ku[:, :, None], w.shape)
        iv = np.broadcast_to(kv[:, None, :], w.shape)
        ok = (iu < F.shape[0]) & (iv < F.shape[1]) & (w != 0)
        np.add.at(F, (iu[ok], iv[ok]), w[ok])
    return SensorGrid(pitch_mm, ve, ue, F, F / (pitch_mm ** 2 * 1e-6) * 1e-3)
