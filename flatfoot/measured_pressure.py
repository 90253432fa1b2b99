"""Measured plantar pressure: a pressure platform's grid, read, aligned to the foot axis and summarised with the same
masks and numbers as the simulated footprint (issue 7, Fig. 4b).

File format (CSV, one row per sensor row, one value per sensor, pressure ≥ 0; ``#`` lines are a header of
``key = value`` pairs)::

    # sensor_pitch_mm = 5.0        (square sensors; or sensor_width_mm and sensor_length_mm: column, row pitch)
    # units = kPa                  (kPa, N/cm2 or MPa; default kPa)
    # device = Emed-M              (any other keys are kept as metadata)
    0,0,12.5,30.1,...
    ...

The grid may lie in any orientation on the plate and may show the foot from above or from below: :func:`align`
finds the long axis (principal axis of the loaded sensors), the heel end (the narrower end of the footprint) and
the medial side (a right foot's midfoot contact, the lateral column, lies lateral of the heel–forefoot line).
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import pressure
from .atomic import write_text

_UNITS_TO_KPA = {"kpa": 1.0, "n/cm2": 10.0, "n/cm²": 10.0, "mpa": 1000.0}


class MeasuredPressureError(ValueError):
    """A measured pressure file that cannot be read; the message names the file, the line and what is wrong."""


@dataclass
class MeasuredGrid:
    """A platform's peak-pressure picture as read from its file."""

    pressure_kPa: np.ndarray  #: (rows, cols)
    row_pitch_mm: float  #: sensor length (distance between rows)
    col_pitch_mm: float  #: sensor width (distance between columns)
    path: Path
    meta: dict = field(default_factory=dict)

    @property
    def sensor_area_mm2(self) -> float:
        return self.row_pitch_mm * self.col_pitch_mm

    def centres_mm(self) -> np.ndarray:
        """Plate coordinates (x along columns, y along rows) of every sensor's centre, (rows·cols, 2)."""
        r, c = np.indices(self.pressure_kPa.shape)
        return np.column_stack([(c.ravel() + 0.5) * self.col_pitch_mm, (r.ravel() + 0.5) * self.row_pitch_mm])


def _positive(path: Path, key: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise MeasuredPressureError(f"{path}: header '{key}' must be a number of mm, got {text!r}") from None
    if not value > 0:
        raise MeasuredPressureError(f"{path}: header '{key}' must be positive, got {value}")
    return value


def read_grid(path: str | Path) -> MeasuredGrid:
    """Read a measured pressure grid (the format in the module docstring); every problem raises
    :class:`MeasuredPressureError` naming the file and line."""
    path = Path(path)
    if not path.is_file():
        raise MeasuredPressureError(f"{path}: measured pressure file not found")
    meta: dict[str, str] = {}
    rows: list[list[float]] = []
    with open(path, newline="") as fh:
        for lineno, line in enumerate(fh, 1):
            text = line.strip()
            if not text:
                continue
            if text.startswith("#"):
                m = re.match(r"#\s*([A-Za-z_][\w]*)\s*=\s*(.*?)\s*$", text)
                if m:
                    meta[m.group(1).lower()] = m.group(2)
                continue
            cells = next(csv.reader([text]))
            try:
                values = [float(c) for c in cells]
            except ValueError:
                raise MeasuredPressureError(f"{path}, line {lineno}: not a row of numbers: {text[:60]!r}") from None
            if rows and len(values) != len(rows[0]):
                raise MeasuredPressureError(f"{path}, line {lineno}: {len(values)} sensors, the first row has "
                                            f"{len(rows[0])}: every row must have the same number")
            if any(not np.isfinite(v) or v < 0 for v in values):
                raise MeasuredPressureError(f"{path}, line {lineno}: pressures must be finite and ≥ 0")
            rows.append(values)
    if not rows:
        raise MeasuredPressureError(f"{path}: no sensor rows")
    if "sensor_pitch_mm" in meta:
        row_pitch = col_pitch = _positive(path, "sensor_pitch_mm", meta["sensor_pitch_mm"])
    elif "sensor_width_mm" in meta and "sensor_length_mm" in meta:
        col_pitch = _positive(path, "sensor_width_mm", meta["sensor_width_mm"])
        row_pitch = _positive(path, "sensor_length_mm", meta["sensor_length_mm"])
    else:
        raise MeasuredPressureError(f"{path}: the header must give the sensor size: '# sensor_pitch_mm = 5.0' "
                                    "(or sensor_width_mm and sensor_length_mm)")
    unit = meta.get("units", "kPa").strip().lower()
    if unit not in _UNITS_TO_KPA:
        raise MeasuredPressureError(f"{path}: units {meta['units']!r} not understood (kPa, N/cm2 or MPa)")
    P = np.array(rows) * _UNITS_TO_KPA[unit]
    if not (P > 0).any():
        raise MeasuredPressureError(f"{path}: every sensor reads 0: no footprint")
    return MeasuredGrid(P, row_pitch, col_pitch, path, meta)


def write_grid(path: str | Path, pressure_kPa: np.ndarray, pitch_mm: float, **meta) -> Path:
    """Write a grid in the format :func:`read_grid` reads (square sensors, kPa), atomically."""
    head = [f"# sensor_pitch_mm = {pitch_mm:g}", "# units = kPa"] + [f"# {k} = {v}" for k, v in meta.items()]
    body = [",".join(f"{x:.6g}" for x in row) for row in np.asarray(pressure_kPa, float)]
    return write_text(path, "\n".join(head + body) + "\n")


@dataclass
class Footprint:
    """A measured footprint in foot-axis coordinates (as :mod:`flatfoot.pressure` uses them)."""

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
    """The figures of :func:`flatfoot.pressure.contact_summary`, the region loads and the arch index of the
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
