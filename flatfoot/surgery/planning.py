"""Surgical planning (issue 8 §2–5): the PTT flatfoot, the operations as variants of the whole pipeline, the sweep.

A variant is one operation of ``data/surgical_variants.csv`` (no surgery, MCO by a medial shift, LCL by a graft
length, and a sham: the MCO's cut with no shift, a control for what re-running chapters 1–3 alone changes).
:func:`run_variant` applies it as a geometry edit to the patient's repaired surfaces (:mod:`surgery`, through
:func:`surfaces.prepare_surfaces`'s ``edit`` hook) and then runs chapters 1–3 unchanged — joint gaps, skin
clearance, simplification, connective tissue placed by the same rules (so attachments follow the moved fragments),
the volume mesh — and chapter 5's standing on the flatfoot (:func:`ptt_params`). Each variant gives one row of
figures (:func:`variant_figures`): plantar pressure, medial / lateral forefoot share, midfoot contact, arch
metrics and the stress in the talonavicular joint region (:func:`joint_stress`). :func:`best_variant` picks one by a
stated criterion.
"""

from __future__ import annotations

import json
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.spatial import cKDTree

from flatfoot import pipeline, standing
from flatfoot.fe import integrate
from flatfoot.geometry import levelset
from flatfoot.io import atomic, paths
from flatfoot.mesh import containers
from flatfoot.patient import frame, load_patient
from flatfoot.surgery import arch
from flatfoot.surgery import edits as surgery


class VariantError(RuntimeError):
    """A variant's pipeline stopped: names the variant, the step and the reason."""


@contextmanager
def _step(variant: Variant, what: str):
    try:
        yield
    except Exception as exc:  # any step's refusal (surfaces, rules, TetGen, solver) ends this variant only
        raise VariantError(f"{variant.label}: {what}: {type(exc).__name__}: {exc}") from exc


#: The operations a variant may name; ``sham`` is the MCO's cut and rejoin with no shift.
OPERATIONS = ("none", "sham", "mco", "lcl")
#: The operations that are surgery (candidates for the best variant and the published trends).
SURGERY = ("mco", "lcl")


@dataclass(frozen=True)
class Variant:
    name: str  #: e.g. ``mco_8``; the key of its figures in ``summary.json``
    operation: str  #: ``none`` | ``sham`` | ``mco`` | ``lcl``
    size_mm: float  #: MCO: medial shift; LCL: graft length at the lateral cortex
    label: str


def variants(path=None) -> list[Variant]:
    """The variants of ``data/surgical_variants.csv`` (columns name, operation, size_mm, label, source)."""
    tab = pd.read_csv(path or paths.DATA / "surgical_variants.csv")
    bad = sorted(set(tab.operation) - set(OPERATIONS))
    if bad:
        raise ValueError(f"{path or 'data/surgical_variants.csv'}: unknown operation(s) {bad}; use "
                         + ", ".join(OPERATIONS))
    return [Variant(r.name, r.operation, float(r.size_mm), r.label) for r in tab.itertuples()]


def edit_for(variant: Variant):
    """The geometry edit of ``variant`` for :func:`surfaces.prepare_surfaces` (None for no surgery): the operation
    in the plantar frame of the repaired segments, the joined calcaneus rebuilt as the level set of its signed
    distance on a grid of half its mean edge length (its cut faces are slivers and steps, which simplification
    cannot always keep untangled)."""
    if variant.operation == "none":
        return None

    def edit(segs, skin):
        axes = frame.plantar_frame(segs)
        if variant.operation in ("mco", "sham"):
            shift = variant.size_mm if variant.operation == "mco" else 0.0
            bones, new_skin, rep = surgery.mco(segs, skin, axes, surgery.MCOParams(shift_mm=shift))
        else:
            bones, new_skin, rep = surgery.lcl(segs, skin, axes, surgery.LCLParams(graft_mm=variant.size_mm))
        spacing = 0.5 * float(segs["calcaneus"].edges_unique_length.mean())
        bones["calcaneus"] = levelset.rebuild(bones["calcaneus"], spacing)
        rep = {k: (np.asarray(v).tolist() if isinstance(v, np.ndarray) else float(v) if isinstance(v, np.floating)
                   else v) for k, v in rep.items()}
        rep["rebuild_spacing_mm"] = spacing
        return bones, new_skin, dict(rep, operation=variant.operation)

    return edit


