"""Operations as geometry edits (issue 8 §3): the MCO on a box 'calcaneus' with known answers."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from flatfoot import surgery
from flatfoot.frame import FootAxes

AXES = FootAxes(np.zeros(3), np.array([0, 0, 1.0]), np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))


def _calcaneus():
    box = trimesh.creation.box([60.0, 30.0, 30.0])
    box.apply_translation([30.0, 0.0, 15.0])  # from x = 0 (posterior) to 60, z 0–30
    return box


def test_mco_shifts_the_tuberosity_medially_and_keeps_one_closed_bone_of_the_same_volume():
    calc = _calcaneus()
    other = trimesh.creation.icosphere(2, radius=5.0).apply_translation([90.0, 0, 10])
    bones, rep = surgery.mco({"calcaneus": calc, "cuboid": other}, AXES, surgery.MCOParams(shift_mm=8.0))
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


def test_an_mco_that_misses_the_bone_or_separates_the_fragments_is_refused():
    calc = _calcaneus()
    with pytest.raises(ValueError, match="no longer touch"):
        surgery.mco({"calcaneus": calc}, AXES, surgery.MCOParams(shift_mm=35.0))
    with pytest.raises(ValueError, match="does not cut it in two"):
        surgery.mco({"calcaneus": calc}, AXES, surgery.MCOParams(cut_fraction=-0.9))
    with pytest.raises(KeyError, match="calcaneus"):
        surgery.mco({"talus": calc}, AXES)
