"""Cohorts (issue 36 §2): every patient × variant × stage as tasks of one executor, with their real dependencies.

For each patient, chapter 1's surfaces → chapter 2's structures → chapter 3's mesh run as three tasks, each writing
its stage folder where the chapters do (``<build root>/runs/<patient id>/<chapter>/``); then each variant
(:func:`flatfoot.surgery.planning.run_variant`: a morph of that mesh and the PTT flatfoot's standing) is a task
after the mesh. Every task has a **key**: the SHA-256 of what its result depends on — the patient's input files'
contents, the profile's settings of that stage (and the surgery's, for a variant), the task upstream's key and the
package version. A finished task leaves ``.cohort.json`` with its key as the last file it writes; a task whose
marker holds its key is not run again, so a killed cohort resumes where it stopped, and a cohort run twice runs
nothing the second time. A task that raises is a row naming the patient, the variant, the stage and the error's
first line; the others finish.

``flatfoot cohort PATIENT_DIR... --variants none,mco_8,lcl_8 --profile ci`` runs it from the command line
(``--workers``, ``--scheduler``); :func:`run` from a notebook.
"""

from __future__ import annotations

import hashlib
import json
import time
import uuid
from dataclasses import asdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from flatfoot import __version__, pipeline  # noqa: E402
from flatfoot.interfaces import cluster  # noqa: E402
from flatfoot.io import atomic  # noqa: E402
from flatfoot.patient import Patient, load_patient  # noqa: E402
from flatfoot.surgery import planning  # noqa: E402

MARKER = ".cohort.json"
STAGES = ("surfaces", "connective", "mesh")
#: the figures of the cohort table (and its figure's panels)
FIGURES = ("peak_pressure_kPa", "contact_area_cm2", "medial_forefoot_share_pct", "lateral_forefoot_share_pct",
           "navicular_height_mm_standing", "joint_von_mises_mean_kPa")


def _settings_of(settings: pipeline.Settings, stage: str) -> dict:
    """The settings a stage's result depends on (chapter 3's mesh: its mesh and node-set parameters)."""
    if stage == "surfaces":
        return asdict(settings.surface)
    if stage == "connective":
        return asdict(settings.connective)
    if stage == "mesh":
        return {"mesh": asdict(settings.mesh), "node_sets": asdict(settings.node_sets)}
    raise ValueError(f"unknown stage {stage!r}")


def task_key(patient: Patient, what: str, depends: dict, upstream: str = "") -> str:
    """The key of a task: SHA-256 over the patient's input files' contents, ``what`` it is, the settings
    ``depends`` on, the upstream task's key and the package version."""
    h = hashlib.sha256()
    for f, sha in patient.input_hashes():
        h.update(f"{Path(f).name}:{sha}\n".encode())
    h.update(json.dumps({"what": what, "settings": depends, "upstream": upstream, "version": __version__},
                        sort_keys=True, default=str).encode())
    return h.hexdigest()


def _finished(folder: Path, key: str) -> bool:
    try:
        return json.loads((folder / MARKER).read_text())["key"] == key
    except (FileNotFoundError, json.JSONDecodeError, KeyError):
        return False


def _mark(folder: Path, key: str, **extra) -> None:
    atomic.write_text(folder / MARKER, json.dumps({"key": key, **extra}, default=float) + "\n")


def stage_task(patient_folder, stage: str, settings: pipeline.Settings, root, upstream: dict | None = None) -> dict:
    """One stage of one patient into its stage folder under ``root``, unless its marker holds this task's key.
    Returns ``{"key", "ran", "time_s"}`` for the next task."""
    p = load_patient(patient_folder)
    key = task_key(p, stage, _settings_of(settings, stage), (upstream or {}).get("key", ""))
    folder = pipeline.stage_dir(p, stage, root)
    if _finished(folder, key):
        return {"key": key, "ran": False, "time_s": 0.0}
    (folder / MARKER).unlink(missing_ok=True)  # a stage half-rewritten is not finished
    t0 = time.perf_counter()
    if stage == "surfaces":
        pipeline.run_surfaces(p, settings, folder)
    elif stage == "connective":
        pipeline.run_connective(p, pipeline.load_stage(p, "surfaces", root), settings, folder)
    else:
        pipeline.run_mesh(pipeline.load_stage(p, "surfaces", root), pipeline.load_stage(p, "connective", root),
                          settings, folder, patient=p, mirrored=p.mirrored)
    dt = time.perf_counter() - t0
    _mark(folder, key, time_s=dt)
    return {"key": key, "ran": True, "time_s": dt}


def variant_folder(patient: Patient, root, variant: str) -> Path:
    return Path(root) / "runs" / patient.id / "cohort" / variant


def variant_task(patient_folder, variant: planning.Variant, settings: pipeline.Settings, root,
                 params: planning.SweepParams, mesh: dict) -> dict:
    """One variant of one patient after its mesh (:func:`planning.run_variant` on the stages under ``root``), unless
    finished with this key; returns its row with ``ran``."""
    p = load_patient(patient_folder)
    depends = {"variant": asdict(variant), "standing": asdict(settings.standing), "surgery": asdict(params)}
    key = task_key(p, "variant", depends, mesh["key"])
    folder = variant_folder(p, root, variant.name)
    if _finished(folder, key):
        return dict(json.loads((folder / "figures.json").read_text()), ran=False)
    (folder / MARKER).unlink(missing_ok=True)
    try:
        row = planning.run_variant(patient_folder, variant, settings, folder, reuse=root, params=params)
    except planning.VariantError as exc:  # the variant's own refusal: a row (not finished: a fix re-runs it)
        return {"error": str(exc), "checks_pass": False, "ran": True}
    _mark(folder, key)
    return dict(row, ran=True)


