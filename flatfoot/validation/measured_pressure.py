"""Measured plantar pressure: a pressure platform's grid, read, aligned to the foot axis and summarised with the same
masks and numbers as the simulated footprint (issue 7, Fig. 4b).

The file format is read and written by :mod:`flatfoot.io.pressure_grid`. The grid may lie in any orientation on the
plate and may show the foot from above or from below: :func:`align`
finds the long axis (principal axis of the loaded sensors), the heel end (the narrower end of the footprint) and
the medial side (a right foot's midfoot contact, the lateral column, lies lateral of the heel–forefoot line).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flatfoot.io.pressure_grid import (
    MeasuredGrid,
)
from flatfoot.standing import pressure


@dataclass
class Footprint:
    """A measured footprint in foot-axis coordinates (as :mod:`flatfoot.standing.pressure` uses them)."""
    s: np.ndarray  #: fraction of foot length from the heel, per loaded sensor
    v_mm: np.ndarray  #: toward the medial side (mm)
    pressure_kPa: np.ndarray
    force_N: np.ndarray  #: pressure × sensor area
    area_mm2: np.ndarray
    length_mm: float
    turned: bool  #: the heel lay at the far end of the principal axis
    mirrored: bool  #: the picture is the mirror image of a ``side`` foot seen from above (swapped back)
    medial_rule: str  #: how the medial side was decided
    centre_mm: np.ndarray  #: plate point where u = w = 0
    long_plate: np.ndarray  #: foot axis on the plate
    u0_mm: float  #: u of the heel end (s = 0)
    sign: float  #: v = sign · w, w = cross(up, long) on the plate

    def to_plate(self, s: np.ndarray, v_mm: np.ndarray) -> np.ndarray:
        """Plate coordinates (mm) of foot-axis points: the inverse of :func:`align`'s mapping."""
        u, w = np.asarray(s) * self.length_mm + self.u0_mm, np.asarray(v_mm) / self.sign
        across = np.array([-self.long_plate[1], self.long_plate[0]])
        return self.centre_mm + np.multiply.outer(u, self.long_plate) + np.multiply.outer(w, across)


def _width(across: np.ndarray, along: np.ndarray, lo: float, hi: float) -> float:
    sel = (along >= lo) & (along < hi)
    return float(np.ptp(across[sel])) if sel.sum() > 1 else 0.0


def align(grid: MeasuredGrid, side: str = "right", threshold_kPa: float = 0.0) -> Footprint:
    """Sensors above ``threshold_kPa`` in foot-axis coordinates: ``s`` from the heel (0) to the toe tip (1) along
    the footprint's principal axis, ``v`` toward the medial side of a ``side`` foot (mm, from the axis)."""
    if side not in ("right", "left"):
        raise ValueError(f"side must be 'right' or 'left', got {side!r}")
    P = grid.pressure_kPa.ravel()
    on = P > threshold_kPa
    xy = grid.centres_mm()[on]
    p = P[on]
    centre = xy.mean(axis=0)
    xy = xy - centre
    long = np.linalg.svd(xy, full_matrices=False)[2][0]
    u, w = xy @ long, xy @ np.array([-long[1], long[0]])  # w: cross(up, long), up out of the plate
    frac = (u - u.min()) / max(np.ptp(u), 1e-9)
    turned = bool(_width(w, frac, 0.0, 0.25) > _width(w, frac, 0.55, 0.8))  # the heel is the narrower end
    if turned:
        u, w, long = -u, -w, -long
    s = (u - u.min()) / max(np.ptp(u), 1e-9)
    sign = 1.0 if side == "right" else -1.0  # a foot seen from above
    rule = "as given (no midfoot contact to tell medial from lateral): seen from above"
    heel, fore, mid = s < 0.3, (s >= 0.51) & (s < 0.81), (s >= 0.3) & (s < 0.51)
    if heel.any() and fore.any() and mid.any():
        (s_h, w_h), (s_f, w_f) = (np.array([s[m].mean(), w[m].mean()]) for m in (heel, fore))
        line = w_h + (s[mid] - s_h) * (w_f - w_h) / max(s_f - s_h, 1e-9)
        offset = float(np.average(w[mid] - line, weights=p[mid]))
        sign = -1.0 if offset > 0 else 1.0  # the midfoot contact (the lateral column) lies lateral
        rule = f"midfoot contact {abs(offset):.1f} mm lateral of the heel–forefoot line"
    mirrored = sign != (1.0 if side == "right" else -1.0)
    area = np.full(len(p), grid.sensor_area_mm2)
    return Footprint(s, sign * w, p, p * area * 1e-3, area, float(np.ptp(u)), turned, bool(mirrored), rule,
                     centre, long, float(u.min()), sign)


def summarise(fp: Footprint, grid: MeasuredGrid, sensor_pitch_mm: float | None = None) -> dict:
    """The figures of :func:`flatfoot.standing.pressure.contact_summary`, the region loads and the arch index of the
    measured sensors, and the picture resampled onto sensors aligned with the foot axis (for side-by-side
    figures)."""
    summ = pressure.contact_summary(fp.force_N, fp.area_mm2)
    summ["peak_pressure_kPa"] = float(fp.pressure_kPa.max())
    return {"summary": summ, "regions": pressure.region_loads(fp.s, fp.force_N, fp.area_mm2),
            "arch_index": pressure.arch_index(fp.s, fp.area_mm2),
            "grid": resample(fp, grid, sensor_pitch_mm or float(np.sqrt(grid.sensor_area_mm2)))}


def resample(fp: Footprint, grid: MeasuredGrid, pitch_mm: float) -> pressure.SensorGrid:
    """The measured picture on square sensors of ``pitch_mm`` aligned with its foot axis, for drawing beside the
    simulation: each new sensor reads the measured sensor under its centre. Point sampling, not summed forces: a
    turned grid's sensors fall unevenly into the new ones, and summing would double some and empty others. The
    figures come from the sensors as measured."""
    u, v = fp.s * fp.length_mm, fp.v_mm
    ue = np.arange(np.floor(u.min() / pitch_mm) - 1, np.ceil(u.max() / pitch_mm) + 2) * pitch_mm
    ve = np.arange(np.floor(v.min() / pitch_mm) - 1, np.ceil(v.max() / pitch_mm) + 2) * pitch_mm
    U, V = np.meshgrid(0.5 * (ue[1:] + ue[:-1]), 0.5 * (ve[1:] + ve[:-1]), indexing="ij")
    xy = fp.to_plate(U.ravel() / fp.length_mm, V.ravel())
    col = np.floor(xy[:, 0] / grid.col_pitch_mm).astype(int)
    row = np.floor(xy[:, 1] / grid.row_pitch_mm).astype(int)
    n_r, n_c = grid.pressure_kPa.shape
    inside = (row >= 0) & (row < n_r) & (col >= 0) & (col < n_c)
    P = np.zeros(len(xy))
    P[inside] = grid.pressure_kPa[row[inside], col[inside]]
    P = P.reshape(U.shape)
    return pressure.SensorGrid(pitch_mm, ve, ue, P * pitch_mm ** 2 * 1e-3, P)
