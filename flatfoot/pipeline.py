"""The stages chained: run or load any stage of the pipeline for one patient, as the chapters do.

Each stage writes its outputs where its chapter does (``<build>/runs/<patient id>/<chapter>/``) and reads the stage
before it back from those files, so a stage run here, by a notebook or by a surgical variant gives the same
figures::

    surfaces (chapter 1) → connective (chapter 2) → mesh (chapter 3) → standing (chapter 5)

``load_stage(patient, "mesh")`` reads a stage that was run; ``run_surfaces``, ``run_connective``, ``run_mesh`` and
``run_standing`` run one from the outputs of the stage before it; ``run`` runs them in order (``flatfoot run PATIENT
--profile ci --until mesh`` on the command line).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import trimesh

from flatfoot import connective, standing, surfaces
from flatfoot.io import atomic, paths
from flatfoot.mesh import containers, node_sets, volume, volume_io
from flatfoot.patient import Patient, anatomy, frame, load_patient
from flatfoot.patient.frame import FootAxes

#: Stage → the chapter folder its outputs are written to.
CHAPTERS = {"surfaces": "01_surface_meshes", "connective": "02_connective_tissue", "mesh": "03_volume_mesh",
            "standing": "05_balanced_standing"}
STAGES = tuple(CHAPTERS)


class StageMissing(FileNotFoundError):
    """A stage's outputs were asked for before the stage ran; names the folder and the command that writes it."""


@dataclass(frozen=True)
class Settings:
    """The settings of the stages (each section of a profile but the chapters' own studies)."""

    surface: surfaces.SurfaceParams
    connective: connective.ConnectiveParams
    mesh: containers.MeshParams
    node_sets: node_sets.NodeSetParams
    standing: standing.StandingParams  #: the normal foot's (chapter 7's flatfoot is made from it)


@dataclass
class Surfaces:
    """Chapter 1's outputs: bone segments and skin (mm), the shank-cut plane and the foot frame."""

    bones: dict[str, trimesh.Trimesh]
    skin: trimesh.Trimesh
    cut_point: np.ndarray  #: (3,) mm
    cut_normal: np.ndarray  #: (3,) unit
    axes: FootAxes

    @property
    def scale(self) -> float:
        """Foot length / the anatomy tables' reference foot length."""
        return connective.foot_scale(self.bones, self.axes)


@dataclass
class Connective:
    """Chapter 2's outputs: each structure's (kind, closed surface) and the tendons' loading data."""

    structures: dict[str, tuple[str, trimesh.Trimesh]]
    tendons: dict[str, dict]


def build_root(profile: str = "paper", build_dir: str | Path | None = None) -> Path:
    """Where a profile's chapters write: ``build/`` for the paper profile, ``build/<profile>/`` for the others
    (as ``make book PROFILE=...``), under ``build_dir`` when given."""
    root = Path(build_dir) if build_dir is not None else paths.BUILD
    return root if profile == "paper" else root / profile


def _patient(patient: Patient | str | Path) -> Patient:
    return patient if isinstance(patient, Patient) else load_patient(patient)


def stage_dir(patient: Patient | str | Path, stage: str, root: str | Path) -> Path:
    """The folder of ``stage``'s outputs for ``patient`` under the build root ``root`` (created if missing)."""
    if stage not in CHAPTERS:
        raise ValueError(f"unknown stage {stage!r}; the stages are {', '.join(STAGES)}")
    p = _patient(patient)
    return paths.run_dir(p.id, CHAPTERS[stage], Path(root), source=p.folder)


def _read_surfaces(folder: Path) -> Surfaces:
    bones, skin, cut_point, cut_normal = surfaces.load_prepared(folder)
    return Surfaces(bones, skin, cut_point, cut_normal, frame.plantar_frame(bones))