def run(patients: list, variants: list[str], settings: pipeline.Settings, root, params: planning.SweepParams,
        workers: int = 2, scheduler: str = "", progress: bool = True) -> pd.DataFrame:
    """Every patient × variant (names of ``data/surgical_variants.csv``) through the three stages and the variant,
    as tasks of one :class:`~flatfoot.interfaces.cluster.Executor`; one row per patient × variant with its
    figures, ``error`` and ``failed_stage`` (empty when it ran), and ``stages_run`` / ``variant_ran`` (what this
    call executed). The table's ``attrs``: ``executor``, ``n_workers``, ``n_tasks_run``, ``n_tasks``."""
    table = {v.name: v for v in planning.variants()}
    unknown = [v for v in variants if v not in table]
    if unknown:
        raise ValueError(f"unknown variant(s) {unknown}; data/surgical_variants.csv has {', '.join(table)}")
    ids = {}
    for folder in patients:
        pid = load_patient(folder).id
        if pid in ids:
            raise ValueError(f"{folder}: patient id '{pid}' is also {ids[pid]}'s; one id per patient in a cohort")
        ids[pid] = folder
    t0 = time.perf_counter()

    def done(key, out):
        if progress:
            state = out.error if isinstance(out, cluster.Failure) else ("ran" if out.get("ran") else "finished before")
            print(f"[cohort {time.perf_counter() - t0:6.0f} s] {key.rsplit('/', 1)[0]}: {state}", flush=True)

    with cluster.Executor(workers, scheduler, progress=progress, label="cohort") as ex:
        if ex.name != "serial":  # the tasks share the workers: each stage carves and simplifies in one process
            settings = planning.one_process(settings)
        stages, rows = {}, []
        run_id = uuid.uuid4().hex[:8]  # this call's keys: a scheduler shared with another cohort keeps each its own
        for pid, folder in ids.items():
            up = None
            for stage in STAGES:
                up = ex.submit(stage_task, str(folder), stage, settings, str(root), up, key=f"{pid}/{stage}/{run_id}")
                stages[(pid, stage)] = up
            for v in variants:
                rows.append((pid, v, ex.submit(variant_task, str(folder), table[v], settings, str(root), params, up,
                                               key=f"{pid}/{v}/{run_id}")))
        futures = [stages[k] for k in stages] + [f for *_, f in rows]
        results = dict(zip([getattr(f, "key", None) for f in futures], ex.results(futures, on_done=done)))
        info = {"executor": ex.name, "n_workers": ex.n_workers}
    out = []
    for pid, v, f in rows:
        res = results[f.key]
        stage_out = [results[stages[(pid, s)].key] for s in STAGES]
        failed = next((s for s, r in zip(STAGES, stage_out) if isinstance(r, cluster.Failure)), "")
        row = {"patient": pid, "variant": v, "stages_run": sum(bool(r.get("ran")) for r in stage_out
                                                               if isinstance(r, dict))}
        if isinstance(res, cluster.Failure):
            first = next(r for r in stage_out + [res] if isinstance(r, cluster.Failure))
            row.update(error=first.error, failed_stage=failed or "variant", variant_ran=False, checks_pass=False)
        else:
            row.update({k: res.get(k, np.nan) for k in FIGURES}, error=res.get("error", ""),
                       failed_stage="variant" if res.get("error") else "",
                       variant_ran=bool(res["ran"]), checks_pass=bool(res.get("checks_pass", False)),
                       time_total_s=res.get("time_total_s", np.nan))
        out.append(row)
    frame = pd.DataFrame(out)
    n_run = int(sum(bool(r.get("ran")) for r in results.values() if isinstance(r, dict)))
    frame.attrs.update(info, n_tasks_run=n_run, n_tasks=len(results))
    return frame


def figure(table: pd.DataFrame, path) -> Path:
    """One panel per figure of :data:`FIGURES`: per patient a line over the variants (a failed run left out)."""
    panels = [f for f in FIGURES if f in table]
    fig, axes = plt.subplots(1, len(panels), figsize=(2.9 * len(panels), 2.8), dpi=130, squeeze=False)
    variants = list(dict.fromkeys(table.variant))
    for ax, col in zip(axes[0], panels):
        for pid, rows in table.groupby("patient", sort=False):
            y = rows.set_index("variant").reindex(variants)[col].astype(float)
            ax.plot(range(len(variants)), y.to_numpy(), marker="o", lw=1, ms=3, label=pid)
        ax.set_xticks(range(len(variants)), variants, rotation=60, ha="right", fontsize=6)
        ax.set_title(col, fontsize=7)
        ax.tick_params(axis="y", labelsize=6)
    axes[0][0].legend(fontsize=6)
    fig.tight_layout()
    return atomic.write_figure(fig, path, bbox_inches="tight")
