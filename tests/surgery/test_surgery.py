"""Operations as geometry edits (issue 8 §3): the MCO on a box 'calcaneus' with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from flatfoot import surgery
from flatfoot.patient.frame import FootAxes
from flatfoot.surgery import edits

AXES = FootAxes(np.zeros(3), np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))


def _calcaneus():
    box = trimesh.creation.box([60.0, 30.0, 30.0])
    box.apply_translation([30.0, 0.0, 15.0])  # from x = 0 (posterior) to 60, z 0–30
    return box


def _heel_skin():
    """A skin box around the box calcaneus (x 0–60, z 0–30), reaching 150 mm up (the shank)."""
    return trimesh.creation.box([200.0, 80.0, 160.0]).apply_translation([60.0, 0.0, 70.0]).subdivide().subdivide()


def test_mco_shifts_the_tuberosity_medially_and_keeps_one_closed_bone_of_the_same_volume():
    calc = _calcaneus()
    other = trimesh.creation.icosphere(2, radius=5.0).apply_translation([90.0, 0, 10])
    bones, _, rep = surgery.mco({"calcaneus": calc, "cuboid": other}, _heel_skin(), AXES,
                                surgery.MCOParams(shift_mm=8.0))
    new = bones["calcaneus"]
    assert new.is_watertight and new.body_count == 1 and bones["cuboid"] is other
    assert new.volume == pytest.approx(calc.volume, rel=1e-9) and abs(rep["volume_change_pct"]) < 1e-7
    # plane through (0.4·60, 0, 15) with normal (cos 45°, 0, sin 45°): the tuberosity is x + z < 24 + 15
    assert np.allclose(rep["cut_point_mm"], [24.0, 0.0, 15.0])
    assert np.allclose(rep["cut_normal"], [0.5 ** 0.5, 0, 0.5 ** 0.5])
    f = rep["tuberosity_volume_mm3"] / calc.volume
    assert rep["tuberosity_volume_mm3"] + rep["anterior_volume_mm3"] == pytest.approx(calc.volume, rel=1e-9)
    assert np.allclose(new.center_mass - calc.center_mass, [0.0, 8.0 * f, 0.0], atol=1e-6)
    v = new.vertices
    posterior = v[v[:, 0] + v[:, 2] < 39.0 - 1e-6]
    assert posterior[:, 1].max() == pytest.approx(15.0 + 8.0) and posterior[:, 1].min() == pytest.approx(-15.0 + 8.0)


def test_mco_moves_the_heel_skin_with_the_tuberosity_and_leaves_the_forefoot_and_shank_skin():
    skin = _heel_skin()
    _, new, rep = surgery.mco({"calcaneus": _calcaneus()}, skin, AXES, surgery.MCOParams(shift_mm=8.0,
                                                                                          skin_blend_mm=20.0))
    x, move = skin.vertices, new.vertices - skin.vertices
    assert np.allclose(move[:, [0, 2]], 0.0) and np.all(move[:, 1] >= -1e-12) and np.all(move[:, 1] <= 8.0 + 1e-12)
    side = x[:, 0] + x[:, 2] - 39.0  # sqrt(2) x the signed distance to the cut plane x + z = 39
    heel = (side < -10.0 * 2 ** 0.5) & (x[:, 2] < 30.0)  # 10 mm behind the plane, below the bone's top
    assert heel.any() and np.allclose(move[heel, 1], 8.0)
    still = (side > 10.0 * 2 ** 0.5) | (x[:, 2] > 30.0 + 20.0)
    assert still.any() and np.allclose(move[still], 0.0)
    assert rep["moved_skin_vertices"] == int((np.abs(move[:, 1]) > 0).sum())


def test_an_mco_that_misses_the_bone_or_separates_the_fragments_is_refused():
    calc = _calcaneus()
    with pytest.raises(ValueError, match="no longer touch"):
        surgery.mco({"calcaneus": calc}, _heel_skin(), AXES, surgery.MCOParams(shift_mm=35.0))
    with pytest.raises(ValueError, match="does not cut it in two"):
        surgery.mco({"calcaneus": calc}, _heel_skin(), AXES, surgery.MCOParams(cut_fraction=-0.9))
    with pytest.raises(KeyError, match="calcaneus"):
        surgery.mco({"talus": calc}, _heel_skin(), AXES)


def _foot():
    calc = _calcaneus()  # x 0–60, lateral side at y = −15
    talus = trimesh.creation.icosphere(3, radius=12.0).apply_translation([40.0, 10.0, 45.0])
    cuboid = trimesh.creation.box([20.0, 25.0, 20.0]).apply_translation([72.0, -5.0, 12.0])
    mt5 = trimesh.creation.box([50.0, 10.0, 10.0]).apply_translation([110.0, -10.0, 8.0])
    bones = {"tibia": trimesh.creation.box([20, 20, 40]).apply_translation([40.0, 10.0, 80.0]),
             "fibula": trimesh.creation.box([8, 8, 40]).apply_translation([40.0, -15.0, 80.0]),
             "talus": talus, "calcaneus": calc, "cuboid": cuboid, "metatarsal_5": mt5}
    skin = trimesh.creation.box([200.0, 80.0, 120.0]).apply_translation([80.0, 0.0, 50.0]).subdivide().subdivide()
    return bones, skin


def test_lcl_opens_the_lateral_column_by_the_graft_and_turns_the_forefoot_rigidly():
    bones, skin = _foot()
    new, new_skin, rep = surgery.lcl(bones, skin, AXES, surgery.LCLParams(graft_mm=8.0, cut_from_front_mm=15.0))
    for name in surgery.HINDFOOT[:3]:
        assert new[name] is bones[name]
    # the forefoot bones turn rigidly: their shapes (all vertex distances) are kept, and they move
    for name in ("cuboid", "metatarsal_5"):
        a, b = bones[name].vertices, new[name].vertices
        assert np.allclose(np.linalg.norm(a[1:] - a[0], axis=1), np.linalg.norm(b[1:] - b[0], axis=1))
        assert np.abs(b - a).max() > 1.0
    # the lateral cortex of the cut (x = 45, y = −15) opens by exactly the graft length
    pivot = rep["pivot_mm"]
    corner = np.array([45.0, -15.0, 0.0])
    turned = edits._turn(corner[None], pivot, AXES.up, np.radians(rep["angle_deg"]))[0]
    assert np.linalg.norm((turned - corner)[:2]) == pytest.approx(8.0)
    assert rep["angle_deg"] > 0 and turned[0] > corner[0]  # the lateral side moves forward: the forefoot adducts
    calc = new["calcaneus"]
    assert calc.is_watertight and calc.body_count == 1
    assert calc.volume > bones["calcaneus"].volume and rep["graft_volume_mm3"] > 0.5 * 8.0 * 30 * 30 / 2
    # the skin behind the blend is untouched, the front turned with the forefoot
    back = skin.vertices[:, 0] < 45.0 - 10.0 - 1e-9
    assert np.array_equal(new_skin.vertices[back], skin.vertices[back])
    front = skin.vertices[:, 0] > 45.0 + 10.0 + 1e-9
    expect = edits._turn(skin.vertices[front], pivot, AXES.up, np.radians(rep["angle_deg"]))
    assert np.allclose(new_skin.vertices[front], expect)


def test_an_lcl_without_the_hindfoot_or_beyond_the_bone_is_refused():
    bones, skin = _foot()
    with pytest.raises(ValueError, match="misses the bone"):
        surgery.lcl(bones, skin, AXES, surgery.LCLParams(cut_from_front_mm=80.0))
    with pytest.raises(KeyError, match="talus"):
        surgery.lcl({k: v for k, v in bones.items() if k != "talus"}, skin, AXES)
