"""Measured pressure files (issue 7 §3): the documented format, read back, and the footprint aligned to the foot
axis whatever its orientation on the plate, checked on the phantom's synthetic platform picture."""

from __future__ import annotations

import numpy as np
import pytest

from flatfoot.io import pressure_grid
from flatfoot.patient import phantom
from flatfoot.validation import measured_pressure as mp


def _read(tmp_path, P, name="grid.csv", **meta):
    return pressure_grid.read_grid(pressure_grid.write_grid(tmp_path / name, P, 5.0, **meta))


def test_a_grid_reads_back_with_its_sensor_size_and_the_exact_force_area_and_peak(tmp_path):
    P = phantom.footprint_grid(angle_deg=15.0)
    g = _read(tmp_path, P, device="synthetic")
    assert g.pressure_kPa.shape == P.shape and np.allclose(g.pressure_kPa, P, rtol=1e-5)
    assert g.row_pitch_mm == g.col_pitch_mm == 5.0 and g.meta["device"] == "synthetic"
    res = mp.summarise(mp.align(g), g)
    s = res["summary"]
    assert s["peak_pressure_kPa"] == pytest.approx(g.pressure_kPa.max(), rel=1e-12)
    assert s["contact_area_cm2"] == pytest.approx((g.pressure_kPa > 0).sum() * 25.0 / 100, rel=1e-12)
    assert s["contact_force_N"] == pytest.approx(g.pressure_kPa.sum() * 25e-3, rel=1e-12)
    # the drawing grid samples the nearest measured sensor: about the same force and area, no doubled peaks
    assert res["grid"].force_N.sum() == pytest.approx(s["contact_force_N"], rel=0.05)
    assert res["grid"].contact_area_cm2 == pytest.approx(s["contact_area_cm2"], rel=0.05)
    assert 0.9 * s["peak_pressure_kPa"] <= res["grid"].pressure_kPa.max() <= s["peak_pressure_kPa"]
    assert sum(r["share_pct"] for r in res["regions"].values()) == pytest.approx(100.0)


def test_the_footprint_is_found_heel_first_and_medial_side_up_in_any_orientation(tmp_path):
    """Turned on the plate, turned heel-to-toe, or mirrored (seen from below): the same shares and arch index as
    the picture laid along the rows, which are computed here from the rows alone."""
    P0 = phantom.footprint_grid(angle_deg=0.0)
    rows = np.arange(P0.shape[0])[:, None] * np.ones(P0.shape[1])
    on = P0 > 0
    s_rows = (rows[on] - rows[on].min()) / np.ptp(rows[on])  # the long axis is the rows' direction
    f = P0[on]
    ref = {"rearfoot": f[s_rows < 0.3].sum(), "midfoot": f[(s_rows >= 0.3) & (s_rows < 0.51)].sum()}
    ref = {k: 100 * v / f.sum() for k, v in ref.items()}
    for angle, mirror, turned in ((0.0, False, False), (15.0, False, False), (200.0, False, True),
                                  (30.0, True, False)):
        g = _read(tmp_path, phantom.footprint_grid(angle_deg=angle, mirror=mirror))
        fp = mp.align(g)
        assert fp.turned is turned and fp.mirrored is mirror, (angle, mirror)
        res = mp.summarise(fp, g)
        centres = g.centres_mm()[g.pressure_kPa.ravel() > 0]
        assert np.allclose(fp.to_plate(fp.s, fp.v_mm), centres)  # the mapping inverts
        for k in ref:
            assert res["regions"][k]["share_pct"] == pytest.approx(ref[k], abs=1.5), (angle, k)
        # the hallux blob is medial, the lateral-column contact lateral
        toes = fp.s > 0.9
        assert np.average(fp.v_mm[toes], weights=fp.force_N[toes]) > np.average(fp.v_mm, weights=fp.force_N)
        assert 0.1 < res["arch_index"] < 0.26
    left = mp.align(_read(tmp_path, phantom.footprint_grid(angle_deg=0.0, mirror=True)), side="left")
    assert left.mirrored is False  # a left foot seen from above is a right foot's mirror image


def test_units_other_than_kPa_are_converted(tmp_path):
    path = tmp_path / "n_cm2.csv"
    path.write_text("# sensor_width_mm = 5.08\n# sensor_length_mm = 7.62\n# units = N/cm2\n0,1.5\n2,0\n")
    g = pressure_grid.read_grid(path)
    assert np.array_equal(g.pressure_kPa, [[0, 15.0], [20.0, 0]]) and g.sensor_area_mm2 == pytest.approx(5.08 * 7.62)


@pytest.mark.parametrize("text,message", [
    ("0,1\n1,0\n", "sensor size"),
    ("# sensor_pitch_mm = -5\n0,1\n", "positive"),
    ("# sensor_pitch_mm = 5\n0,1,2\n1,0\n", "line 3: 2 sensors"),
    ("# sensor_pitch_mm = 5\n0,1\n1,-3\n", "line 3: pressures must be finite and ≥ 0"),
    ("# sensor_pitch_mm = 5\n0,x\n", "line 2: not a row of numbers"),
    ("# sensor_pitch_mm = 5\n# units = psi\n0,1\n", "units 'psi'"),
    ("# sensor_pitch_mm = 5\n0,0\n0,0\n", "no footprint"),
    ("# sensor_pitch_mm = 5\n", "no sensor rows"),
])
def test_a_bad_file_is_refused_naming_the_file_and_what_is_wrong(tmp_path, text, message):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(pressure_grid.MeasuredPressureError, match="bad.csv") as err:
        pressure_grid.read_grid(path)
    assert message in str(err.value)
