"""Surgical planning (issue 8): the variant table, the PTT flatfoot parameters, the talonavicular joint region and
its stress on a block foot with known answers, the choice of the best variant, and the rebuilt joined bone."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import trimesh
from conftest import grid_box as _grid_box

from flatfoot import config, pipeline, standing
from flatfoot.geometry import levelset
from flatfoot.interfaces import manifold
from flatfoot.mesh import containers, node_sets, volume
from flatfoot.patient import bones as canon
from flatfoot.surfaces import simplify
from flatfoot.surgery import effects, planning


def test_the_variant_table_has_no_surgery_a_sham_three_mcos_and_three_lcls():
    vs = planning.variants()
    assert [v.name for v in vs] == ["none", "sham", "mco_4", "mco_8", "mco_12", "lcl_6", "lcl_8", "lcl_10"]
    assert [v.size_mm for v in vs if v.operation == "mco"] == [4.0, 8.0, 12.0]
    assert [v.size_mm for v in vs if v.operation == "lcl"] == [6.0, 8.0, 10.0]
    assert planning.edit_for(vs[0]) is None and callable(planning.edit_for(vs[1]))


def test_an_unknown_operation_is_refused_naming_the_file(tmp_path):
    f = tmp_path / "variants.csv"
    f.write_text("name,operation,size_mm,label,source\nx,osteotomy,4,X,\n")
    with pytest.raises(ValueError, match=r"variants\.csv.*osteotomy"):
        planning.variants(f)


def test_ptt_params_scale_the_stabilisers_present_and_name_the_missing_ones():
    groups = ["soft_tissue", "bone", "ligament@spring_ligament", "fascia@plantar_fascia", "ligament"]
    p, missing = planning.ptt_params(standing.StandingParams(), groups, {"tibialis_posterior": {}, "achilles": {}})
    assert dict(p.stabiliser_stiffness) == {"spring_ligament": 0.1, "plantar_fascia": 0.1}
    assert dict(p.tendon_force_scale) == {"tibialis_posterior": 0.25}
    assert set(missing) == {"long_plantar", "short_plantar", "superficial_deltoid", "talocalcaneal_interosseous"}
    _, missing = planning.ptt_params(standing.StandingParams(), groups, {"achilles": {}})
    assert "tibialis_posterior" in missing


@pytest.fixture(scope="module")
def joint_block():
    """Soft tissue x −20…20 with a 'talus' block (x −16…−2) and a 'navicular' block (x 2…16): a 4 mm joint; a
    'tibia' post beside them holds the block at its top (z = 10)."""
    skin = _grid_box([-20, -10, -10], [20, 10, 10], 2.0)
    talus = _grid_box([-16, -6, -6], [-2, 6, 6], 2.0)
    navicular = _grid_box([2, -6, -6], [16, 6, 6], 2.0)
    tibia = _grid_box([-18, 8, 2], [-14, 10, 10], 2.0)
    plc = volume.build_plc(skin, {"talus": talus, "navicular": navicular, "tibia": tibia}, {})
    mesh, _ = volume.tetrahedralize(plc, containers.MeshParams(radius_edge=1.6, min_dihedral_deg=10.0))
    node_sets.node_sets(mesh, plc, np.array([0, 0, 10.0]), np.array([0, 0, 1.0]), np.array([0, 0, 1.0]), {},
                     node_sets.NodeSetParams(plantar_max_height_mm=1.0))
    return mesh


def test_the_joint_region_is_the_soft_tissue_between_the_two_bones(joint_block):
    mesh = joint_block
    tets = planning.joint_region(mesh, "talus", "navicular", reach_mm=3.0)
    c = mesh.nodes_mm[mesh.tets].mean(axis=1)
    soft = np.asarray(mesh.materials, dtype=object)[mesh.region] == "soft_tissue"
    # every selected tet is soft tissue with its centroid in the slab between the bones' faces, widened by the
    # reach; and every soft tet well inside the joint space (x within ±1, over the bones' faces) is selected
    assert len(tets) and soft[tets].all()
    assert np.all(np.abs(c[tets, 0]) < 2.0 + 3.0)
    core = np.flatnonzero(soft & (np.abs(c[:, 0]) < 1.0) & np.all(np.abs(c[:, 1:]) < 5.0, axis=1))
    assert len(core) and set(core) <= set(tets)
    far = np.flatnonzero(soft & (c[:, 1] < -9.0))  # beside the blocks, > 3 mm from them
    assert not set(far) & set(tets)
    with pytest.raises(KeyError, match="cuboid"):
        planning.joint_region(mesh, "talus", "cuboid")


def test_joint_stress_of_a_uniform_compression_is_hookes_law(joint_block):
    mesh = joint_block
    sm = standing.build(mesh, {}, 10.0, np.array([0, 0, 1.0]))
    e = 1e-3
    u = np.zeros_like(sm.model.nodes)
    u[:, 0] = -e * sm.model.nodes[:, 0]  # ε_xx = −e everywhere: compression across the joint
    out = planning.joint_stress(sm, mesh, u.ravel(), "talus", "navicular", 3.0)
    m = sm.materials["soft_tissue"]
    assert out["joint_tets"] == len(planning.joint_region(mesh, "talus", "navicular", 3.0))
    assert out["joint_von_mises_mean_kPa"] == pytest.approx(2 * m.mu * e / 1e3, rel=1e-9)
    assert out["joint_von_mises_max_kPa"] == pytest.approx(2 * m.mu * e / 1e3, rel=1e-9)
    assert out["joint_compression_mean_kPa"] == pytest.approx((m.lam + 2 * m.mu) * e / 1e3, rel=1e-9)
    # the region's volume: the tets' volumes summed, at most the slab's (x within the reach of both faces)
    assert 0 < out["joint_volume_mm3"] <= (2 * 1.0 + 2 * 3.0) * 20 * 20


def test_a_bone_joined_with_a_step_is_rebuilt_closed_and_close_to_it():
    a = trimesh.creation.box([40.0, 20.0, 20.0])
    b = trimesh.creation.box([20.0, 20.0, 20.0]).apply_translation([25.0, 6.0, 0.0])  # a 6 mm step at the joint
    joined = manifold.union([a, b]).apply_translation([0.1234, 0.2345, 0.3456])  # faces off the grid's planes
    out = levelset.rebuild(joined, 0.5)
    assert out.is_watertight and out.body_count == 1 and out.is_winding_consistent
    assert out.volume == pytest.approx(joined.volume, rel=0.01)
    _, d, _ = trimesh.proximity.closest_point(joined, out.vertices)
    assert d.mean() < 0.1 * 0.5  # the faces stay put; only the edges and corners are rounded, by about the spacing
    assert simplify.hausdorff_mm(joined, out) < 2 * 0.5


def _sweep_table(medial, joint):
    names = ["none", "mco_4", "mco_8", "mco_12", "lcl_6", "lcl_8", "lcl_10"]
    ops = ["none", "mco", "mco", "mco", "lcl", "lcl", "lcl"]
    sizes = [0, 4, 8, 12, 6, 8, 10]
    return pd.DataFrame({"operation": ops, "size_mm": sizes, "label": names, "medial_forefoot_share_pct": medial,
                         "lateral_forefoot_share_pct": [20, 21, 22, 23, 20, 20, 20],
                         "navicular_height_mm_standing": [40, 41, 40, 42, 41, 41, 41],
                         "joint_von_mises_mean_kPa": joint, "checks_pass": True}, index=names)


def test_the_sweep_figure_is_written(tmp_path):
    from flatfoot.surgery import figures as planning_figures

    t = _sweep_table([30, 28, 26, 25, 29, 29, 29], [10, 9, 8, 7, 6, 5, 9.5])
    t.loc["lcl_6", "checks_pass"] = False
    out = planning_figures.sweep(t, tmp_path / "sweep.png", best="lcl_8")
    assert out.exists() and out.stat().st_size > 10_000
    band = pd.Series({"medial_forefoot_share_pct": 0.5, "joint_von_mises_mean_kPa": 0.2})
    assert planning_figures.sweep(t, tmp_path / "band.png", band=band).stat().st_size > 10_000


def test_a_variant_whose_pipeline_stops_is_a_row_naming_the_step_and_the_sweep_goes_on(phantom_dir, tmp_path,
                                                                                         monkeypatch):
    from flatfoot.surfaces.repair import SurfaceError

    def refuse(*args, **kwargs):
        raise SurfaceError("calcaneus.stl: the bone lies 60% outside the skin")

    monkeypatch.setattr(pipeline.surfaces, "prepare_surfaces", refuse)
    vs = {v.name: v for v in planning.variants()}
    settings = config.Profile().settings()
    table = planning.sweep(phantom_dir, [vs["mco_8"], vs["lcl_6"]], settings, tmp_path, workers=1, progress=False,
                           params=planning.SweepParams(method="remesh", noise_runs=0))
    assert list(table.index) == ["mco_8", "lcl_6"] and not table.checks_pass.any()
    assert table.loc["mco_8", "error"] == ("MCO 8 mm: the operation and chapter 1 (surfaces): SurfaceError: "
                                           "calcaneus.stl: the bone lies 60% outside the skin")
    with pytest.raises(ValueError, match="no operation"):
        effects.best_variant(table.assign(joint_von_mises_mean_kPa=np.nan))
    assert not (tmp_path / "mco_8" / "figures.json").exists()  # nothing half-written for a stopped variant


@pytest.mark.parametrize("name", ["sham", "mco_12", "lcl_10"])
def test_each_operation_on_the_phantom_leaves_one_clean_calcaneus_and_moves_only_what_it_should(phantom, name):
    from flatfoot.patient import frame
    from flatfoot.surfaces import repair, segments

    repaired = {n: repair.repair_surface(m, n)[0] for n, m in phantom.bones.items()}
    segs = segments.build_segments(repaired, canon.segment_table())
    v = {x.name: x for x in planning.variants()}[name]
    bones, skin, rep = planning.edit_for(v)(segs, phantom.skin)
    calc = bones["calcaneus"]
    assert calc.is_watertight and calc.is_winding_consistent and calc.body_count == 1 and calc.volume > 0
    assert rep["operation"] == v.operation and rep["rebuild_spacing_mm"] > 0
    for n in ("tibia", "fibula", "talus"):  # the hindfoot above the calcaneus never moves
        assert bones[n] is segs[n]
    moved = {n for n in segs if n != "calcaneus" and not np.array_equal(bones[n].vertices, segs[n].vertices)}
    axes = frame.plantar_frame(segs)
    if v.operation in ("mco", "sham"):
        assert moved == set()
        # the joined bone keeps the two fragments' volume (the rebuild rounds the step at the cut a little)
        assert calc.volume == pytest.approx(segs["calcaneus"].volume, rel=0.01)
        shift = v.size_mm if v.operation == "mco" else 0.0
        assert rep["shift_mm"] == shift
        assert (calc.center_mass - segs["calcaneus"].center_mass) @ axes.medial == pytest.approx(
            shift * rep["tuberosity_volume_mm3"] / segs["calcaneus"].volume, rel=0.05, abs=0.05)
    else:
        assert moved == set(segs) - {"tibia", "fibula", "talus", "calcaneus"}  # the whole forefoot turns
        assert calc.volume > segs["calcaneus"].volume  # the graft adds bone
    moved_skin = np.linalg.norm(skin.vertices - phantom.skin.vertices, axis=1) > 0
    if v.operation == "sham":
        assert not moved_skin.any()  # no shift: the skin stays exactly
    else:
        assert 0 < moved_skin.sum() < len(moved_skin)  # the skin follows locally, not everywhere
