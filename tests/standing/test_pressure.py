"""Plantar pressure on synthetic fields with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from flatfoot.standing import pressure


def _sole(length=250.0, width=90.0, h=2.5):
    """Nodes of a rectangular sole on a grid of spacing h (mm) with their tributary areas (mm²)."""
    u = np.arange(0, length + h / 2, h)
    v = np.arange(-width / 2, width / 2 + h / 2, h)
    U, V = np.meshgrid(u, v, indexing="ij")
    wu = np.where((U == 0) | (U == u[-1]), 0.5, 1.0)
    wv = np.where((V == v[0]) | (V == v[-1]), 0.5, 1.0)
    return U.ravel(), V.ravel(), (wu * wv * h * h).ravel()


def test_uniform_pressure_gives_its_value_everywhere_and_the_force_back():
    u, v, area = _sole()
    p0 = 50.0  # kPa
    force = p0 * 1e3 * area * 1e-6  # N
    s = pressure.contact_summary(force, area)
    assert np.isclose(area.sum(), 250 * 90)
    assert np.isclose(s["peak_pressure_kPa"], p0) and np.isclose(s["mean_pressure_kPa"], p0)
    assert np.isclose(s["contact_area_cm2"], 225.0) and np.isclose(s["contact_force_N"], p0 * 22.5)
    assert np.allclose(pressure.nodal_pressure_kPa(force, area), p0)
    with pytest.raises(ValueError, match="one force per area"):
        pressure.nodal_pressure_kPa(force[:-1], area)


def test_a_point_load_sets_the_peak_and_nodes_out_of_contact_do_not_count():
    u, v, area = _sole()
    force = np.zeros_like(area)
    k = len(force) // 2
    force[k] = 10.0
    s = pressure.contact_summary(force, area)
    assert s["n_contact_nodes"] == 1
    assert np.isclose(s["peak_pressure_kPa"], 10.0 / (area[k] * 1e-6) * 1e-3)
    assert np.isclose(s["contact_area_cm2"], area[k] / 100)


def test_masks_tile_the_foot_and_a_uniform_load_shares_by_length():
    masks = pressure.masks_table()
    assert [m[0] for m in masks] == ["rearfoot", "midfoot", "forefoot", "toes"]
    u, v, area = _sole(length=200.0, h=1.0)
    force = area * 1e-3  # uniform 1 kPa
    loads = pressure.region_loads(u / 200.0, force, area, masks)
    for name, lo, hi in masks:
        assert loads[name]["share_pct"] == pytest.approx(100 * (hi - lo), abs=0.6)  # grid rows on the edges
    assert sum(x["share_pct"] for x in loads.values()) == pytest.approx(100.0)
    # a heel-only load: all of it in the rearfoot, with its peak there
    heel = np.where(u < 40, force, 0.0)
    loads = pressure.region_loads(u / 200.0, heel, area, masks)
    assert loads["rearfoot"]["share_pct"] == pytest.approx(100.0) and loads["midfoot"]["force_N"] == 0.0


def test_a_mask_table_with_a_gap_is_refused(tmp_path):
    bad = tmp_path / "masks.csv"
    bad.write_text("region,from_pct,to_pct,source\nrear,0,30,x\nfore,40,100,x\n")
    with pytest.raises(ValueError, match="without gaps"):
        pressure.masks_table(bad)


def test_arch_index_of_a_full_rectangle_is_a_third_and_of_a_high_arch_footprint_zero():
    u, v, area = _sole(length=200.0, h=1.0)
    s = u / 200.0
    behind = s < 0.81
    assert pressure.arch_index(s, area, 0.81) == pytest.approx(1 / 3, abs=0.01)
    # no contact in the middle third of the toe-less footprint: a cavus-like print, AI = 0
    lo, toes = 0.0, 0.81
    middle = (s >= lo + (toes - lo) / 3) & (s < lo + 2 * (toes - lo) / 3)
    on = behind & ~middle
    assert pressure.arch_index(s[on], area[on], toes) == 0.0
    # half the width in the middle third (a flatter arch than that of 0): AI = 0.5 / 2.5 = 0.2
    half = on | (middle & (v > 0))
    assert pressure.arch_index(s[half], area[half], toes) == pytest.approx(0.5 / 2.5, abs=0.01)


def test_the_sensor_grid_keeps_the_force_and_reads_a_uniform_pressure():
    u, v, area = _sole(length=100.0, width=40.0, h=1.0)
    force = 80.0 * 1e3 * area * 1e-6  # 80 kPa
    grid = pressure.sensor_grid(u, v, force, pitch_mm=5.0)
    assert np.isclose(grid.force_N.sum(), force.sum())
    # sensors wholly under the sole read the applied pressure (up to the half-weight nodes on sensor edges)
    full = grid.pressure_kPa[2:-2, 2:-2]
    assert np.allclose(full, 80.0, rtol=0.05)
    assert grid.contact_area_cm2 >= 40.0  # the 40 cm² sole, and the part-covered edge sensors
    with pytest.raises(ValueError, match="pitch"):
        pressure.sensor_grid(u, v, force, pitch_mm=0.0)


def test_foot_axis_runs_heel_to_toe_on_a_rotated_sole():
    u, v, _ = _sole(length=250.0, h=5.0)
    th = np.radians(30)
    long = np.array([np.cos(th), np.sin(th), 0.0])
    medial = np.array([-np.sin(th), np.cos(th), 0.0])
    pts = np.outer(u, long) + np.outer(v, medial) + [10.0, -5.0, 3.0]
    axis = pressure.foot_axis(pts, long + [0, 0, 0.2], np.array([0, 0, 1.0]))  # a long axis off the ground
    assert np.isclose(axis.length_mm, 250.0)
    assert np.allclose(np.sort(axis.s(pts))[[0, -1]], [0.0, 1.0])
    assert np.allclose(axis.v(pts) - axis.v(pts).mean(), v - v.mean())


def test_nodes_coarser_than_the_sensors_spread_their_force_over_their_tributary_squares():
    """10 mm nodes under 5 mm sensors: binned at the nodes, a uniform 80 kPa reads 320 kPa in one sensor in four
    and 0 in the others; spread over each node's tributary square every interior sensor reads 80 kPa."""
    u, v, area = _sole(length=100.0, width=40.0, h=10.0)
    force = 80.0 * 1e3 * area * 1e-6
    binned = pressure.sensor_grid(u + 0.1, v + 0.1, force, pitch_mm=5.0)
    spread = pressure.sensor_grid(u, v, force, pitch_mm=5.0, area_mm2=area)
    assert binned.pressure_kPa.max() == pytest.approx(320.0)
    assert np.isclose(spread.force_N.sum(), force.sum()) and spread.pressure_kPa.max() == pytest.approx(80.0)
    cu = 0.5 * (spread.u_edges_mm[1:] + spread.u_edges_mm[:-1])
    cv = 0.5 * (spread.v_edges_mm[1:] + spread.v_edges_mm[:-1])
    inner = ((cu > 5) & (cu < 95))[:, None] & ((cv > -15) & (cv < 15))[None, :]  # a sensor in from the edge
    assert inner.sum() == 18 * 6 and np.allclose(spread.pressure_kPa[inner], 80.0)
    assert 40.0 <= spread.contact_area_cm2 <= 11 * 5 * 1.0  # the 100 × 40 mm sole and at most one sensor ring
    point = pressure.sensor_grid(np.array([2.0]), np.array([2.0]), np.array([1.0]), 5.0, np.array([0.0]))
    assert point.force_N.sum() == 1.0 and (point.force_N > 0).sum() == 1