def ptt_params(base: standing.StandingParams, groups: list[str], tendons, path=None
               ) -> tuple[standing.StandingParams, list[str]]:
    """The flatfoot of PTT dysfunction (issue 8 §2): ``base`` with the stiffness factors of
    ``data/ptt_flatfoot.csv`` for the stabiliser groups present in the mesh (``groups``: the model's stiffness
    groups) and its tendon force factors. Returns the parameters and what the table names that this model lacks."""
    ptt = pd.read_csv(path or paths.DATA / "ptt_flatfoot.csv")
    present = {g.split("@")[1] for g in set(groups) if "@" in g}
    stab, ten = ptt[ptt.kind == "stabiliser"], ptt[ptt.kind == "tendon"]
    params = replace(
        base, stabiliser_stiffness=tuple((r.name, float(r.scale)) for r in stab.itertuples() if r.name in present),
        tendon_force_scale=tuple((r.name, float(r.scale)) for r in ten.itertuples() if r.name in tendons))
    missing = sorted(set(stab.name) - present) + sorted(set(ten.name) - set(tendons))
    return params, missing


def joint_region(mesh: containers.VolumeMesh, a: str, b: str, reach_mm: float = 3.0) -> np.ndarray:
    """Tets of the joint space between bone regions ``a`` and ``b``: every soft-tissue tet whose centroid lies
    within ``reach_mm`` of a node of each bone. The joint space is soft tissue here (chapter 1's gap stands in for
    cartilage); ligaments across the joint are left out, being some 100 times stiffer and not placed alike on
    every variant."""
    regions = list(mesh.regions)
    for name in (a, b):
        if name not in regions:
            raise KeyError(f"no bone region '{name}' in the mesh (regions: {', '.join(regions[:6])}, …)")
    near = np.asarray(mesh.materials, dtype=object)[mesh.region] == "soft_tissue"
    centroid = mesh.nodes_mm[mesh.tets].mean(axis=1)
    for name in (a, b):
        nodes = np.unique(mesh.tets[mesh.region == regions.index(name)])
        d, _ = cKDTree(mesh.nodes_mm[nodes]).query(centroid[near], distance_upper_bound=reach_mm)
        keep = np.flatnonzero(near)[np.isfinite(d)]
        near = np.zeros_like(near)
        near[keep] = True
    return np.flatnonzero(near)


def joint_stress(sm: standing.StandingModel, mesh: containers.VolumeMesh, u: np.ndarray, a: str = "talus",
                 b: str = "navicular", reach_mm: float = 3.0) -> dict:
    """Stress in the joint space of ``a`` and ``b`` (:func:`joint_region`) under the displacement ``u`` (m):
    volume-weighted mean and largest von Mises stress and mean compression (−σ_min), kPa."""
    tets = joint_region(mesh, a, b, reach_mm)
    if not len(tets):
        return {"joint_tets": 0, "joint_von_mises_mean_kPa": float("nan"), "joint_von_mises_max_kPa": float("nan"),
                "joint_compression_mean_kPa": float("nan"), "joint_volume_mm3": 0.0}
    st = standing.element_stress(sm, mesh, u)
    x = mesh.nodes_mm[mesh.tets[tets]]
    vol = np.abs(np.einsum("ij,ij->i", np.cross(x[:, 1] - x[:, 0], x[:, 2] - x[:, 0]), x[:, 3] - x[:, 0])) / 6
    vm, comp = st["von_mises_Pa"][tets] / 1e3, -st["min_principal_Pa"][tets] / 1e3
    return {"joint_tets": int(len(tets)), "joint_volume_mm3": float(vol.sum()),
            "joint_von_mises_mean_kPa": float(vm @ vol / vol.sum()), "joint_von_mises_max_kPa": float(vm.max()),
            "joint_compression_mean_kPa": float(comp @ vol / vol.sum())}


