"""A pressure platform's grid on disk: read and written in one format (issue 7, Fig. 4b).

File format (CSV, one row per sensor row, one value per sensor, pressure ≥ 0; ``#`` lines are a header of
``key = value`` pairs)::

    # sensor_pitch_mm = 5.0        (square sensors; or sensor_width_mm and sensor_length_mm: column, row pitch)
    # units = kPa                  (kPa, N/cm2 or MPa; default kPa)
    # device = Emed-M              (any other keys are kept as metadata)
    0,0,12.5,30.1,...
    ...
"""

from __future__ import annotations

import csv
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from flatfoot.io.atomic import write_text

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