def load_stage(patient: Patient | str | Path, stage: str, root: str | Path | None = None):
    """The outputs of ``stage`` read back from disk: :class:`Surfaces`, :class:`Connective`, the
    :class:`~flatfoot.mesh.containers.VolumeMesh`, or standing's figures (a dict: chapter 5's ``summary.json``, or
    the ``figures.json`` that :func:`run` writes). ``root``: the build root (default: the paper profile's,
    :func:`build_root`). Raises :class:`StageMissing` when the stage has not run."""
    p = _patient(patient)
    root = Path(root) if root is not None else build_root()
    folder = stage_dir(p, stage, root)
    marker = {"surfaces": "shank_cut.json", "connective": "structures.csv", "mesh": "volume_mesh.npz",
              "standing": "summary.json"}[stage]
    if stage == "standing" and not (folder / marker).exists():
        marker = "figures.json"
    if not (folder / marker).exists():
        raise StageMissing(f"{folder}: no {marker}; run `flatfoot run {p.folder} --until {stage}` or the book's "
                           f"chapter {CHAPTERS[stage]}")
    if stage == "surfaces":
        return _read_surfaces(folder)
    if stage == "connective":
        return Connective(*connective.load_saved(folder))
    if stage == "mesh":
        return volume_io.load(folder)
    return json.loads((folder / marker).read_text())


def run_surfaces(patient: Patient, settings: Settings, folder: Path, edit=None, verbose: bool = False) -> Surfaces:
    """Chapter 1 into ``folder``, read back as the next stage reads it (``edit``: a surgical variant's)."""
    prepared = surfaces.prepare_surfaces(patient, settings.surface, verbose, edit=edit)
    if edit is None:  # the patient's own surfaces must pass the hard checks (a variant's are reported by chapter 7)
        surfaces.require(prepared, surfaces.acceptance(prepared, settings.surface), settings.surface,
                         str(patient.toml_path))
    surfaces.save_prepared(prepared, folder)
    # read back, as the book's chapter 2 reads chapter 1's files: placed from memory (bones in the segments' order,
    # the shank-cut plane unrounded; the files round it to 1e-9 mm) 4-5 structures of MCO 4, MCO 12 and LCL 10
    # came out otherwise
    return _read_surfaces(folder)


def attachment_overrides(patient: Patient) -> pd.DataFrame | None:
    """The patient folder's ``attachments.csv`` (attachment points placed by hand), or None."""
    path = Path(patient.folder) / "attachments.csv"
    return pd.read_csv(path) if path.exists() else None


def run_connective(patient: Patient, s: Surfaces, settings: Settings, folder: Path, strict: bool = False,
                   verbose: bool = False) -> tuple[connective.ConnectiveTissue, Connective]:
    """Chapter 2 into ``folder``: the placed structures, and the same read back from their files."""
    W = patient.subject.body_weight_N
    ct = connective.build(s.bones, s.skin, s.cut_point, s.cut_normal, W, settings.connective,
                          attachment_overrides(patient), strict=strict, verbose=verbose)
    connective.save(ct, folder, anatomy.scaled_tendon_forces(W))
    return ct, Connective(*connective.load_saved(folder))


def run_mesh(s: Surfaces, c: Connective, settings: Settings, folder: Path, paraview: bool = True,
             patient: Patient | None = None, mirrored: bool = False):
    """Chapter 3 into ``folder``: (mesh, PLC, TetGen's figures). ``patient``: whose own skin a refined sole is put
    on (``settings.mesh.plantar_edge_mm``; without it, the refined sole stays on chapter 1's faces). ``mirrored``:
    a left foot's, whose ParaView files are mirrored back to its frame (:func:`flatfoot.mesh.volume_io.save`)."""
    mesh, plc, info = volume.mesh_foot(s.skin, s.bones, c.structures, c.tendons, s.cut_point, s.cut_normal,
                                       s.axes.up, settings.mesh, settings.node_sets, s.scale,
                                       patient.skin if patient is not None else None)
    volume_io.save(mesh, folder, paraview=paraview, mirrored=mirrored)
    return mesh, plc, info