def variant_figures(sm, mesh, bones, final, hist, tendons, axes) -> dict:
    """One row of the sweep: chapter 5's key figures (:func:`standing.key_figures`) with the midfoot contact area
    and the medial / lateral forefoot shares, the arch metrics unloaded and loaded, the talonavicular joint stress,
    and whether issue 7's physics checks hold, for the end state ``final`` of the model ``sm`` on ``mesh`` (built
    from ``bones``)."""
    res = standing.plantar_result(sm, final, axes.long)
    c = standing.checks(sm, final, hist)
    rest = integrate.initial_state(sm.model)
    unloaded = arch.arch_metrics(bones, axes, standing.ground_height_mm(sm, rest, axes.origin))
    loaded = arch.arch_metrics(arch.loaded(bones, mesh.nodes_mm, final.u * 1e3), axes,
                               standing.ground_height_mm(sm, final, axes.origin))
    row = standing.key_figures(c, res)
    medial = res["medial_forefoot_share_pct"]
    row.update(midfoot_contact_area_cm2=res["regions"]["midfoot"]["contact_area_cm2"],
               medial_forefoot_share_pct=medial, lateral_forefoot_share_pct=row["forefoot_share_pct"] - medial)
    row.update({f"{k}_unloaded": v for k, v in unloaded.items()})
    row.update({f"{k}_standing": v for k, v in loaded.items()})
    row["navicular_drop_mm"] = unloaded["navicular_height_mm"] - loaded["navicular_height_mm"]
    row.update(joint_stress(sm, mesh, final.u))
    row.update(finite=c["finite"], kinetic_decays=c["kinetic_decays"])
    # issue 7: contact force and shank reaction each balance within 0.5 %, no NaN, kinetic energy decays
    row["checks_pass"] = bool(c["force_balance_error_pct"] <= 0.5 and c["reaction_balance_error_pct"] <= 0.5
                              and c["finite"] and c["kinetic_decays"])
    return row


def flatfoot_run(mesh, tendons, body_weight_N: float, axes, params: standing.StandingParams):
    """Standing on the flatfoot of ``mesh``: (model, end state, history, what the PTT table names but is missing)."""
    sm0 = standing.build(mesh, tendons, body_weight_N, axes.up, params)
    flat, missing = ptt_params(params, sm0.groups, tendons)
    sm = standing.build(mesh, tendons, body_weight_N, axes.up, flat, sm0.partial)
    final, hist, _ = integrate.simulate(sm.model, flat.dt_s, flat.t_end_s, progress=False)
    return sm, final, hist, missing


