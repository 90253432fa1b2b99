"""Every ligament, tendon and fascia band of the anatomy tables placed on one patient's bones, in order, then
checked."""

from __future__ import annotations

import time

import numpy as np
import pandas as pd
import trimesh
from scipy.spatial import cKDTree

from flatfoot.connective.attachments import Obstacles
from flatfoot.connective.checks import check, table
from flatfoot.connective.placement import (
    _fascia,
    _fascia_course,
    _fascia_ladder,
    _ligament,
    _Placer,
    _reserve_insertion,
    _tendon,
    _thinned,
)
from flatfoot.connective.rip_up import _rip_up, _rip_up_ligament
from flatfoot.connective.structures import (
    ConnectiveError,
    ConnectiveParams,
    ConnectiveTissue,
    Structure,
)
from flatfoot.patient import anatomy
from flatfoot.patient.frame import plantar_frame


def placement_order(ligs: pd.DataFrame, bones: dict[str, trimesh.Trimesh]) -> list:
    """The ligament rows in the order they are placed, deepest first: the interosseous plugs, then the ``deep``
    ligaments of the table (in a joint's wall, against a third bone), then the rest; within each, the closest
    bones first (least vertex-to-vertex gap), so the longest spans come last. Ties keep the table's order."""
    gaps = {}
    for r in ligs.itertuples():
        key = (r.bone_a, r.bone_b)
        if key not in gaps:
            gaps[key] = float(cKDTree(bones[r.bone_b].vertices).query(bones[r.bone_a].vertices)[0].min())
    return sorted(ligs.itertuples(), key=lambda r: (r.side != "interosseous", not r.deep, gaps[(r.bone_a, r.bone_b)]))


