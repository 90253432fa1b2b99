"""Benchmark rows of chapter 7's surgical sweep (issue 35 §5): the book's variants on the default foot, each a morph
of the unoperated foot's mesh and a standing run of the PTT flatfoot, with the profile's ``book.workers``."""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace

from flatfoot import config, pipeline
from flatfoot.io import paths
from flatfoot.surgery import planning

TARGET_S = "≤ 360"  #: issue 35: the 8-variant sweep on the default foot, 2 cores (the remeshing sweep: 14 min)


def rows(profile: str = "paper", patient_id: str = "bodyparts3d_right_foot", serial_too: bool = False
         ) -> list[tuple[str, str, str]]:
    """(label, value, target) rows for the sweep on ``profile``'s mesh (its chapters 1–2 those of the paper book
    when it shares their settings), with the profile's ``book.workers`` (Dask workers) and, with ``serial_too``,
    on one worker (in this process) for the speed-up; needs the chapters run (``make book``)."""
    cfg = config.load_profile(profile)
    root = pipeline.build_root(cfg.name)
    paper = config.load_profile("paper")
    shared = pipeline.build_root("paper") if (cfg.surface, cfg.connective) == (paper.surface, paper.connective) \
        else root
    if not (root / "runs" / patient_id / pipeline.CHAPTERS["mesh"] / "volume_mesh.npz").is_file():
        return [(f"surgical sweep, {cfg.name}, {patient_id}: not measured", "", "run `make book` first")]
    chosen = [v for v in planning.variants() if v.name in cfg.book.surgery_variants]
    params = replace(cfg.surgery, noise_runs=0)  # the variants alone (the chapter adds its noise runs)
    reuse = {"surfaces": shared, "connective": shared, "mesh": root}
    def timed(workers):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            table = planning.sweep(paths.DATA / "patients" / patient_id, chosen, cfg.settings(), tmp, reuse=reuse,
                                   workers=workers, progress=False, params=params)
            return time.perf_counter() - t0, table

    wall, table = timed(cfg.book.workers)
    ok = int(table.checks_pass.astype(bool).sum())
    pre = f"surgical sweep, {cfg.name}, {patient_id}: {len(chosen)} variants"
    out = [(f"{pre}, {cfg.book.workers} workers ({table.attrs['executor']}), {params.method} (s)", f"{wall:.0f}",
            TARGET_S),
           (f"{pre}: one variant, mean of its own time (s)", f"{table.time_total_s.mean():.1f}",
            f"{ok} of {len(table)} pass their checks")]
    if serial_too and cfg.book.workers > 1:
        one, _ = timed(1)
        out.append((f"{pre}, 1 worker (in this process) (s)", f"{one:.0f}",
                    f"speed-up on {cfg.book.workers} workers ×{one / wall:.2f}"))
    return out
