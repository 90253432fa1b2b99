"""The stages chained without Jupyter: `flatfoot run` writes a stage where its chapter does, `load_stage` reads it."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from flatfoot import pipeline
from flatfoot.io import paths


def test_flatfoot_run_writes_the_chapters_files_and_load_stage_reads_them_back(phantom_dir, tmp_path):
    """`flatfoot run PATIENT --profile ci --until surfaces` writes chapter 1's files under build/ci/, with a progress
    line; they read back closed and as the run reported them, and a stage that has not run is refused naming its
    folder."""
    run = subprocess.run([sys.executable, "-m", "flatfoot.cli", "run", str(phantom_dir), "--profile", "ci",
                          "--until", "surfaces", "--build", str(tmp_path)], capture_output=True, text=True,
                         cwd=paths.ROOT, timeout=600)
    assert run.returncode == 0, run.stderr[-2000:]
    assert "[surfaces" in run.stdout and "bone segments" in run.stdout
    root = pipeline.build_root("ci", tmp_path)
    assert root == tmp_path / "ci" and (root / "runs" / "phantom" / "01_surface_meshes" / "shank_cut.json").is_file()
    s = pipeline.load_stage(phantom_dir, "surfaces", root)
    n_bone_nodes = sum(len(m.vertices) for m in s.bones.values())
    assert f"{len(s.bones)} bone segments, {n_bone_nodes:,} bone nodes, skin {len(s.skin.vertices):,}" in run.stdout
    assert all(m.is_watertight for m in s.bones.values()) and s.skin.is_watertight
    assert s.scale == pytest.approx(1.0, abs=0.5) and np.isclose(np.linalg.norm(s.cut_normal), 1.0)
    with pytest.raises(pipeline.StageMissing, match=r"02_connective_tissue: no structures.csv; run `flatfoot run"):
        pipeline.load_stage(phantom_dir, "connective", root)


def test_a_bad_profile_or_stage_is_one_line_on_the_command_line(phantom_dir, tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("mesh:\n  radius_edg: 3\n")
    run = subprocess.run([sys.executable, "-m", "flatfoot.cli", "run", str(phantom_dir), "--profile", str(bad)],
                         capture_output=True, text=True, cwd=paths.ROOT, timeout=120)
    assert run.returncode == 2 and run.stderr.startswith(f"error: {bad}: mesh: unknown key 'radius_edg'")
    assert len(run.stderr.strip().splitlines()) == 1
    with pytest.raises(ValueError, match="unknown stage 'meshes'; the stages are surfaces, connective, mesh"):
        pipeline.stage_dir(phantom_dir, "meshes", tmp_path)


def test_standing_reads_the_chapters_summary_or_else_the_figures_flatfoot_run_wrote(phantom_dir, tmp_path):
    folder = pipeline.stage_dir(phantom_dir, "standing", tmp_path)
    with pytest.raises(pipeline.StageMissing, match="05_balanced_standing: no figures.json"):
        pipeline.load_stage(phantom_dir, "standing", tmp_path)
    (folder / "figures.json").write_text('{"peak_pressure_kPa": 1.0}')
    assert pipeline.load_stage(phantom_dir, "standing", tmp_path) == {"peak_pressure_kPa": 1.0}
    (folder / "summary.json").write_text('{"peak_pressure_kPa": 2.0}')  # the chapter's own, when it ran
    assert pipeline.load_stage(phantom_dir, "standing", tmp_path) == {"peak_pressure_kPa": 2.0}
