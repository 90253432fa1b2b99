"""Chapter 6's studies of a converged profile (issue 32): meshes whose sole is refined with the volume, and the area
penalty toward the rigid limit; each settled if its figures change by at most 5 % over its last step.

The paper profile's own convergence study refines the volume only (TetGen's ``Y`` keeps the surface nodes), so it
never refines the contact patch; here each level remeshes the sole (:mod:`flatfoot.mesh.sole`) to a plantar edge and
bounds the tets' volume, from chapters 1–2's surfaces and connective tissue. Every level is solved for its static
equilibrium with the profile's standing choices (the rotating ground settled, :func:`flatfoot.standing.model.
settle_orientation`). Lengths in mm at this boundary, pressures in kPa.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import pandas as pd

from flatfoot import standing
from flatfoot.interfaces import cluster
from flatfoot.mesh import node_sets, volume, volume_io
from flatfoot.mesh.containers import VolumeMesh
from flatfoot.patient import Patient
from flatfoot.pipeline import Connective, Settings, Surfaces
from flatfoot.standing.model import StandingParams
from flatfoot.validation import study

#: the figures whose change between the last two levels decides convergence (issue 32)
SETTLED_METRICS = ("sensor_peak_pressure_kPa", "contact_area_cm2", "rearfoot_share_pct")


def sole_edge_mm(mesh: VolumeMesh) -> float:
    """The median edge of the mesh's sole (its triangles of contact candidates, :func:`node_sets.plantar_faces`)."""
    tri = mesh.node_sets["plantar"][node_sets.plantar_faces(mesh)]
    X = mesh.nodes_mm[tri]
    return float(np.median(np.linalg.norm(X - np.roll(X, 1, axis=1), axis=2)))


def sole_levels(patient: Patient, s: Surfaces, c: Connective, settings: Settings,
                levels: tuple[tuple[float, float], ...], folder: str | Path, progress=print
                ) -> tuple[pd.DataFrame, list[VolumeMesh]]:
    """One mesh per (plantar edge mm, largest soft-tissue tet mm³; 0: no bound) of ``levels``, saved under
    ``folder/<k>``; returns their table (target and measured sole edge, nodes, tets, candidates, time) and meshes."""
    rows, meshes = [], []
    for k, (edge, vol) in enumerate(levels):
        t0 = time.perf_counter()
        mp = dataclasses.replace(settings.mesh, plantar_edge_mm=float(edge), soft_tissue_max_volume_mm3=float(vol))
        mesh, _, info = volume.mesh_foot(s.skin, s.bones, c.structures, c.tendons, s.cut_point, s.cut_normal,
                                         s.axes.up, mp, settings.node_sets, s.scale, patient.skin)
        volume_io.save(mesh, Path(folder) / str(k), paraview=False)
        meshes.append(mesh)
        rows.append({"level": f"sole {edge:g} mm" + (f", {vol:g} mm³" if vol else ""), "plantar_edge_target_mm": edge,
                     "plantar_edge_mm": sole_edge_mm(mesh), "nodes": len(mesh.nodes_mm), "tets": len(mesh.tets),
                     "candidates": len(mesh.node_sets["plantar"]), "mesh_s": time.perf_counter() - t0,
                     "folder": str(k)})
        if progress:
            progress(f"  level {rows[-1]['level']}: {len(mesh.nodes_mm):,} nodes, {len(mesh.tets):,} tets, sole edge "
                     f"{rows[-1]['plantar_edge_mm']:.2f} mm ({rows[-1]['mesh_s']:.1f} s)")
    return pd.DataFrame(rows).set_index("level"), meshes


def _static_figures(job: tuple) -> dict:
    """A task of :func:`static_runs`: ``standing.run(..., static=True)`` of one (mesh, tendons, weight N, long axis,
    up, params, sensor pitch mm)."""
    mesh, tendons, body_weight_N, long, up, params, pitch_mm = job
    return standing.run(mesh, tendons, body_weight_N, long, up, params, static=True, sensor_pitch_mm=pitch_mm)


def static_runs(runs: list[tuple[str, VolumeMesh, StandingParams]], tendons: dict, body_weight_N: float, axes,
                sensor_pitch_mm: float = 5.0, progress=print, executor: cluster.Executor | None = None,
                what: str = "level", fail: bool = True) -> pd.DataFrame:
    """The static equilibrium of each (label, mesh, params) of ``runs``, on ``executor``'s workers or here one after
    the other (:func:`flatfoot.validation.study.run_all`): one row of :func:`flatfoot.standing.key_figures` each,
    indexed by ``level``. A run that raises stops the study (``fail``), or is a row of NaN figures with the error's
    first line in ``error``."""

    def done(label, r):
        if not progress:
            return
        if isinstance(r, cluster.Failure):
            progress(f"  {label}: did not finish ({r.error})")
        else:
            progress(f"  {label}: sensor peak {r['sensor_peak_pressure_kPa']:.0f} kPa, contact "
                     f"{r['contact_area_cm2']:.1f} cm², rearfoot {r['rearfoot_share_pct']:.1f} % "
                     f"({r['run_time_s']:.1f} s)")

    if not runs:
        return pd.DataFrame(index=pd.Index([], name="level"))
    jobs = [(mesh, tendons, body_weight_N, axes.long, axes.up, params, sensor_pitch_mm) for _, mesh, params in runs]
    labels = [label for label, _, _ in runs]
    out = study.run_all(_static_figures, jobs, labels, what, executor, on_done=done, fail=fail, progress=False)
    rows = [{"level": label, **({"error": r.error} if isinstance(r, cluster.Failure) else r)}
            for label, r in zip(labels, out)]
    return pd.DataFrame(rows).set_index("level")


def solve_levels(meshes: list[VolumeMesh], labels, tendons: dict, body_weight_N: float, axes, params: StandingParams,
                 sensor_pitch_mm: float = 5.0, progress=print, executor: cluster.Executor | None = None
                 ) -> pd.DataFrame:
    """The static equilibrium of each mesh with ``params`` (:func:`static_runs`)."""
    return static_runs([(label, m, params) for label, m in zip(labels, meshes)], tendons, body_weight_N, axes,
                       sensor_pitch_mm, progress, executor, "mesh level")


def penalty_levels(mesh: VolumeMesh, tendons: dict, body_weight_N: float, axes, params: StandingParams,
                   levels_Pa_per_m: tuple[float, ...], sensor_pitch_mm: float = 5.0, progress=print,
                   executor: cluster.Executor | None = None) -> pd.DataFrame:
    """The static equilibrium of ``mesh`` with the area penalty at each of ``levels_Pa_per_m`` (increasing;
    :func:`static_runs`)."""
    if params.penalty != "area":
        raise ValueError(f"the penalty study is of the area penalty; this profile's standing.penalty is "
                         f"{params.penalty!r}")
    return static_runs([(f"k_p {k:.0e} Pa/m", mesh, dataclasses.replace(params, area_penalty_Pa_per_m=float(k)))
                        for k in levels_Pa_per_m], tendons, body_weight_N, axes, sensor_pitch_mm, progress, executor,
                       "penalty level")


def last_change_pct(table: pd.DataFrame, metrics=SETTLED_METRICS) -> pd.Series:
    """|last − second last| / |last| × 100 per metric: the change over a study's last step (%)."""
    if len(table) < 2:
        raise ValueError("a change needs two levels at least")
    a, b = table.iloc[-2], table.iloc[-1]
    return pd.Series({m: 100 * abs(float(b[m]) - float(a[m])) / max(abs(float(b[m])), 1e-12) for m in metrics})