def build(bones: dict[str, trimesh.Trimesh], skin: trimesh.Trimesh, cut_point: np.ndarray, cut_normal: np.ndarray,
          body_weight_N: float, params: ConnectiveParams | None = None, overrides: pd.DataFrame | None = None,
          folder=None, strict: bool = True, verbose: bool = True,
          kinds: tuple[str, ...] = ("ligament", "tendon", "fascia")) -> ConnectiveTissue:
    """All ligaments, tendons and fascia bands of the tables on these (chapter-1) surfaces.

    ``overrides`` (optional, from the patient folder's ``attachments.csv``): rows ``structure, end, x_mm, y_mm,
    z_mm`` placing that end's attachment at the bone vertex nearest to the point. Raises
    :class:`ConnectiveError` naming the structure whose rule cannot be met; with ``strict=False`` such structures
    are left out and listed with the reason in ``summary["failed"]`` instead. ``kinds`` limits the build to some of
    ligament / tendon / fascia (the counts of the others are then 0); the tendons' insertion patches are kept free
    of ligaments in any case.
    """
    p = params or ConnectiveParams()
    t0 = time.perf_counter()
    axes = plantar_frame(bones)
    scale = anatomy.foot_scale(bones, axes)
    segs = set(bones)
    ligs, tens, ways, fas = (anatomy.ligaments(segs, folder), anatomy.tendons(segs, folder),
                             anatomy.tendon_waypoints(segs, folder), anatomy.fascia(segs, folder))
    ligs = ligs if "ligament" in kinds else ligs.iloc[:0]
    all_tendons, tens = tens, tens if "tendon" in kinds else tens.iloc[:0]
    fas = fas if "fascia" in kinds else fas.iloc[:0]
    obstacles = Obstacles(bones)
    placer = _Placer(bones, skin, axes, obstacles, p, scale, overrides)
    cut_normal = np.asarray(cut_normal, float) / np.linalg.norm(cut_normal)
    for name, mesh in bones.items():  # faces at the shank cut take no attachment: a structure there would touch
        height = (mesh.vertices[mesh.faces] - cut_point) @ cut_normal  # the cap, which is part of the skin's cap
        placer.used[name] |= height.max(axis=1) > -p.cap_margin_mm * scale
    out: dict[str, Structure] = {}

    failed: dict[str, str] = {}

    def add(name: str, make, *args, how: str = "") -> Structure | None:
        try:
            s = make(*args)
        except ConnectiveError as exc:
            failed[name] = f"{failed[name]}; {how}: {exc}" if name in failed else str(exc)
            return None
        failed.pop(name, None)
        out[s.name] = s
        obstacles.add(s.name, s.mesh, s.patch_ranges)
        return s

    def give_up() -> None:
        if strict and failed:
            raise ConnectiveError(next(iter(failed.values())))

    order = placement_order(ligs, bones)
    # first the shapes that fit the tissue best: plugs and straps, then the fascia as straps (the most superficial
    # plantar layer: a strap under the sole needs the tissue above the skin's clearance), then the tendons (they
    # carry the loads; their insertion patches are reserved before any ligament); what found no clean strap is then
    # run as a round band. Without the reservation, the default foot's tibialis posterior lost its insertion on the
    # navicular to a ligament after a change of chapter 1's surfaces by a few hundredths of a millimetre. The
    # reservation holds whether or not the tendons are built, so the ligaments are placed alike either way.
    reserved = {row.tendon: _reserve_insertion(row, placer) for row in all_tendons.itertuples()}
    for row in order:
        add(row.ligament, _ligament, row, placer)
    _log(f"{len(ligs) - len(failed)} of {len(ligs)} ligaments as plugs and straps", t0, verbose)
    for row in fas.itertuples():
        add(row.band, _fascia, row, placer)
    _log(f"{len(fas)} fascia bands as straps", t0, verbose)
    for row in tens.itertuples():
        add(row.tendon, _tendon, row, ways[ways.tendon == row.tendon], placer, np.asarray(cut_point, float),
            cut_normal, reserved[row.tendon])
    _log(f"{len(tens)} tendons", t0, verbose)
    for row in order:
        if row.ligament in failed and row.side != "interosseous":
            add(row.ligament, _ligament, row, placer, "band", how="as a round band")
    for row in fas.itertuples():
        if row.band in failed:
            add(row.band, _fascia, row, placer, "band", how="as a round band")
    # last, what is still missing as a strap of min_thickness_fraction of its table thickness: the thinnest a
    # strap may become under thin skin; between crowded bones a thinner strap needs less free tissue above its
    # patches and crosses less. Placed last, so it changes nothing placed before.
    thinned: dict[str, str] = {}  #: why each thinned strap found no placement at its table thickness
    for row in order:
        if row.ligament in failed and row.side != "interosseous":
            why = failed[row.ligament]
            if add(row.ligament, _thinned, row, placer, how=f"as a strap of {p.min_thickness_fraction:g} × its "
                                                               "thickness"):
                thinned[row.ligament] = why
    # last of all, what is still missing as a rim plug: fibres across the joint gap at its rim on the ligament's side,
    # for a joint whose surface on that side is taken or lies under too little tissue (the midfoot's crowded bones).
    # Shorter than the ligament it stands for (it spans the gap, not the joint's outside); placed last, so it changes
    # nothing placed before.
    rims: dict[str, str] = {}  #: why each rim plug found no strap, band or thinned strap
    for row in order:
        if row.ligament in failed and row.side != "interosseous":
            why = failed[row.ligament]
            if add(row.ligament, _ligament, row, placer, "rim", how=f"as a plug at the joint's {row.side} rim"):
                rims[row.ligament] = why
    _log("round bands, thinner straps and rim plugs", t0, verbose)
    # last of all, each ligament or fascia band still missing may take the room of a placed ligament near it
    # ("rip-up and re-place", as in wire routing): that one is lifted, the missing one placed by the shapes above in
    # turn, then the lifted one placed again the same way. Kept only where both are placed, else undone exactly; so
    # every structure stays clean of all the others and no count falls. Operated feet lost a ligament to a
    # neighbour placed first that had room elsewhere (chapter 7).
    swaps: dict[str, list[str]] = {}  #: each structure placed by lifting a ligament: that one, its shape before
    by_name, k = {row.ligament: row for row in order}, p.rip_up_neighbours

    def record(done) -> None:
        if done is None:
            return
        (s_new, _), (s_old, why_old), shape_before = done
        swaps[s_new.name] = [s_old.name, shape_before]
        for s_, why in ((s_new, failed.pop(s_new.name)), (s_old, why_old)):
            thinned.pop(s_.name, None)
            rims.pop(s_.name, None)
            if s_.thickness_fraction < 1:
                thinned[s_.name] = why
            if s_.shape == "rim":
                rims[s_.name] = why

    def log(msg: str) -> None:
        _log(msg, t0, verbose)

    for row in order:
        if k > 0 and row.ligament in failed and row.side != "interosseous":
            record(_rip_up_ligament(row, by_name, out, placer, obstacles, k, log))
    for row in fas.itertuples():  # a band lifts any ligament near its course (it runs under the bones)
        if k > 0 and row.band in failed:
            record(_rip_up(row.band, lambda row=row: _fascia_ladder(row, placer), _fascia_course(row, placer), None,
                           by_name, out, placer, obstacles, k, log))
    _log(f"{len(swaps)} placed by lifting a ligament", t0, verbose)
    give_up()
    out = {name: out[name] for name in list(ligs.ligament) + list(tens.tendon) + list(fas.band) if name in out}
    checks = check(out, bones, skin)
    tab = table(out).join(checks)
    _log("checked", t0, verbose)
    forces = anatomy.scaled_tendon_forces(body_weight_N)
    lig = tab[tab.kind == "ligament"]
    summary = {
        "n_ligaments": int((tab.kind == "ligament").sum()),
        "n_tendons": int((tab.kind == "tendon").sum()),
        "n_fascia_bands": int((tab.kind == "fascia").sum()),
        "ligament_length_min_mm": float(lig.length_mm.min()),
        "ligament_length_max_mm": float(lig.length_mm.max()),
        "n_intersections": int((tab.self_intersecting_faces + tab.bone_crossing_faces + tab.skin_crossing_faces).sum()
                               + tab.structure_crossing_faces.sum() // 2),
        "tendon_force_total_N": float(sum(forces[n] for n in tens.tendon)),
        "body_weight_N": float(body_weight_N),
        "foot_scale": scale,
        "n_failed": len(failed),
        "n_thinned": len(thinned),
        "thinned": thinned,
        "n_rim_plugs": len(rims),
        "rim_plugs": rims,
        "n_swaps": len(swaps),
        "swaps": swaps,
        "failed": failed,
        "connective_time_s": time.perf_counter() - t0,
    }
    return ConnectiveTissue(out, axes, scale, tab, summary)


def _log(msg: str, t0: float, verbose: bool) -> None:
    if verbose:
        print(f"[connective {time.perf_counter() - t0:6.1f} s] {msg}", flush=True)
