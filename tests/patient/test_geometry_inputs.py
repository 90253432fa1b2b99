"""Phantom, foot frame, signed gaps and the input inventory: numbers checked against known answers."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from flatfoot.geometry import proximity
from flatfoot.patient import bones as canon
from flatfoot.patient import frame, inventory
from flatfoot.patient.phantom import write_phantom


def test_phantom_is_byte_identical(tmp_path):
    """Its time is a benchmark row (``make bench``), not a test."""
    a = write_phantom(tmp_path / "a")
    b = write_phantom(tmp_path / "b")
    files = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert len(files) == len(canon.CANONICAL_BONES) + 3  # + patient.toml, the skin, the synthetic platform file
    assert {"patient.toml", "skin/skin.stl", "pressure/platform.csv"} <= {str(f) for f in files}
    for f in files:
        assert (a / f).read_bytes() == (b / f).read_bytes(), f


def test_phantom_is_a_clean_foot(phantom):
    assert set(phantom.bones) == set(canon.CANONICAL_BONES)
    assert all(m.is_watertight and m.volume > 0 for m in phantom.surfaces().values())
    gaps = proximity.nearest_neighbours(phantom.bones)
    assert min(g for _, g in gaps.values()) > 1.0, "phantom bones are separated by soft tissue"
    clearance = proximity.skin_clearance(phantom.bones, phantom.skin)
    assert min(clearance.values()) > 1.0, "every phantom bone lies inside the skin"
    axes = frame.foot_axes(phantom.bones)
    # the phantom is built in x anterior, y medial, z up; its tibia stands 4 mm medial of the talus (3.5°)
    np.testing.assert_allclose(np.c_[axes.long, axes.medial, axes.up].T @ np.c_[axes.long, axes.medial, axes.up],
                               np.eye(3), atol=1e-12)
    assert np.linalg.det(np.c_[axes.long, axes.medial, axes.up]) == pytest.approx(1.0)
    np.testing.assert_allclose(axes.up, [0, 0.061, 0.998], atol=0.01)
    np.testing.assert_allclose(axes.long, [1, 0, 0], atol=0.02)
    assert 230 < frame.foot_length_mm(phantom.bones, phantom.skin) < 255


def test_signed_gap_matches_a_sphere():
    r = 10.0
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=r)
    rng = np.random.default_rng(0)
    d = rng.normal(size=(200, 3))
    d /= np.linalg.norm(d, axis=1)[:, None]
    radii = rng.uniform(2.0, 18.0, size=200)
    got = proximity.signed_gap(d * radii[:, None], sphere)
    # exact answer |p| − r, up to the tessellation's sagitta (< 0.01 mm at this subdivision)
    np.testing.assert_allclose(got, radii - r, atol=0.02)


def test_signed_gap_takes_an_open_surface_side_from_its_orientation():
    """A skin cut open (a sphere without its top cap): points whose closest surface point is away from the opening
    keep the closed sphere's side and distance |p| − r."""
    r = 10.0
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=r)
    open_ = sphere.submesh([np.flatnonzero(sphere.triangles_center[:, 2] < 6.0)], append=True)
    assert not open_.is_watertight
    pts = np.array([[0, 0, -5.0], [0, 0, -12.0], [3.0, 0, 0], [0, 12.0, 3.0], [0, -4.0, 2.0]])
    np.testing.assert_allclose(proximity.signed_gap(pts, open_), np.linalg.norm(pts, axis=1) - r, atol=0.02)


def test_min_gap_of_two_spheres_and_an_overlap():
    a = trimesh.creation.icosphere(subdivisions=4, radius=5.0)
    b = a.copy()
    b.apply_translation([12.0, 0, 0])
    assert proximity.min_gap(a, b) == pytest.approx(2.0, abs=0.05)
    b.apply_translation([-3.5, 0, 0])  # centres 8.5 mm apart: 1.5 mm overlap
    assert proximity.min_gap(a, b) == pytest.approx(-1.5, abs=0.05)
    b.apply_translation([40.0, 0, 0])
    assert proximity.min_gap(a, b) == np.inf


