"""Benchmark rows of the articulated foot (issue 34): the default foot's static standing with its joints opened,
on the paper profile's mesh and materials, against the same model bonded."""

from __future__ import annotations

from dataclasses import replace

from flatfoot import config, pipeline, standing
from flatfoot.io import paths
from flatfoot.patient import load_patient

TARGET_S = "≤ 180"  #: issue 34: articulated standing on the default foot, 2 cores, nonlinear contact included


def rows(patient_id: str = "bodyparts3d_right_foot", profile: str = "paper") -> list[tuple[str, str, str]]:
    """(label, value, target) rows; needs the profile's chapters 1–3 (``make book``)."""
    cfg = config.load_profile(profile)
    root = pipeline.build_root(cfg.name)
    if not (root / "runs" / patient_id / pipeline.CHAPTERS["mesh"] / "volume_mesh.npz").is_file():
        return [(f"articulated standing, {patient_id}: not measured", "", "run `make book` first")]
    patient = load_patient(paths.DATA / "patients" / patient_id)
    s, c = pipeline.load_stage(patient, "surfaces", root), pipeline.load_stage(patient, "connective", root)
    mesh = pipeline.load_stage(patient, "mesh", root)
    args = (mesh, c.tendons, patient.subject.body_weight_N, s.axes.long, s.axes.up)
    bonded = standing.run(*args, cfg.standing, static=True)
    art = standing.run(*args, replace(cfg.standing, articulated=True))
    pre = f"articulated standing, {patient_id}, {cfg.name} materials ({art['n_articulations']} joints)"
    return [(f"{pre}: whole run (s)", f"{art['run_time_s']:.1f}", TARGET_S),
            (f"{pre}: Newton iterations", f"{art['newton_iterations']}", ""),
            (f"{pre}: the bonded model's static solve (s)", f"{bonded['run_time_s']:.1f}",
             f"articulated ×{art['run_time_s'] / bonded['run_time_s']:.1f} slower")]