def run_standing(patient: Patient, s: Surfaces, c: Connective, mesh: containers.VolumeMesh, settings: Settings,
                 sensor_pitch_mm: float = 5.0, log=None) -> dict:
    """Chapter 5's run (no figures): its key figures (:func:`flatfoot.standing.run`; ``log``: a hyperelastic
    profile's Newton progress, one line per iteration)."""
    return standing.run(mesh, c.tendons, patient.subject.body_weight_N, s.axes.long, s.axes.up, settings.standing,
                        sensor_pitch_mm=sensor_pitch_mm, log=log)


def mesh_beside(patient: Patient | str | Path, settings: Settings, root: str | Path, this: Settings, s: Surfaces,
                c: Connective) -> containers.VolumeMesh:
    """Another profile's chapter 3 (``settings``, outputs under its build root ``root``) beside this one's: when its
    chapter 1 and 2 settings are this profile's (``this``), on this profile's surfaces ``s`` and connective tissue
    ``c``, else after running its own chapters 1–2. Returns its mesh (e.g. the converged profile's, chapter 5)."""
    p = _patient(patient)
    if settings.surface != this.surface or settings.connective != this.connective:
        s = run_surfaces(p, settings, stage_dir(p, "surfaces", root))
        _, c = run_connective(p, s, settings, stage_dir(p, "connective", root))
    mesh, _, _ = run_mesh(s, c, settings, stage_dir(p, "mesh", root), patient=p, mirrored=p.mirrored)
    return mesh


def run(patient: Patient | str | Path, settings: Settings, root: str | Path, until: str = "standing",
        progress=print) -> dict:
    """Every stage up to ``until`` for ``patient``, outputs under the build root ``root``; returns each stage's
    figures and time. ``progress``: called with one line per finished stage (None: silent)."""
    if until not in CHAPTERS:
        raise ValueError(f"unknown stage {until!r}; the stages are {', '.join(STAGES)}")
    p = _patient(patient)
    out: dict = {}
    last = STAGES.index(until)

    def done(stage: str, t0: float, what: str) -> None:
        out[f"{stage}_time_s"] = time.perf_counter() - t0
        if progress:
            progress(f"[{stage} {out[f'{stage}_time_s']:6.1f} s] {what}")

    t0 = time.perf_counter()
    s = run_surfaces(p, settings, stage_dir(p, "surfaces", root))
    done("surfaces", t0, f"{len(s.bones)} bone segments, {sum(len(m.vertices) for m in s.bones.values()):,} bone "
                         f"nodes, skin {len(s.skin.vertices):,} nodes")
    if last >= 1:
        t0 = time.perf_counter()
        ct, c = run_connective(p, s, settings, stage_dir(p, "connective", root))
        out["connective"] = {k: ct.summary[k] for k in ("n_ligaments", "n_tendons", "n_fascia_bands", "n_failed")}
        done("connective", t0, ", ".join(f"{v} {k[2:]}" for k, v in out["connective"].items()))
    if last >= 2:
        t0 = time.perf_counter()
        mesh, _, _ = run_mesh(s, c, settings, stage_dir(p, "mesh", root), patient=p, mirrored=p.mirrored)
        out["mesh"] = {"n_nodes": int(len(mesh.nodes_mm)), "n_tets": int(len(mesh.tets))}
        done("mesh", t0, f"{len(mesh.nodes_mm):,} nodes, {len(mesh.tets):,} tets")
    if last >= 3:
        t0 = time.perf_counter()
        out["standing"] = run_standing(p, s, c, mesh, settings,
                                       log=(lambda line: progress(f"  standing: {line}")) if progress else None)
        f = out["standing"]
        atomic.write_text(stage_dir(p, "standing", root) / "figures.json", json.dumps(f, indent=1, default=float))
        done("standing", t0, f"peak {f['peak_pressure_kPa']:.1f} kPa, contact {f['contact_area_cm2']:.1f} cm², "
                             f"force balance {f['force_balance_error_pct']:.2g} %")
    return out