def test_signed_gap_agrees_with_trimesh_ray_test(default_patient):
    """Cross-check libigl's signed distance with trimesh's independent closest-point + ray-casting one."""
    a, b = default_patient.bones["cuboid"], default_patient.bones["lateral_cuneiform"]
    pts = a.vertices[::7]
    ours = proximity.signed_gap(pts, b)
    theirs = -trimesh.proximity.signed_distance(b, pts)  # trimesh: positive inside
    np.testing.assert_allclose(ours, theirs, atol=1e-6)


def test_default_foot_inventory_matches_its_source(default_patient):
    p = default_patient
    table = inventory.surface_table(p)
    summary = inventory.patient_summary(p, table)
    assert summary["n_bones"] == 28 and summary["n_surfaces"] == 29
    # SOURCE.md: every bone but distal phalanx 5 (a stray sliver) is one closed shell; the skin is open at the hip
    assert not summary["all_inputs_watertight"]
    assert table.loc["distal_phalanx_5", "components"] == 2 and not table.loc["skin", "watertight"]
    # SOURCE.md: foot length on the skin 246.8 mm (our axis is the bones' heel→forefoot line)
    assert summary["foot_length_mm"] == pytest.approx(246.8, rel=0.01)
    # SOURCE.md: the tip of distal phalanx 5 pierces the skin by ≤ 0.3 mm; talus–calcaneus overlap −1.05 mm
    assert -0.35 < table.loc["distal_phalanx_5", "skin_clearance_mm"] < 0
    assert table.loc["talus", "nearest"] == "calcaneus"
    assert table.loc["talus", "nearest_gap_mm"] == pytest.approx(-1.05, abs=0.05)
    # the worst overlap is cuboid–lateral cuneiform (the surfaces issue measured "up to 2.3 mm" by another rule)
    assert table["nearest_gap_mm"].idxmin() in ("cuboid", "lateral_cuneiform")
    assert summary["min_bone_gap_mm"] < -2.0
    assert table.loc["calcaneus", "volume_cm3"] == pytest.approx(54.45, abs=0.01)


def test_frame_and_length_follow_a_rigid_motion(phantom):
    rot = Rotation.from_euler("xyz", [30, -50, 115], degrees=True).as_matrix()
    shift = np.array([100.0, -2000.0, 35.0])

    def move(m):
        return trimesh.Trimesh(m.vertices @ rot.T + shift, m.faces, process=False)

    moved = {n: move(m) for n, m in phantom.bones.items()}
    a, b = frame.foot_axes(phantom.bones), frame.foot_axes(moved)
    np.testing.assert_allclose(b.up, rot @ a.up, atol=1e-9)
    np.testing.assert_allclose(b.long, rot @ a.long, atol=1e-9)
    assert frame.foot_length_mm(moved, move(phantom.skin)) == pytest.approx(
        frame.foot_length_mm(phantom.bones, phantom.skin), rel=1e-9)


def test_plantar_frame_follows_the_bones_through_any_pose_and_scale(default_patient):
    """The plantar frame (issue 4, item 2) moves with the bones: rotated, translated and scaled ×0.9."""
    import trimesh

    from flatfoot.patient import frame

    bones = default_patient.bones
    axes = frame.plantar_frame(bones)
    # right foot: medial points from the fifth ray toward the first; up from the sole toward the tibia
    assert (bones["metatarsal_1"].centroid - bones["metatarsal_5"].centroid) @ axes.medial > 20.0
    assert axes.heights(bones["talus"].vertices).min() > 0.0
    assert abs(axes.up @ axes.long) < 1e-12 and np.linalg.norm(np.cross(axes.up, axes.long) - axes.medial) < 1e-12
    R = trimesh.transformations.euler_matrix(0.4, -1.1, 2.3)[:3, :3]
    shift, scale = np.array([120.0, -40.0, 900.0]), 0.9
    moved = {n: trimesh.Trimesh(scale * m.vertices @ R.T + shift, m.faces, process=False) for n, m in bones.items()}
    other = frame.plantar_frame(moved)
    for a, b in ((axes.up, other.up), (axes.long, other.long), (axes.medial, other.medial)):
        assert np.allclose(R @ a, b, atol=1e-9)
    assert np.allclose(scale * R @ axes.origin + shift, other.origin, atol=1e-6)