def run_variant(patient_folder, variant: Variant, settings: pipeline.Settings, folder, reuse=None, verbose: bool = False
                ) -> dict:
    """The whole pipeline on one variant, its outputs in ``folder`` (``01_surface_meshes/``,
    ``02_connective_tissue/``, ``03_volume_mesh/`` as the chapters write them, and ``figures.json``), and its row of
    figures. ``reuse`` (no surgery only): a build folder whose chapter 1–3 outputs of this patient are taken as this
    variant's (they are what the same steps give). Times per step in ``time_<step>_s``."""
    p = load_patient(patient_folder)
    folder = Path(folder)
    W = p.subject.body_weight_N
    times = {}
    t = time.perf_counter()
    if reuse is not None:
        if variant.operation != "none":
            raise ValueError(f"{variant.name}: only the variant without surgery can reuse the chapters' outputs")
        src = Path(reuse)
        s = pipeline.load_stage(p, "surfaces", src)
        c = pipeline.load_stage(p, "connective", src)
        bones, tendons, mesh = s.bones, c.tendons, pipeline.load_stage(p, "mesh", src)
        n_structures = len(c.structures)
        ch2 = json.loads((pipeline.stage_dir(p, "connective", src) / "summary.json").read_text())
        failed, swapped = ch2.get("failed_structures", ""), ch2.get("swapped_structures", "")
        times["time_reused_s"] = time.perf_counter() - t
    else:
        with _step(variant, "the operation and chapter 1 (surfaces)"):
            s = pipeline.run_surfaces(p, settings, folder / "01_surface_meshes", edit_for(variant), verbose)
        bones = s.bones
        times["time_surfaces_s"] = time.perf_counter() - t
        t = time.perf_counter()
        with _step(variant, "chapter 2 (connective tissue)"):
            ct, c = pipeline.run_connective(p, s, settings, folder / "02_connective_tissue", verbose=verbose)
        tendons, n_structures = c.tendons, len(c.structures)
        failed = ", ".join(ct.summary["failed"]) or "none"
        swapped = ", ".join(ct.summary["swaps"]) or "none"
        times["time_connective_s"] = time.perf_counter() - t
        t = time.perf_counter()
        with _step(variant, "chapter 3 (volume mesh)"):
            mesh, _, _ = pipeline.run_mesh(s, c, settings, folder / "03_volume_mesh")
        times["time_volume_mesh_s"] = time.perf_counter() - t
    t = time.perf_counter()
    axes = frame.plantar_frame(bones)
    row = {"variant": variant.name, "operation": variant.operation, "size_mm": variant.size_mm,
           "label": variant.label, "error": ""}
    with _step(variant, "standing (chapter 5) and its figures"):
        sm, final, hist, missing = flatfoot_run(mesh, tendons, W, axes, settings.standing)
        row.update(variant_figures(sm, mesh, bones, final, hist, tendons, axes))
    row.update({"n_nodes": int(len(mesh.nodes_mm)), "n_tets": int(len(mesh.tets)), "n_structures": n_structures,
                "failed_structures": failed, "swapped_structures": swapped,
                "ptt_factors_not_applied": ", ".join(missing) or "none"})
    times["time_standing_s"] = time.perf_counter() - t
    row.update(times)
    row["time_total_s"] = float(sum(times.values()))
    atomic.write_text(folder / "figures.json", json.dumps(row, indent=1, default=float) + "\n")
    return row


def _run_one(args) -> dict:
    """:func:`run_variant`, or for a variant whose pipeline stopped, a row with the reason in ``error``, its
    checks failed and no figures (the other variants go on)."""
    try:
        return run_variant(*args)
    except VariantError as exc:
        v = args[1]
        return {"variant": v.name, "operation": v.operation, "size_mm": v.size_mm, "label": v.label,
                "error": str(exc), "checks_pass": False, "n_nodes": 0, "time_total_s": float("nan")}


def sweep(patient_folder, chosen: list[Variant], settings: pipeline.Settings, folder, reuse=None, workers: int = 1,
          progress: bool = True) -> pd.DataFrame:
    """:func:`run_variant` for each variant (the one without surgery reusing ``reuse``'s chapters), ``workers``
    at a time in separate processes; one row per variant, in the order given. A variant whose pipeline stops
    is a row with the reason in ``error`` (and NaN figures), not the end of the sweep."""
    folder = Path(folder)
    if workers > 1 and len(chosen) > 1:  # the variants already share the cores: each carves and simplifies in one
        settings = replace(settings, surface=replace(settings.surface, carve_workers=1, simplify_workers=1))
    jobs = [(patient_folder, v, settings, folder / v.name, reuse if v.operation == "none" else None)
            for v in chosen]
    t0 = time.perf_counter()
    rows = {}

    def done(row):
        rows[row["variant"]] = row
        if progress:
            print(f"[sweep {time.perf_counter() - t0:6.0f} s] {row['variant']}: "
                  + (f"{row['time_total_s']:.0f} s, {row['n_nodes']:,} nodes, checks pass: {row['checks_pass']}"
                     if not row["error"] else f"stopped: {row['error']}"), flush=True)

    if workers > 1 and len(jobs) > 1:
        with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
            for row in pool.map(_run_one, jobs):
                done(row)
    else:
        for job in jobs:
            done(_run_one(job))
    return pd.DataFrame([rows[v.name] for v in chosen]).set_index("variant")


def best_variant(table: pd.DataFrame, criterion: str = "joint_von_mises_mean_kPa") -> str:
    """The operation (MCO or LCL: not no surgery, not the sham) with the lowest ``criterion`` among those whose
    physics checks pass; ties go to the first in the table. Raises if no operation qualifies."""
    ops = table[table.operation.isin(SURGERY) & table.checks_pass.astype(bool) & np.isfinite(table[criterion])]
    if not len(ops):
        raise ValueError(f"no operation passed its physics checks with a finite {criterion}")
    return str(ops[criterion].idxmin())


