"""The morph of an unoperated mesh by an operation's bone motion (issue 35 §1–2), on a block foot whose answers are
known: an identity edit is the identity, a rigid motion of everything is reproduced exactly, a sliding bone moves
alone and the tissue follows without inverting, a collapsing joint is refused, and the bones' motions are the
edits'."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import grid_box as _grid_box

from flatfoot.mesh import containers, node_sets, volume
from flatfoot.patient.frame import FootAxes
from flatfoot.surgery import edits, morph, planning

UP = np.array([0.0, 0.0, 1.0])
AXES = FootAxes(origin=np.zeros(3), up=UP, long=np.array([1.0, 0, 0]), medial=np.array([0, 1.0, 0]))
NODE_PARAMS = node_sets.NodeSetParams(plantar_max_height_mm=1.0)


@pytest.fixture(scope="module")
def block():
    """Soft tissue x −20…20 with a 'calcaneus' (x −16…−2), a 'navicular' (x 2…16) and a 'tibia' post cut at z = 10,
    a 'fascia' band under them; returns (mesh, the bones' surfaces)."""
    skin = _grid_box([-20, -10, -10], [20, 10, 10], 2.0)
    bones = {"calcaneus": _grid_box([-16, -6, -4], [-2, 6, 6], 2.0),
             "navicular": _grid_box([2, -6, -4], [16, 6, 6], 2.0),
             "tibia": _grid_box([-18, 8, 2], [-14, 10, 10], 2.0)}
    fascia = _grid_box([-16, -4, -8], [16, 4, -6], 2.0)
    plc = volume.build_plc(skin, bones, {"fascia_band": ("fascia", fascia)})
    mesh, _ = volume.tetrahedralize(plc, containers.MeshParams(radius_edge=1.6, min_dihedral_deg=10.0))
    node_sets.node_sets(mesh, plc, np.array([0, 0, 10.0]), UP, UP, {}, NODE_PARAMS)
    return mesh, bones


def _slide(t, moving=("navicular",), offset=1e3):
    """An osteotomy that cuts nothing of the calcaneus (its plane far away) and moves ``moving`` whole by ``t``."""
    return edits.Osteotomy("mco", "calcaneus", np.array([1.0, 0, 0]), offset, +1, tuple(moving),
                           translation_mm=np.asarray(t, float))


def _nodes(mesh, name):
    return np.unique(mesh.tets[mesh.region == mesh.regions.index(name)])


def test_an_osteotomy_that_moves_nothing_returns_the_unoperated_mesh_itself(block):
    mesh, _ = block
    m = morph.morph(mesh, _slide([0.0, 0.0, 0.0]), UP, NODE_PARAMS)
    assert m.mesh is mesh and not m.displacement_mm.any()
    assert m.report["moved_node_fraction"] == 0 and m.report["reused_node_fraction"] == 1.0
    sham = planning.osteotomy_for(planning.Variant("sham", "sham", 0.0, "sham"), {"calcaneus": block[1]["calcaneus"]},
                                  AXES)
    assert not sham.moves_anything()


def test_a_rigid_motion_of_every_bone_moves_every_node_by_it(block):
    mesh, _ = block
    t = np.array([0.7, -1.3, 0.4])
    m = morph.morph(mesh, _slide(t, ("navicular", "tibia"), offset=-1e3), UP, NODE_PARAMS,
                    params=morph.MorphParams(steps=2))
    assert np.abs(m.displacement_mm - t).max() < 1e-9  # linear elasticity reproduces a rigid motion exactly
    assert m.report["min_volume_ratio"] == pytest.approx(1.0, abs=1e-12)
    assert m.report["max_volume_ratio"] == pytest.approx(1.0, abs=1e-12)


def test_a_sliding_bone_moves_alone_and_the_tissue_follows_without_inverting(block):
    mesh, _ = block
    t = np.array([0.0, 2.0, 0.0])  # along the 4 mm joint's faces
    m = morph.morph(mesh, _slide(t), UP, NODE_PARAMS, params=morph.MorphParams(joint_reach_mm=0.0))
    u = m.displacement_mm
    nav, calc, tib = (_nodes(mesh, n) for n in ("navicular", "calcaneus", "tibia"))
    assert np.allclose(u[nav], t, rtol=0, atol=1e-12)  # placed where the motion puts it
    assert not u[calc].any() and not u[tib].any()  # the bones that stay are not touched to the last bit
    soft = np.setdiff1d(np.arange(len(u)), np.r_[nav, calc, tib])
    # the tissue follows, about as far as the bone (elasticity has no maximum principle: a little beyond it)
    assert 0 < np.abs(u[soft, 1]).max() < 1.1 * 2.0
    assert 0.05 < m.report["min_volume_ratio"] < 1 < m.report["max_volume_ratio"]
    assert m.report["moved_node_fraction"] == pytest.approx((np.linalg.norm(u, axis=1) > 1e-9).mean())
    assert len(m.mesh.node_sets["plantar"]) > 0 and m.mesh.node_sets["fixed"] is mesh.node_sets["fixed"]
    assert mesh.nodes_mm is not m.mesh.nodes_mm and not np.shares_memory(mesh.nodes_mm, m.mesh.nodes_mm)


def test_the_joint_surfaces_follow_the_extension_within_the_reach(block):
    mesh, _ = block
    m = morph.morph(mesh, _slide([0.0, 2.0, 0.0]), UP, NODE_PARAMS, params=morph.MorphParams(joint_reach_mm=2.5))
    u, x = m.displacement_mm, mesh.nodes_mm
    nav, calc = _nodes(mesh, "navicular"), _nodes(mesh, "calcaneus")
    face_nav = nav[np.isclose(x[nav, 0], 2.0)]  # 4 mm from the calcaneus's face: outside the reach
    assert np.allclose(u[face_nav], [0, 2.0, 0], rtol=0, atol=1e-12)
    far = nav[x[nav, 0] > 10]
    assert np.allclose(u[far], [0, 2.0, 0], rtol=0, atol=1e-12)
    m2 = morph.morph(mesh, _slide([0.0, 2.0, 0.0]), UP, NODE_PARAMS, params=morph.MorphParams(joint_reach_mm=4.5))
    near = nav[np.isclose(x[nav, 0], 2.0)]  # now within the reach: placed by the extension, less than the bone
    assert np.all(np.abs(m2.displacement_mm[near, 1]) < 2.0)
    assert np.abs(m2.displacement_mm[calc]).max() > 0  # and the calcaneus's face moves a little toward it


def test_a_joint_driven_shut_is_refused_naming_the_regions(block):
    mesh, _ = block
    with pytest.raises(morph.MorphError, match=r"soft_tissue.*blend_mm"):
        morph.morph(mesh, _slide([-5.0, 0.0, 0.0]), UP, NODE_PARAMS, params=morph.MorphParams(joint_reach_mm=0.0))


def test_a_noise_jitter_moves_every_node_but_the_fixed_ones(block):
    mesh, _ = block
    rng = np.random.default_rng(1)
    j = rng.normal(0, 1e-4, mesh.nodes_mm.shape)
    m = morph.morph(mesh, _slide([0.0, 0.0, 0.0]), UP, NODE_PARAMS, jitter_mm=j)
    fixed = mesh.node_sets["fixed"]
    assert len(fixed) and not m.displacement_mm[fixed].any()
    free = np.setdiff1d(np.arange(len(j)), fixed)
    assert np.abs(m.displacement_mm[free] - j[free]).max() < 1e-12


def test_the_bone_surfaces_move_with_their_nodes_and_a_foreign_surface_is_refused(block):
    mesh, bones = block
    t = np.array([0.0, 1.5, 0.0])
    m = morph.morph(mesh, _slide(t), UP, NODE_PARAMS, params=morph.MorphParams(joint_reach_mm=0.0))
    moved = morph.move_bones(bones, mesh, m)
    for name in ("calcaneus", "tibia"):  # the bones that stay, to the last bit
        assert np.array_equal(moved[name].vertices, bones[name].vertices)
    assert np.allclose(moved["navicular"].vertices - bones["navicular"].vertices, t, atol=1e-12)
    with pytest.raises(ValueError, match="'talus'.*do not belong together"):
        morph.move_bones({"talus": trimesh.creation.icosphere(radius=3.0)}, mesh, m)


def test_the_cut_bones_weight_is_a_step_or_a_smooth_blend_across_the_plane():
    cut = edits.Osteotomy("mco", "calcaneus", np.array([1.0, 0, 0]), 0.0, -1, translation_mm=np.array([0, 5.0, 0]))
    x = np.c_[[-10.0, -5.0, -1e-3, 0.0, 5.0, 10.0], np.zeros((6, 2))]
    assert list(cut.weight(x, "calcaneus")) == [1, 1, 1, 0, 0, 0]  # the moving side: x·n < offset
    w = cut.weight(x, "calcaneus", blend_mm=10.0)
    assert w[0] == 1 and w[1] == 1 and w[3] == 0.5 and w[4] == 0 and w[5] == 0 and 0.5 < w[2] < 1
    assert not cut.weight(x, "talus").any()
    assert np.array_equal(cut.move(x, "talus"), x)
    assert np.allclose(cut.move(x, "calcaneus", 10.0)[:, 1], 5 * w)


def test_the_lcl_turn_is_rigid_about_the_vertical_axis_through_its_pivot():
    pivot, angle = np.array([3.0, -2.0, 1.0]), np.radians(12.0)
    cut = edits.Osteotomy("lcl", "calcaneus", np.array([1.0, 0, 0]), 0.0, +1, ("navicular",), pivot_mm=pivot,
                          axis=UP, angle_rad=angle)
    x = np.random.default_rng(0).uniform(-30, 30, (50, 3))
    y = cut.move(x, "navicular")
    r0, r1 = np.linalg.norm((x - pivot)[:, :2], axis=1), np.linalg.norm((y - pivot)[:, :2], axis=1)
    assert np.allclose(r0, r1) and np.allclose(x[:, 2], y[:, 2])
    a0 = np.arctan2((x - pivot)[:, 1], (x - pivot)[:, 0])
    a1 = np.arctan2((y - pivot)[:, 1], (y - pivot)[:, 0])
    assert np.allclose(np.angle(np.exp(1j * (a1 - a0))), angle)  # long turned toward medial (= up × long)


def test_the_talar_heads_centre_is_the_sphere_of_its_joint_surface():
    c = np.array([10.0, -4.0, 30.0])
    talus = trimesh.creation.icosphere(subdivisions=3, radius=15.0).apply_translation(c)
    navicular = trimesh.creation.icosphere(subdivisions=3, radius=8.0).apply_translation(c + [24.0, 0, 0])
    axes = AXES
    got = edits.talar_head_centre({"talus": talus, "navicular": navicular}, axes)
    assert np.allclose(got, c, atol=1e-6)
    alone = edits.talar_head_centre({"talus": talus}, axes)  # no navicular: the distal fifth's centroid
    assert alone[0] > c[0] + 5


def test_the_fascias_strain_is_its_stretch_along_the_band(block):
    mesh, _ = block
    e = 2e-3
    u = np.zeros_like(mesh.nodes_mm)
    u[:, 0] = e * mesh.nodes_mm[:, 0] * 1e-3  # m: ε_xx = e, the band runs along x
    got = planning.fascia_strain(mesh, u.ravel())
    # the band's axis is its tets' principal axis: x to within the mesh's asymmetry (cos² off 1 by < 1e-5)
    assert got["n_fascia_bands"] == 1 and got["plantar_fascia_strain_pct"] == pytest.approx(100 * e, rel=1e-5)
    u = np.zeros_like(mesh.nodes_mm)
    u[:, 1] = e * mesh.nodes_mm[:, 1] * 1e-3  # across the band: no axial strain
    assert abs(planning.fascia_strain(mesh, u.ravel())["plantar_fascia_strain_pct"]) < 1e-6
