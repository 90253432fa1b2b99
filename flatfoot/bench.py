"""``make bench``: time the pipeline's steps and print one table (timing targets live here, not in tests)."""

from __future__ import annotations

import resource
import tempfile
import time
from pathlib import Path

from . import inventory, paths
from .patient import load_patient
from .phantom import write_phantom


def _timed(label: str, fn, rows: list, target: str = ""):
    t0 = time.perf_counter()
    out = fn()
    rows.append((label, time.perf_counter() - t0, target))
    return out


def main(profile: str = "paper") -> int:
    rows: list[tuple[str, float, str]] = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = _timed("phantom: generate patient folder", lambda: write_phantom(Path(tmp) / "phantom"), rows,
                        "≤ 10 s")
        ph = _timed("phantom: load + validate", lambda: load_patient(folder), rows)
        _timed("phantom: surface table (gaps, clearance)", lambda: inventory.surface_table(ph), rows)
    foot = _timed("default foot: load + validate (30 files)",
                  lambda: load_patient(paths.DATA / "patients" / "bodyparts3d_right_foot"), rows)
    _timed("default foot: surface table (gaps, clearance)", lambda: inventory.surface_table(foot), rows)
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024**2
    width = max(len(r[0]) for r in rows)
    print(f"flatfoot benchmark (profile {profile})")
    print(f"{'step':<{width}}  {'time_s':>8}  target")
    for label, seconds, target in rows:
        print(f"{label:<{width}}  {seconds:8.3f}  {target}")
    print(f"{'peak RSS (GB)':<{width}}  {peak:8.3f}")
    return 0
