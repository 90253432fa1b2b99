"""Grouping of bones into the model's bone segments, read from ``data/segments.csv``."""

from __future__ import annotations

import csv
from pathlib import Path

from . import paths


def segment_table(path: Path | None = None) -> dict[str, tuple[str, str]]:
    """Bone name → (segment, group), e.g. ``distal_phalanx_1 → ("toe_1", "toe")``."""
    path = path or paths.DATA / "segments.csv"
    with open(path, newline="") as fh:
        return {r["bone"]: (r["segment"], r["group"]) for r in csv.DictReader(fh)}
