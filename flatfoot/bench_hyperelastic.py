"""Benchmark rows of the large-deformation solver (issue 33): the physiological standing on the default foot, and
one nonlinear static solve run by our code and by FElupe on the same mesh.

The shared problem is the default foot's soft tissue alone (the converged profile's mesh, its soft-tissue tets and
their nodes), the Ogden law of the physiological profile, linear tets in both codes: the nodes it shares with the
bones, ligaments, tendons and fascia are held, and the sole's contact candidates under its pads are pushed
``PUSH_MM`` towards the bones in ``steps`` equal increments (displacement control, so neither code's contact is
involved). Both codes solve each increment by Newton's method to their tolerance; the rows give the times, their
ratio and the largest difference of the reactions.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.spatial import cKDTree

from flatfoot import config, pipeline
from flatfoot.fe import newton
from flatfoot.fe.hyperelastic import load_laws
from flatfoot.fe.large_strain import Body
from flatfoot.interfaces import felupe as felupe_run
from flatfoot.io import paths
from flatfoot.mesh.containers import VolumeMesh
from flatfoot.patient import load_patient
from flatfoot.standing import physiological

TARGET_S = "≤ 120"  #: issue 33: physiological standing on the default foot, 2 cores
#: the shared problem: the sole candidates at least PAD_MM from a held node pushed PUSH_MM toward the bones (at most
#: a fifth of their tissue's depth; the heel pad compresses 30–40 % under body weight in vivo, issue 33)
PUSH_MM, PAD_MM = 1.0, 5.0


def soft_tissue_problem(mesh: VolumeMesh, up: np.ndarray, push_mm: float = PUSH_MM, pad_mm: float = PAD_MM):
    """(nodes m, tets, fixed DOFs, their values m) of the shared problem (module docstring), nodes renumbered: the
    sole candidates with at least ``pad_mm`` of tissue between them and a held node (the pads under the heel and the
    metatarsal heads) pushed ``push_mm`` along ``up``, the others free, as a flat plate pressing the pads would.
    Every candidate pushed (2 mm tried) inverts tets from 0.65 mm on, where a toe's skin lies 1 mm from its
    phalanx; each pushed a fifth of its own depth, from 9 % of it on, where neighbours pushed by different amounts
    shear the sole's thin tets."""
    soft = np.array([mesh.materials[r] == "soft_tissue" for r in mesh.region])
    used, tets = np.unique(mesh.tets[soft], return_inverse=True)
    tets = tets.reshape(-1, 4)
    held = np.intersect1d(used, np.unique(mesh.tets[~soft]))
    sole = np.setdiff1d(np.intersect1d(used, mesh.node_sets["plantar"]), held)
    depth_mm, _ = cKDTree(mesh.nodes_mm[held]).query(mesh.nodes_mm[sole])
    pushed = sole[depth_mm >= pad_mm]
    local = np.full(len(mesh.nodes_mm), -1)
    local[used] = np.arange(len(used))
    up = np.asarray(up, float) / np.linalg.norm(up)
    fd = np.r_[(3 * local[held][:, None] + np.arange(3)).ravel(), (3 * local[pushed][:, None] + np.arange(3)).ravel()]
    fv = np.r_[np.zeros(3 * len(held)), np.tile(push_mm * 1e-3 * up, len(pushed))]
    order = np.argsort(fd)
    return mesh.nodes_m[used], tets, fd[order], fv[order]


def rows(patient_id: str = "bodyparts3d_right_foot", steps: int = 4) -> list[tuple[str, str, str]]:
    """The benchmark rows (label, value, target / note); needs the paper book's chapters 1–3 and the converged
    profile's mesh beside them (``make book``)."""
    phys = config.load_profile("physiological")
    root = pipeline.build_root("converged")
    if not (root / "runs" / patient_id / pipeline.CHAPTERS["mesh"] / "volume_mesh.npz").is_file():
        return [(f"physiological standing, {patient_id}: not measured", "", "run `make book` first")]
    patient = load_patient(paths.DATA / "patients" / patient_id)
    shared = pipeline.build_root("paper")
    s, c = pipeline.load_stage(patient, "surfaces", shared), pipeline.load_stage(patient, "connective", shared)
    mesh = pipeline.load_stage(patient, "mesh", root)
    out = []
    figs, _ = physiological.run(mesh, c.tendons, patient.subject.body_weight_N, s.axes.long, s.axes.up, phys.standing)
    pre = f"physiological standing, {patient_id} ({len(mesh.nodes_mm):,} nodes)"
    out += [(f"{pre}: static equilibrium, whole run (s)", f"{figs['run_time_s']:.1f}", TARGET_S),
            (f"{pre}: Newton iterations", f"{figs['newton_iterations']}", "")]
    law = load_laws()[phys.standing.soft_tissue_law]
    X, tets, fd, fv = soft_tissue_problem(mesh, s.axes.up)
    t0 = time.perf_counter()
    body = Body(X, tets, np.zeros(len(tets), int), [law], "tet4")
    ours = newton.solve(newton.StaticProblem(body, fixed_dofs=fd, fixed_values=fv), steps=steps, adapt=False)
    t_ours = time.perf_counter() - t0
    theirs = felupe_run.solve_static(X, tets, law, fd, fv, steps)
    R_ours = np.array([cv["reactions"] for cv in ours.curve])
    diff = float(np.abs(R_ours - theirs["reactions"]).max() / np.abs(theirs["reactions"]).max())
    pre = f"soft tissue alone, {len(tets):,} tets, its pads pushed {PUSH_MM:g} mm in {steps} increments"
    out += [(f"{pre}: flatfoot (s)", f"{t_ours:.1f}", f"{ours.iterations} Newton iterations"),
            (f"{pre}: FElupe, same mesh and law (s)", f"{theirs['run_time_s']:.1f}",
             f"FElupe's time over ours: ×{theirs['run_time_s'] / t_ours:.2f} (goal ≥ 2)"),
            (f"{pre}: reactions, max rel. difference", f"{diff:.1e}", "")]
    return out