#: The published trends of literature.md §5 that the sweep is compared with: (trend, source, test on the table)
TRENDS = (
    ("MCO: the medial forefoot share falls as the shift grows", "Kobayashi et al. 2024 (MDCO 4/8/12 mm)",
     "mco", "medial_forefoot_share_pct", "falls"),
    ("MCO: the lateral forefoot share rises as the shift grows", "Kobayashi et al. 2024",
     "mco", "lateral_forefoot_share_pct", "rises"),
    ("MCO: the medial arch rises (navicular height, standing)", "Kobayashi et al. 2024",
     "mco", "navicular_height_mm_standing", "rises"),
    ("MCO relieves the talonavicular joint", "Wang et al. 2015 (Abaqus)", "mco", "joint_von_mises_mean_kPa", "below"),
    ("LCL relieves the talonavicular joint", "Wang et al. 2015", "lcl", "joint_von_mises_mean_kPa", "below"),
    ("LCL relieves the talonavicular joint more than MCO", "Wang et al. 2015", "lcl", "joint_von_mises_mean_kPa",
     "lcl<mco"),
)


def published_trends(table: pd.DataFrame) -> pd.DataFrame:
    """Each trend of :data:`TRENDS` checked on the sweep ``table`` (needs the no-surgery row): "falls" / "rises":
    the figure moves monotonically that way from no surgery through the operation's sizes; "below": every size
    gives less than no surgery; "lcl<mco": the smallest LCL value is below the smallest MCO value. A trend whose
    variants are not all in the table is marked not tested."""
    rows = []
    for trend, source, op, col, how in TRENDS:
        ops = table[table.operation == op].sort_values("size_mm")
        base = table.loc["none", col] if "none" in table.index else np.nan
        values = np.r_[base, ops[col].to_numpy(float)]
        tested, agrees = len(ops) > 0 and np.isfinite(values).all(), False
        if how in ("falls", "rises"):
            steps = np.diff(values)
            agrees = bool(np.all(steps < 0) if how == "falls" else np.all(steps > 0))
            shown = " → ".join(f"{v:.3g}" for v in values)
        elif how == "below":
            agrees = bool(np.all(values[1:] < base))
            shown = f"none {base:.3g}; " + ", ".join(f"{r.label} {r[col]:.3g}" for _, r in ops.iterrows())
        else:
            mco = table.loc[table.operation == "mco", col].to_numpy(float)
            tested = tested and len(mco) > 0 and np.isfinite(mco).all()
            agrees = bool(tested and values[1:].min() < mco.min())
            shown = (f"lowest LCL {values[1:].min():.3g}, lowest MCO {mco.min():.3g}" if tested
                     else "not all variants run")
        rows.append({"trend": trend, "source": source, "figure": col, "model": shown if tested else "not run",
                     "tested": bool(tested), "agrees": bool(agrees and tested)})
    return pd.DataFrame(rows).set_index("trend")


def beyond_control(table: pd.DataFrame, figures: list[str]) -> pd.DataFrame:
    """Per figure: the sham's change from no surgery (the pipeline's own, ``control``) and each operation's change,
    and ``n_beyond_control``: how many operations change it by more than the sham does. Needs the rows ``none``
    and ``sham``; without them every change is NaN and nothing counts as beyond the control."""
    have = {"none", "sham"} <= set(table.index)
    ops = [v for v in table.index if table.loc[v, "operation"] in SURGERY]
    out = pd.DataFrame(index=pd.Index(figures, name="figure"))
    base = table.loc["none", figures].astype(float) if have else pd.Series(np.nan, index=figures)
    control = (table.loc["sham", figures].astype(float) - base) if have else pd.Series(np.nan, index=figures)
    out["control"] = control
    for v in ops:
        out[v] = table.loc[v, figures].astype(float) - base
    change = out[ops].abs().to_numpy(float) if ops else np.zeros((len(figures), 0))
    out["n_beyond_control"] = (change > np.abs(control.to_numpy(float))[:, None]).sum(axis=1)
    return out