def test_the_medial_forefoot_share_counts_only_forefoot_load_medial_of_the_axis():
    s = np.array([0.1, 0.6, 0.6, 0.7, 0.9])
    v = np.array([5.0, 10.0, -10.0, 3.0, 8.0])
    f = np.array([50.0, 20.0, 10.0, 10.0, 10.0])
    assert pressure.medial_share(s, v, f) == pytest.approx(30.0)  # 20 + 10 of 100 N
    assert pressure.medial_share(s, v, f, "rearfoot") == pytest.approx(50.0)
    assert pressure.medial_share(s, v, np.zeros(5)) == 0.0


def test_a_left_foots_plantar_maps_put_its_medial_side_on_the_right(tmp_path):
    """Issue 38: seen from above, heel at the bottom, a right foot's medial side is on the left and a left foot's
    on the right; the pipeline builds a left foot as its mirror image, so its maps draw the same ``v`` the other
    way round, and say so on the axis."""
    from matplotlib.image import imread

    from flatfoot.patient.frame import seen_from_above
    from flatfoot.standing import figures

    v = np.array([-20.0, 0.0, 30.0])  # mm toward the medial side
    x_right, label_right = seen_from_above(v, "right")
    x_left, label_left = seen_from_above(v, "left")
    assert x_right[2] < 0 < x_left[2] and np.array_equal(x_left, -x_right)
    assert label_right.startswith("medial") and label_left.startswith("lateral")
    with pytest.raises(ValueError, match="side = 'middle'"):
        seen_from_above(v, "middle")
    # one point in contact, on the medial side: its colour lands on the left half of a right foot's map
    s, v, p = np.array([0.1, 0.5, 0.9]), np.array([-20.0, 0.0, 30.0]), np.array([0.0, 0.0, 400.0])
    halves = {}
    for side in ("right", "left"):
        img = imread(figures.fig4a(s, v, p, 200.0, tmp_path / f"{side}.png", side=side))[..., :3]
        coloured = np.argwhere((img.max(axis=2) - img.min(axis=2)) > 0.3)  # saturated pixels: the dot (and the bar)
        halves[side] = coloured[:, 1].mean() / img.shape[1]
    assert halves["right"] < halves["left"]
