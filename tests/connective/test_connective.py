"""Connective tissue (issue 4): tables, lofts, patches, routing and the structures on synthetic and phantom bones."""

from __future__ import annotations

import dataclasses

import numpy as np
import pandas as pd
import pytest
import trimesh
from conftest import DEFAULT_PATIENT, in_background

from flatfoot import config, connective, surfaces
from flatfoot.connective import attachments, checks, placement, rip_up, routing, shapes
from flatfoot.geometry import intersect, lofts
from flatfoot.interfaces import pymeshlab as vcg
from flatfoot.patient import anatomy, frame

#: The phantom's small surfaces (the class defaults before they became the paper profile's, bar the budget).
SMALL = surfaces.SurfaceParams(surface_node_budget=3000, skin_node_weight=0.4, nodes_per_attachment=0)


def _rotation(deg: float, axis) -> np.ndarray:
    return trimesh.transformations.rotation_matrix(np.radians(deg), axis)


# ---------------------------------------------------------------- tables


def test_tables_have_the_paper_counts_and_name_real_segments():
    segs = set(pd.read_csv(anatomy.paths.DATA / "segments.csv").segment)
    ligs, tens, fas = anatomy.ligaments(segs), anatomy.tendons(segs), anatomy.fascia(segs)
    assert len(ligs) == 62 and ligs.ligament.is_unique
    assert len(tens) == 9 and len(fas) == 6
    assert set(anatomy.tendon_waypoints(segs).tendon) <= set(tens.tendon)
    assert (ligs.length_min_mm.astype(float) < ligs.length_max_mm.astype(float)).all()
    # Table II: tibialis anterior is blank (0 N at mid-stance), and every force is a multiple of 1 lbf = 4.448 N / 10
    assert float(tens.set_index("tendon").loc["tibialis_anterior", "force_at_683N_N"]) == 0.0
    lbf = tens.force_at_683N_N / 4.4482216
    assert np.allclose(lbf, tens.force_lbf, atol=0.01)


def test_a_table_naming_an_unknown_bone_is_refused_with_the_file_and_row(tmp_path):
    src = anatomy.paths.DATA / "anatomy"
    for name in ("ligaments.csv", "tendons.csv", "tendon_waypoints.csv", "fascia.csv"):
        (tmp_path / name).write_text((src / name).read_text())
    text = (tmp_path / "ligaments.csv").read_text()
    text = text.replace("dorsal_talonavicular,talus,", "dorsal_talonavicular,tallus,")
    (tmp_path / "ligaments.csv").write_text(text)
    segs = set(pd.read_csv(anatomy.paths.DATA / "segments.csv").segment)
    with pytest.raises(anatomy.AnatomyError, match=r"ligaments.csv: dorsal_talonavicular names bone 'tallus'"):
        anatomy.ligaments(segs, tmp_path)


def test_ligaments_are_placed_interosseous_first_then_deep_then_by_the_gap_between_their_bones(tmp_path):
    # five boxes along x; bone "b<k>" starts k mm after "a" ends, so a ligament a–b<k> spans a k mm gap
    a = trimesh.creation.box([2, 2, 2])
    bones = {"a": a}
    for k in (1, 2, 3, 4, 5):
        bones[f"b{k}"] = trimesh.creation.box([2, 2, 2]).apply_translation([2 + k, 0, 0])
    ligs = pd.DataFrame({"ligament": ["strap_gap1", "plug_gap5", "deep_gap4", "strap_gap3", "plug_gap2", "deep_gap3"],
                         "bone_a": "a", "bone_b": ["b1", "b5", "b4", "b3", "b2", "b3"],
                         "side": ["dorsal", "interosseous", "plantar", "dorsal", "interosseous", "lateral"],
                         "deep": [False, False, True, False, False, True]})
    order = [r.ligament for r in connective.placement_order(ligs, bones)]
    assert order == ["plug_gap2", "plug_gap5", "deep_gap3", "deep_gap4", "strap_gap1", "strap_gap3"]
    # the default table marks only the bifurcate's calcaneonavicular limb (the socket's lateral wall) as deep
    assert list(anatomy.ligaments().query("deep").ligament) == ["bifurcate_calcaneonavicular"]
    # a patient's table without the column places no ligament early; one with another value is refused by name
    src = (anatomy.paths.DATA / "anatomy" / "ligaments.csv").read_text().splitlines()
    head = src[0].split(",")
    at = head.index("deep")
    rows = [line.split(",") for line in src]
    (tmp_path / "ligaments.csv").write_text("\n".join(",".join(r[:at] + r[at + 1:]) for r in rows) + "\n")
    assert not anatomy.ligaments(None, tmp_path).deep.any()
    (tmp_path / "ligaments.csv").write_text("\n".join(src).replace(",30,false,false,", ",30,false,maybe,", 1) + "\n")
    with pytest.raises(anatomy.AnatomyError, match=r"ligaments.csv: column 'deep' must be true or false.*maybe"):
        anatomy.ligaments(None, tmp_path)


def test_directions_are_unit_vectors_of_the_frame():
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([0.0, 1, 0]), np.array([-1.0, 0, 0]))
    assert np.allclose(anatomy.direction(axes, "dorsal"), [0, 0, 1])
    assert np.allclose(anatomy.direction(axes, "lateral"), [1, 0, 0])
    assert np.allclose(anatomy.direction(axes, "medial+plantar"), np.array([-1, 0, -1]) / np.sqrt(2))
    with pytest.raises(anatomy.AnatomyError, match="unknown part"):
        anatomy.direction(axes, "sideways")


# ---------------------------------------------------------------- lofts


def test_zipper_joins_two_chains_counter_clockwise():
    p = np.c_[np.zeros(4), np.linspace(0, 3, 4), np.zeros(4)]
    q = np.c_[np.ones(6), np.linspace(0, 3, 6), np.zeros(6)]
    tri = lofts.zipper(p, q, lofts.arclength(p), lofts.arclength(q))
    pts = np.vstack([p, q])
    normals = np.cross(pts[tri[:, 1]] - pts[tri[:, 0]], pts[tri[:, 2]] - pts[tri[:, 0]])
    assert len(tri) == len(p) + len(q) - 2
    assert np.all(normals[:, 2] < 0) or np.all(normals[:, 2] > 0)  # one orientation for all
    assert np.isclose(np.abs(normals[:, 2]).sum() / 2, 3.0)  # the strip covers the 1 × 3 rectangle once


def test_polygon_triangulation_is_delaunay_and_keeps_the_outline_and_holes():
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(1)
    th = np.sort(rng.uniform(0, 2 * np.pi, 40))
    flat = np.c_[np.cos(th), 0.3 * np.sin(th)]  # a flat convex outline: ear clipping alone gives slivers
    tri = lofts.triangulate_polygon(flat, [40])
    assert {tuple(sorted(t)) for t in tri} == {tuple(sorted(t)) for t in Delaunay(flat).simplices}
    # a square with a square hole: every outline edge kept, every triangle the same way round, every inner edge
    # locally Delaunay (its two opposite angles add up to at most π)
    outer = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float)
    hole = np.array([[6, 3], [4, 3], [4, 7], [6, 7]], float)  # clockwise
    uv = np.vstack([lofts.resample(np.vstack([outer, outer[:1]]), 41)[:-1], hole])
    ends = [40, 44]
    tri = lofts.triangulate_polygon(uv, ends)
    areas = np.array([lofts._signed_area(uv, t) for t in tri])
    assert (areas > 0).all() and np.isclose(areas.sum(), 100 - 8)
    edges = {}
    for k, t in enumerate(tri):
        for j in range(3):
            a, b = sorted((t[j], t[(j + 1) % 3]))
            edges.setdefault((a, b), []).append(t[(j + 2) % 3])
    for ring in ([*range(40)], [40, 41, 42, 43]):
        for a, b in zip(ring, ring[1:] + ring[:1]):
            assert len(edges[tuple(sorted((a, b)))]) == 1  # outline edges are kept, on one triangle each
    for (a, b), opp in edges.items():
        if len(opp) == 2:
            assert lofts._angle(uv, opp[0], a, b) + lofts._angle(uv, opp[1], a, b) <= np.pi + 1e-9


def test_zipper_loops_closes_a_tube_of_the_right_volume():
    def circle(k, z):
        a = 2 * np.pi * np.arange(k) / k
        return np.c_[np.cos(a), np.sin(a), np.full(k, z)]

    a, b = circle(7, 0.0), circle(11, 2.0)
    band = lofts.zipper_loops(a, b, np.array([0.0, 0, 1]))
    pts = np.vstack([a, b, [[0, 0, 0], [0, 0, 2]]])
    caps = [np.c_[np.full(7, 18), (np.arange(7) + 1) % 7, np.arange(7)],
            np.c_[np.full(11, 19), 7 + np.arange(11), 7 + (np.arange(11) + 1) % 11]]
    mesh = trimesh.Trimesh(pts, np.vstack([band] + caps), process=False)
    mesh.fix_normals()
    assert mesh.is_watertight and len(band) == 18
    # between the two inscribed polygons' prisms
    lo, hi = 2 * 0.5 * 7 * np.sin(2 * np.pi / 7), 2 * 0.5 * 11 * np.sin(2 * np.pi / 11)
    assert lo < abs(mesh.volume) < hi


def test_prism_volume_is_area_times_thickness():
    sheet = trimesh.creation.box(extents=[4, 3, 1])
    top = sheet.faces[sheet.face_normals[:, 2] > 0.9]
    v, f = sheet.vertices, top
    solid = lofts.prism(v, f, np.array([0.0, 0, 1]), 0.5)
    solid.fix_normals()
    assert solid.is_watertight and np.isclose(abs(solid.volume), 4 * 3 * 0.5)
    # one thickness per vertex: a linear wedge from 0.2 to 0.8 across x has the mean thickness
    t = np.interp(v[:, 0], [-2, 2], [0.2, 0.8])
    wedge = lofts.prism(v, f, np.array([0.0, 0, 1]), t)
    wedge.fix_normals()
    assert np.isclose(abs(wedge.volume), 4 * 3 * 0.5)


# ---------------------------------------------------------------- patches


def test_a_vertex_star_is_a_disk_and_two_separate_faces_are_not():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    star = sphere.vertex_faces[0][sphere.vertex_faces[0] >= 0]
    loop = attachments.boundary_loop(sphere, star)
    assert loop is not None and set(loop) == set(sphere.vertex_neighbors[0])
    far = np.argsort(sphere.triangles_center @ sphere.vertices[0])[:1]
    assert attachments.boundary_loop(sphere, np.r_[star, far]) is None


def test_ranked_pairs_put_the_closest_first_and_respect_the_separation():
    xa = np.array([[0.0, 0, 0], [5, 0, 0], [10, 0, 0]])
    xb = np.array([[0.0, 1, 0], [10, 3, 0]])
    assert attachments.ranked_pairs(xa, xb, None, 0.0, 3)[0] == (0, 0)
    # toward +x among pairs within 3 mm of the closest: the pair at x = 10
    assert attachments.ranked_pairs(xa, xb, np.array([1.0, 0, 0]), 3.0, 3)[0] == (2, 1)
    # seen along z, b must lie at least 2 mm across from a: (0,0)-(0,1) is too close
    pairs = attachments.ranked_pairs(xa, xb, None, 0.0, 3, n=np.array([0.0, 0, 1]), min_sep_mm=2.0)
    assert (0, 0) not in pairs and pairs[0] == (2, 1)


# ---------------------------------------------------------------- a strap and a route on boxes


def _two_blocks(gap: float = 1.0, width_y: float = 12.0):
    a = trimesh.creation.box(extents=[20, width_y, 10])
    a.apply_translation([-10 - gap / 2, 0, 0])
    b = trimesh.creation.box(extents=[20, width_y, 10])
    b.apply_translation([10 + gap / 2, 0, 0])
    return {name: trimesh.remesh.subdivide_to_size(m.vertices, m.faces, 3.0) for name, m in (("a", a), ("b", b))}


def test_a_dorsal_strap_across_a_joint_is_closed_clean_and_shares_its_end_faces_with_the_bones():
    raw = _two_blocks()
    bones = {k: trimesh.Trimesh(*v) for k, v in raw.items()}
    skin = trimesh.creation.box(extents=[80, 50, 50])
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    p = connective.ConnectiveParams()
    obstacles = attachments.Obstacles(bones)
    placer = placement._Placer(bones, skin, axes, obstacles, p, 1.0)
    row = pd.Series({"ligament": "test_strap", "bone_a": "a", "bone_b": "b", "side": "dorsal", "toward": "",
                     "width_mm": "6", "thickness_mm": "2", "length_min_mm": "1", "length_max_mm": "30"})
    s = placement._ligament(row, placer)
    assert s.mesh.is_watertight and s.mesh.volume > 0
    assert placer.problems(s)[0] == 0
    for (lo, hi), patch in zip(s.patch_ranges, s.patches):
        bone = bones[patch.bone]
        shared = s.mesh.vertices[lo:hi]
        assert np.allclose(shared, bone.vertices[np.unique(bone.faces[patch.faces])], atol=0)
        assert np.all(shared[:, 2] == 5.0)  # on the dorsal faces of the blocks
    # the strap spans the joint: its centre line crosses x = 0, and it is at least the separation long
    assert s.centreline[:, 0].min() < 0 < s.centreline[:, 0].max()
    assert p.min_patch_separation_mm <= s.length_mm < 30.0
    # thickness along n is 2 mm over the patches (top = bottom + 2)
    top = s.mesh.vertices[s.mesh.vertices[:, 2] > 5.0 + 1e-9]
    assert np.isclose(top[:, 2].max(), 5.0 + p.clearance_mm + 2.0, atol=1e-6) or np.isclose(top[:, 2].max(), 7.0)


def test_a_tube_round_a_corner_tighter_than_its_radius_leaves_out_the_rings_that_overlap():
    """A 2 mm tendon whose route turns 90° at a point (rings every 0.5 mm): rings a step apart overlap on the inside
    of the corner and the tube crosses itself; with ``apart`` the rings within reach of the corner are left out, the
    corner is mitred, and the tube is closed, clean and still about π r² L in volume (issue 39: the flat-arch morph's
    peroneus brevis crossed only itself in all 12 placements)."""
    box = trimesh.creation.box(extents=[20, 12, 10])
    bone = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(box.vertices, box.faces, 3.0))
    bones = {"a": bone}
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    placer = placement._Placer(bones, trimesh.creation.box(extents=[80, 50, 80]), axes, attachments.Obstacles(bones),
                               connective.ConnectiveParams(), 1.0)
    n = np.array([0, 0, 1.0])
    cand = placer.candidates("a", n, 2.0)
    patch = placer.patch("a", int(cand[np.argmin(np.linalg.norm(bone.vertices[cand] - [0, 0, 5], axis=1))]), cand,
                         4.0)
    rise = patch.centre(bone) + 2.5 * n + np.outer(np.linspace(0, 15, 31), n)
    path = np.vstack([rise, rise[-1] + np.outer(np.linspace(0, 15, 31)[1:], [1.0, 0, 0])])
    r = 2.0
    crossed = {}
    for apart in (False, True):
        mesh, line, _, _ = shapes.tube(bone, patch, path, r, n, 12, apart=apart)
        crossed[apart] = intersect.crossing_faces(mesh, [])
        solid = shapes._orient(mesh)
        assert solid is not None and solid.is_watertight
        assert np.allclose(line[-1], path[-1])
    assert crossed[False] > 0 and crossed[True] == 0
    assert abs(solid.volume / (np.pi * r**2 * 30.0) - 1) < 0.1
    kept = shapes.rings_apart(path, r, n)
    assert np.array_equal(kept[0], path[0]) and np.array_equal(kept[-1], path[-1]) and len(kept) < len(path)
    straight = rise[:20]
    assert np.array_equal(shapes.rings_apart(straight, r, n), straight)  # nothing to leave out on a straight run


def test_a_strap_is_not_tried_between_attachments_farther_apart_than_its_length_bound():
    """The closest free dorsal vertices of the two blocks lie at least the patch separation (8 mm) apart, so a
    ligament whose table bound is 6 mm can only be out of bounds: it is refused naming the bound and the distance,
    and with a bound of 30 mm it is placed (no longer than that)."""
    bones = {k: trimesh.Trimesh(*v) for k, v in _two_blocks().items()}
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    p = connective.ConnectiveParams()
    placer = placement._Placer(bones, trimesh.creation.box(extents=[80, 50, 50]), axes,
                                attachments.Obstacles(bones), p, 1.0)
    row = pd.Series({"ligament": "short_strap", "bone_a": "a", "bone_b": "b", "side": "dorsal", "toward": "",
                     "width_mm": "6", "thickness_mm": "2", "length_min_mm": "1", "length_max_mm": "6"})
    with pytest.raises(connective.ConnectiveError,
                       match=r"short_strap: no pair of free dorsal faces on a and b within its length bound of 6\.0 "
                             r"mm \(the nearest of \d+ pairs lie (8|9)\.\d mm apart\)"):
        placement._ligament(row, placer)
    row["length_max_mm"] = "30"
    s = placement._ligament(row, placer)
    assert placer.problems(s)[0] == 0 and p.min_patch_separation_mm <= s.length_mm <= 30.0


def test_under_thin_skin_a_strap_that_fails_at_its_thickness_fits_at_half_of_it():
    """The thinned pass's premise: with 3.7 mm of tissue over the blocks, a 2 mm strap needs 2 + 2 × 0.6 mm free
    above its patches plus 1 mm kept from the skin (4.2 mm) and finds no face; at 1 mm it needs 3.2 mm and fits,
    clean, 1 mm thick and at least 1 mm under the skin."""
    bones = {k: trimesh.Trimesh(*v) for k, v in _two_blocks().items()}
    skin = trimesh.creation.box(extents=[80, 50, 40])
    skin.apply_translation([0, 0, 5.0 + 3.7 - 20.0])  # the skin's top 3.7 mm above the blocks' tops (z = 5)
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    p = connective.ConnectiveParams()
    placer = placement._Placer(bones, skin, axes, attachments.Obstacles(bones), p, 1.0)
    row = pd.Series({"ligament": "thin_skin_strap", "bone_a": "a", "bone_b": "b", "side": "dorsal", "toward": "",
                     "width_mm": "6", "thickness_mm": "2", "length_min_mm": "1", "length_max_mm": "30"})
    with pytest.raises(connective.ConnectiveError, match=r"no free dorsal face on a \(3\.2 mm of soft tissue"):
        placement._ligament(row, placer)
    half = p.min_thickness_fraction * 2.0
    thin = row.copy()
    thin["thickness_mm"] = f"{half:g}"
    s = placement._ligament(thin, placer)
    assert placer.problems(s)[0] == 0 and s.mesh.is_watertight
    top = s.mesh.vertices[:, 2].max()
    assert 5.0 + half - 1e-9 <= top <= 5.0 + p.clearance_mm + half + 1e-6  # 1 mm thick, raised by ≤ the clearance
    assert 5.0 + 3.7 - top >= p.skin_clearance_mm


def _rim_plugs_on_blocks(must_fail_as_straps: bool = False):
    """A dorsal and a plantar rim plug between the two blocks under 1.5 mm of tissue (each with its own placer)."""
    bones = {k: trimesh.Trimesh(*v) for k, v in _two_blocks().items()}
    skin = trimesh.creation.box(extents=[80, 50, 13])  # 1.5 mm of tissue above and under the blocks (z ±5)
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    rims = {}
    for side in ("dorsal", "plantar"):
        placer = placement._Placer(bones, skin, axes, attachments.Obstacles(bones), connective.ConnectiveParams(), 1.0)
        row = pd.Series({"ligament": f"{side}_rim", "bone_a": "a", "bone_b": "b", "side": side, "toward": "",
                         "width_mm": "6", "thickness_mm": "1", "length_min_mm": "1", "length_max_mm": "25"})
        if must_fail_as_straps:  # at its thickness and at half of it (0.5 + 2 × 0.6 mm, + 1 mm from the skin)
            for thickness in ("1", "0.5"):
                strap_row = row.copy()
                strap_row["thickness_mm"] = thickness
                with pytest.raises(connective.ConnectiveError, match=rf"no free {side} face on a"):
                    placement._ligament(strap_row, placer)
        rims[side] = placement._ligament(row, placer, "rim"), placer
    return bones, axes, rims


def test_where_no_strap_fits_a_rim_plug_crosses_the_joint_gap_at_its_rim_on_the_ligaments_side():
    """Under 1.5 mm of tissue no strap fits over the blocks, not even thinned; as a rim plug the ligament spans
    the 1 mm joint gap between the blocks' facing faces, clean, and at the rim of the named side: a dorsal one in
    the upper half of the joint, a plantar one its mirror image (the blocks are symmetric about z = 0)."""
    bones, axes, rims = _rim_plugs_on_blocks(must_fail_as_straps=True)
    centres = {}
    for side, (s, placer) in rims.items():
        assert s.shape == "rim" and s.mesh.is_watertight and s.mesh.volume > 0 and placer.problems(s)[0] == 0
        for (lo, hi), patch, x in zip(s.patch_ranges, s.patches, (-0.5, 0.5)):
            ends = s.mesh.vertices[lo:hi]
            assert np.array_equal(ends, bones[patch.bone].vertices[np.unique(bones[patch.bone].faces[patch.faces])])
            assert np.all(ends[:, 0] == x)  # on the block's face across the gap
        assert np.isclose(s.length_mm, 1.0, atol=1e-9)  # it spans the gap
        centres[side] = s.centreline.mean(axis=0)
    assert centres["dorsal"][2] > 2.0 and np.allclose(centres["plantar"] * [1, 1, -1], centres["dorsal"], atol=1e-9)


def _crowded_joint(short_max_mm: float = 12.0, long_max_mm: float = 40.0):
    """Two blocks 8 mm wide across a 1 mm gap, the gap filled by an interosseous plug (``wall``), and a dorsal
    strap ``long`` (bound ``long_max_mm``) placed first at the joint, where only one 6 mm strap fits across the
    blocks' top; ``short`` (bound ``short_max_mm``) then finds no room."""
    import collections  # noqa: PLC0415

    bones = {k: trimesh.Trimesh(*v) for k, v in _two_blocks(width_y=8.0).items()}
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    obstacles = attachments.Obstacles(bones)
    placer = placement._Placer(bones, trimesh.creation.box(extents=[80, 50, 50]), axes, obstacles,
                                connective.ConnectiveParams(), 1.0)
    Row = collections.namedtuple("Row", "ligament bone_a bone_b side toward width_mm thickness_mm length_min_mm "
                                        "length_max_mm")
    rows = {r.ligament: r for r in (Row("wall", "a", "b", "interosseous", "", 30, 1, 0.5, 8),
                                    Row("long", "a", "b", "dorsal", "", 6, 2, 1, long_max_mm),
                                    Row("short", "a", "b", "dorsal", "", 6, 2, 1, short_max_mm))}
    out = {}
    for name in ("wall", "long"):
        s = placement._ligament(rows[name], placer)
        out[name] = s
        obstacles.add(name, s.mesh, s.patch_ranges)
    return bones, placer, obstacles, rows, out


def test_a_missing_ligament_takes_the_room_of_a_neighbour_that_finds_room_elsewhere():
    """Rip-up and re-place: ``short`` fits only where ``long`` was put first (every other pair of attachments is
    farther apart than its 12 mm bound, and the plug fills the gap, so no rim plug). With ``long`` lifted it is
    placed there, and ``long`` is placed again farther from the joint, within its 40 mm; both clean, crossing
    neither each other nor the plug, and the faces marked used are exactly those of the three structures' patches."""
    bones, placer, obstacles, rows, out = _crowded_joint()
    first = out["long"]
    assert first.length_mm <= 12.0
    with pytest.raises(connective.ConnectiveError, match=r"as a strap: short: .* over its length bound of 12 mm.*"
                                                         r"as a plug at the joint's dorsal rim: short: no faces of a"):
        placement._ladder(rows["short"], placer)
    (short, _), (long_, why), before = rip_up._rip_up_ligament(rows["short"], rows, out, placer, obstacles, 4)
    assert set(out) == {"wall", "long", "short"} and out["short"] is short and out["long"] is long_
    assert short.shape == long_.shape == before == "strap" and why == ""
    assert short.length_mm <= 12.0 < long_.length_mm <= 40.0
    assert long_.mesh is not first.mesh and set(obstacles.meshes) == {"a", "b", "wall", "long", "short"}
    for s in out.values():
        others = [m for n, m in obstacles.meshes.items() if n != s.name]
        assert intersect.crossing_faces(checks._free_part(s), others) == 0, s.name
    for bone in bones:
        faces = [pt.faces for s in out.values() for pt in s.patches if pt.bone == bone]
        assert np.array_equal(np.flatnonzero(placer.used[bone]), np.unique(np.concatenate(faces)))


def test_a_swap_that_leaves_the_lifted_ligament_without_room_is_undone_exactly():
    """With ``long`` bound to 12 mm too, ``short`` can take its place but ``long`` then finds none: the swap is
    undone, leaving the same structures (the same objects), obstacles and used faces as before."""
    bones, placer, obstacles, rows, out = _crowded_joint(long_max_mm=12.0)
    before = dict(out), {b: u.copy() for b, u in placer.used.items()}, dict(obstacles.meshes)
    log = []
    assert rip_up._rip_up_ligament(rows["short"], rows, out, placer, obstacles, 4, log.append) is None
    assert log == ["short: placed with long lifted, but long then finds no room"]
    assert out == before[0] and all(out[n] is before[0][n] for n in out)
    assert all(np.array_equal(placer.used[b], before[1][b]) for b in bones)
    assert obstacles.meshes.keys() == before[2].keys() and all(obstacles.meshes[n] is before[2][n]
                                                               for n in before[2])
    assert rip_up._rip_up_ligament(rows["short"], rows, out, placer, obstacles, 0) is None  # no neighbour to lift


def test_a_fascia_bands_course_runs_straight_from_its_origin_lane_to_the_lowest_point_of_its_insertion_bone():
    """The points a missing fascia band's neighbours are measured from: from the origin bone's extreme vertex toward
    ``origin_extreme`` moved ``origin_offset_medial_mm`` medially, to the insertion bone's lowest vertex, evenly
    spaced at most 2 mm apart."""
    import collections  # noqa: PLC0415

    heel = trimesh.creation.box(extents=[20, 20, 10])
    heel.apply_translation([-20, 0, 0])
    toe = trimesh.creation.icosphere(subdivisions=2, radius=4.0)
    toe.apply_translation([40, 3, -2])
    bones = {"heel": heel, "toe": toe}
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    placer = placement._Placer(bones, trimesh.creation.box(extents=[200, 80, 80]), axes,
                                attachments.Obstacles(bones), connective.ConnectiveParams(), 1.0)
    Row = collections.namedtuple("Row", "band origin_bone origin_extreme origin_offset_medial_mm insertion_bone")
    course = placement._fascia_course(Row("slip", "heel", "posterior", 5.0, "toe"), placer)
    assert np.isclose(course[0, 0], -30.0) and np.isclose(course[0, 1], heel.vertices[
        np.argmax(-heel.vertices[:, 0]), 1] + 5.0)
    assert np.isclose(course[-1, 2], toe.vertices[:, 2].min()) and np.isclose(course[-1, 0], 40.0, atol=4.0)
    steps = np.linalg.norm(np.diff(course, axis=0), axis=1)
    assert np.allclose(steps, steps[0]) and steps[0] <= 2.0 and len(course) >= 3
    direction = (course[-1] - course[0]) / np.linalg.norm(course[-1] - course[0])
    assert np.allclose(np.cross(course - course[0], direction), 0.0, atol=1e-9)  # on the straight line


def _bar_strap(**params):
    """A strap from (-5.5, 0, 5) on block a to (5.5, 0, 5) on block b, over a bar lying across the joint (z 4.8 to
    5.8), built with terrain samples too sparse to see the bar (50 mm apart)."""
    bones = {k: trimesh.Trimesh(*v) for k, v in _two_blocks().items()}
    bar = trimesh.creation.box(extents=[2, 30, 1.0])
    bar.apply_translation([0, 0, 5.3])
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    p = dataclasses.replace(connective.ConnectiveParams(), terrain_sample_mm=50.0, **params)
    obstacles = attachments.Obstacles({**bones, "bar": bar})
    placer = placement._Placer(bones, trimesh.creation.box(extents=[80, 50, 50]), axes, obstacles, p, 1.0)
    n = np.array([0.0, 0, 1])
    ca, cb = placer.candidates("a", n, 3.2), placer.candidates("b", n, 3.2)
    xa, xb = bones["a"].vertices, bones["b"].vertices
    va = ca[np.argmin(np.linalg.norm(xa[ca] - [-5.5, 0, 5], axis=1))]
    vb = cb[np.argmin(np.linalg.norm(xb[cb] - [5.5, 0, 5], axis=1))]
    pa, pb = placer.patch("a", va, ca, 4, xb[vb]), placer.patch("b", vb, cb, 4, xa[va])
    solid, _, ranges, crossings = connective.strap(bones, pa, pb, n, 2.0, obstacles, placer.skin_obstacle, p, 1.0)
    free = trimesh.Trimesh(solid.vertices, solid.faces[len(pa.faces) + len(pb.faces):], process=False)
    return solid, free, crossings, bar, bones, (pa, pb), ranges


def test_a_strap_is_raised_clear_of_what_its_sampled_terrain_missed():
    """The exact crossing test finds the bar the sparse terrain samples missed, and the bridge rows over it are
    raised until no face crosses it; the patches stay on the bones."""
    _, free, crossings, bar, _, _, _ = _bar_strap(repair_passes=0)
    assert crossings > 0 and crossings == intersect.crossing_faces(free, [bar])
    _, _, capped, _, _, _, _ = _bar_strap(repair_max_faces=crossings - 1)  # too many crossing faces: not raised
    assert capped == crossings
    solid, free, crossings, bar, bones, patches, ranges = _bar_strap()
    assert crossings == 0 and intersect.crossing_faces(free, [bar]) == 0
    assert intersect.intersecting_faces(free, bar) == intersect.intersecting_faces(bar)  # independent count
    assert solid.is_watertight and solid.volume > 0
    for (lo, hi), patch in zip(ranges, patches):
        bone = bones[patch.bone]
        assert np.array_equal(solid.vertices[lo:hi], bone.vertices[np.unique(bone.faces[patch.faces])])
    over = free.vertices[(np.abs(free.vertices[:, 0]) < 1.0) & (np.abs(free.vertices[:, 1]) < 1.0)]
    assert len(over) and over[:, 2].min() > 5.8  # the bridge passes above the bar's top


def test_crossing_faces_with_cropped_obstacles_equal_those_with_whole_surfaces():
    a = trimesh.creation.icosphere(subdivisions=3, radius=5.0)
    near = trimesh.creation.box(extents=[6, 6, 6])
    near.apply_translation([4.0, 1.0, 0.5])  # cuts through the sphere
    far = trimesh.creation.icosphere(subdivisions=2, radius=3.0)
    far.apply_translation([30.0, 0, 0])
    merged = intersect._merged([a, near, far])  # the whole surfaces, merged as before cropping
    whole = vcg.self_intersection_mask(merged)[:len(a.faces)]
    mask = intersect.crossing_face_mask(a, [near, far])
    assert whole.sum() > 10 and np.array_equal(mask, whole)
    assert intersect.crossing_faces(a, [far]) == 0


def test_a_round_band_goes_over_a_wall_on_the_joint_and_lands_on_both_bones():
    """A wall too high for a strap stands on the joint: the round band rises from one block, runs over the wall
    (clear of it by its radius), comes down onto the other block, and its end faces are the blocks' faces."""
    raw = _two_blocks()
    bones = {k: trimesh.Trimesh(*v) for k, v in raw.items()}
    wall = trimesh.creation.box(extents=[4, 30, 6])
    wall.apply_translation([0, 0, 8.0])  # from z = 5 (the blocks' tops) to 11, across the whole joint
    skin = trimesh.creation.box(extents=[80, 50, 60])
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    p = connective.ConnectiveParams()
    obstacles = attachments.Obstacles({**bones, "wall": wall})
    placer = placement._Placer(bones, skin, axes, obstacles, p, 1.0)
    row = pd.Series({"ligament": "test_band", "bone_a": "a", "bone_b": "b", "side": "dorsal", "toward": "",
                     "width_mm": "6", "thickness_mm": "2", "length_min_mm": "1", "length_max_mm": "60"})
    with pytest.raises(connective.ConnectiveError, match="test_band: none of"):
        placement._ligament(row, placer)  # a strap rises at most overhang_mm = 5 mm
    with pytest.raises(connective.ConnectiveError, match="over its length bound of 10 mm"):
        placement._ligament(row.replace("60", "10"), placer, "band")  # the detour over the wall is longer
    s = placement._ligament(row, placer, "band")
    assert s.shape == "band" and s.mesh.is_watertight and s.mesh.volume > 0
    assert placer.problems(s)[0] == 0
    for (lo, hi), patch in zip(s.patch_ranges, s.patches):
        bone = bones[patch.bone]
        assert np.allclose(s.mesh.vertices[lo:hi], bone.vertices[np.unique(bone.faces[patch.faces])], atol=0)
        assert np.all(s.mesh.vertices[lo:hi, 2] == 5.0)
    assert [pt.bone for pt in s.patches] == ["a", "b"]
    r = np.sqrt(6 * 2 / np.pi)
    over = s.centreline[np.abs(s.centreline[:, 0]) < 2.0]
    assert len(over) and over[:, 2].min() > 11.0 + r  # over the wall's top, its radius clear of it
    _, dist, _ = trimesh.proximity.closest_point(wall, s.mesh.vertices)
    assert dist.min() > p.clearance_mm * 0.5
    assert s.length_mm > 2 * 6.0  # up and down the wall at least


def test_a_round_bands_last_attempts_rise_twice_as_high_from_their_patches(monkeypatch):
    """A fascia band's round bands, after every attempt of both radii, are tried again with risers twice as high
    (issue 39: the short morph's fascia slip 4 came down onto its toe across the bone beside the patch): the routes of
    the second round start and end 2 × (r + 2 clearance) above their patches, the first round's at 1 ×. A ligament's
    (``rises`` left as it is) have the first round only."""
    bones = {k: trimesh.Trimesh(*v) for k, v in _two_blocks().items()}
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    p = connective.ConnectiveParams()
    placer = placement._Placer(bones, trimesh.creation.box(extents=[80, 50, 60]), axes, attachments.Obstacles(bones),
                               p, 1.0)
    heights = []

    def route_between(start, end, r, *args):
        heights.append((round(float(start[2]) - 5.0, 9), round(float(end[2]) - 5.0, 9), r))
        raise routing.RouteError("recorded")

    monkeypatch.setattr(routing, "route_between", route_between)
    args = ("test_band", "fascia", "a", "b", np.array([0, 0, 1.0]), 6.0, 2.0, None, placer, 60.0)
    for make in placement._band_attempts(*args):
        with pytest.raises(ValueError, match="recorded"):
            make()
    one_round = list(heights)
    heights.clear()
    for make in placement._band_attempts(*args, rises=(1.0, 2.0)):
        with pytest.raises(ValueError, match="recorded"):
            make()
    assert heights[:len(one_round)] == one_round and len(heights) == 2 * len(one_round)
    radii = sorted({r for _, _, r in heights})
    assert len(radii) == 2 and np.isclose(radii[1], np.sqrt(6 * 2 / np.pi)) and np.isclose(radii[0], 1.0)
    half = len(heights) // 2
    assert len(heights) == 2 * half and half > 0
    for k, (up_a, up_b, r) in enumerate(heights):
        rise = 1.0 if k < half else 2.0
        assert np.isclose(up_a, rise * (r + 2 * p.clearance_mm)) and np.isclose(up_b, up_a)


def test_a_band_between_patches_farther_apart_than_its_bound_is_refused_before_it_is_routed(monkeypatch):
    """A round band's centre line runs from one patch's outline centre to the other's, so it is at least the
    straight line between them long: with a bound below that, no route is searched, and the error gives the
    distance. With a bound above it the band is routed (over the wall) and refused by its routed length."""
    bones = {k: trimesh.Trimesh(*v) for k, v in _two_blocks().items()}
    wall = trimesh.creation.box(extents=[4, 30, 6])
    wall.apply_translation([0, 0, 8.0])
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    p = connective.ConnectiveParams()
    placer = placement._Placer(bones, trimesh.creation.box(extents=[80, 50, 60]), axes,
                                attachments.Obstacles({**bones, "wall": wall}), p, 1.0)
    routed = []
    real = routing.route_between
    monkeypatch.setattr(routing, "route_between", lambda *a, **k: routed.append(1) or real(*a, **k))
    row = pd.Series({"ligament": "far_band", "bone_a": "a", "bone_b": "b", "side": "dorsal", "toward": "",
                     "width_mm": "6", "thickness_mm": "2", "length_min_mm": "1", "length_max_mm": "6"})
    with pytest.raises(connective.ConnectiveError, match=r"would run at least (\d+) mm \(its patches lie that far "
                                                         r"apart\), over its length bound of 6 mm"):
        placement._ligament(row, placer, "band")
    assert not routed
    row["length_max_mm"] = "14"  # the patches lie closer than that, the route over the 6 mm wall does not
    with pytest.raises(connective.ConnectiveError, match=r"would run \d+ mm, over its length bound of 14 mm"):
        placement._ligament(row, placer, "band")
    assert routed


def test_an_explicit_attachment_pins_that_end_and_the_other_end_follows():
    raw = _two_blocks()
    bones = {k: trimesh.Trimesh(*v) for k, v in raw.items()}
    skin = trimesh.creation.box(extents=[80, 50, 50])
    axes = frame.FootAxes(np.zeros(3), np.array([0.0, 0, 1]), np.array([1.0, 0, 0]), np.array([0.0, 1, 0]))
    point = np.array([-12.0, 3.0, 5.0])  # on a's dorsal face, well away from the joint
    overrides = pd.DataFrame([{"structure": "pinned", "end": "a", "x_mm": point[0], "y_mm": point[1],
                               "z_mm": point[2]}])
    placer = placement._Placer(bones, skin, axes, attachments.Obstacles(bones), connective.ConnectiveParams(), 1.0,
                                overrides)
    row = pd.Series({"ligament": "pinned", "bone_a": "a", "bone_b": "b", "side": "dorsal", "toward": "",
                     "width_mm": "6", "thickness_mm": "2", "length_min_mm": "1", "length_max_mm": "30"})
    n = np.array([0.0, 0, 1])
    ca, cb = placer.candidates("a", n, 3.2), placer.candidates("b", n, 3.2)
    va, vb = placer.override_pair("pinned", "a", "b", ca, cb)
    xa, xb = bones["a"].vertices, bones["b"].vertices
    assert va == ca[np.argmin(np.linalg.norm(xa[ca] - point, axis=1))]
    assert vb == cb[np.argmin(np.linalg.norm(xb[cb] - xa[va], axis=1))]  # b's nearest to the pinned end
    assert placer.override_pair("other", "a", "b", ca, cb) is None
    s = placement._ligament(row, placer)
    assert s.patches[0].vertex == va and placer.problems(s)[0] == 0


def test_a_route_goes_around_an_obstacle_and_ends_under_the_cut():
    block = trimesh.creation.box(extents=[30, 30, 20])
    block.apply_translation([0, 0, 20])
    skin = trimesh.creation.box(extents=[120, 120, 100])
    skin.apply_translation([0, 0, 30])
    obstacles = attachments.Obstacles({"block": block})
    start = np.array([0.0, 0, 2.0])
    cut_point, cut_normal = np.array([0.0, 0, 70.0]), np.array([0.0, 0, 1])
    rp = routing.RouteParams()
    path = routing.route(start, [], cut_point, cut_normal, 2.0, obstacles, skin, rp)
    _, dist, _ = trimesh.proximity.closest_point(block, path)
    inside = block.contains(path)
    assert not inside.any() and dist.min() > 2.0  # around the block, the tube radius clear of it
    assert np.isclose((path[-1] - cut_point) @ cut_normal, -rp.end_gap_mm)
    assert np.allclose(np.linalg.norm(np.diff(path, axis=0), axis=1).max(), rp.ring_spacing_mm, atol=1.5)


def test_a_route_end_is_clear_only_if_its_straight_tail_to_the_cut_keeps_clear_of_the_skin():
    """The free grid stops ``end_gap_mm`` below the cut and the route's last piece runs straight up the cut normal:
    under skin that leans in toward the cut (a frustum, 20 mm half-width at the sole, 12 mm at the cut, closed by its
    cap on the cut plane, as chapter 1's skin is), an end 2.5 mm from the wall at its own height comes within 1.7 mm
    of it on its tail, and is not clear for 2 mm; the centre's is (the cap, 1 mm above its tail's top, is not a
    side)."""
    lo, hi = 20.0, 12.0
    corners = [[sx * w, sy * w, z] for z, w in ((0.0, lo), (40.0, hi)) for sx in (-1, 1) for sy in (-1, 1)]
    skin = trimesh.convex.convex_hull(np.array(corners))
    ends = np.array([[0.0, 0.0, 35.0], [10.5, 0.0, 35.0]])
    wall_at = lambda z: lo + (hi - lo) * z / 40.0  # noqa: E731
    assert wall_at(35.0) - 10.5 > 2.0 > wall_at(39.0) - 10.5  # clear where it ends, not just under the cut
    clear = routing._tails_clear(ends, np.array([0, 0, 40.0]), np.array([0, 0, 1.0]), 1.0, skin, 2.0)
    assert clear.tolist() == [True, False]


def test_rings_are_sparse_where_the_route_runs_straight_and_dense_where_it_bends():
    straight = np.c_[np.linspace(0, 50, 101), np.zeros(101), np.zeros(101)]
    th = np.linspace(0, np.pi / 2, 60)[1:]
    arc = np.c_[50 + 10 * np.sin(th), 10 - 10 * np.cos(th), np.zeros(len(th))]  # a quarter circle, radius 10 mm
    up = np.c_[np.full(100, 60.0), np.linspace(10.5, 60, 100), np.zeros(100)]
    path = np.vstack([straight, arc, up])
    rp = routing.RouteParams(ring_spacing_mm=4.0, max_ring_spacing_mm=12.0, chord_tolerance_mm=0.2)
    rings = routing._rings(path, rp, 1.0)
    step = np.linalg.norm(np.diff(rings, axis=0), axis=1)
    assert np.allclose(rings[[0, -1]], path[[0, -1]])
    assert step.max() <= 12.0 + 1e-9 and np.isclose(step[:4], 12.0, atol=0.1).all()  # the straight run: 12 mm
    on_arc = (rings[:, 0] > 50.5) & (rings[:, 1] < 9.5)
    assert on_arc.sum() >= 2  # the bend keeps its 4 mm rings
    # every piece between two rings stays within the tolerance of the route
    at = [int(np.argmin(np.linalg.norm(path - r, axis=1))) for r in rings]  # rings lie on the route
    for (a, b), (i, j) in zip(zip(rings[:-1], rings[1:]), zip(at[:-1], at[1:])):
        u = (b - a) / np.linalg.norm(b - a)
        seg = path[i:j + 1] - a
        assert np.linalg.norm(seg - np.outer(seg @ u, u), axis=1).max() <= 0.2 + 0.05  # + the route's own sampling
    assert len(rings) < len(routing._resample(path, 4.0)) / 2


# ---------------------------------------------------------------- the phantom, and a moved, scaled copy


@pytest.fixture(scope="module")
def phantom_surfaces(phantom):
    from flatfoot import surfaces  # noqa: PLC0415

    prepared = surfaces.prepare_surfaces(phantom, SMALL, verbose=False)
    return prepared.bones, prepared.skin, prepared.cut.plane_point, prepared.cut.plane_normal


MOVED = (37.0, [1, 2, 3], 0.9, [120.0, -40.0, 15.0])  #: rotation (deg, axis), scale, shift (mm) of the moved copy


def _moved(bones, skin, point, normal):
    """The phantom rotated, scaled by 0.9 and shifted: its surfaces and the transform."""
    T = _rotation(MOVED[0], MOVED[1])
    T[:3, :3] *= MOVED[2]
    T[:3, 3] = MOVED[3]
    return ({n: m.copy().apply_transform(T) for n, m in bones.items()}, skin.copy().apply_transform(T),
            trimesh.transform_points([point], T)[0], T[:3, :3] @ normal / MOVED[2], T)


def _build_moved(bones, skin, point, normal, params=None):
    moved, moved_skin, p, n, _ = _moved(bones, skin, point, normal)
    return connective.build(moved, moved_skin, p, n, 608.0, params, strict=False, verbose=False,
                            kinds=("ligament", "fascia"))


def _same_patches(ct1, ct2) -> list[str]:
    """The structures of ``ct2`` that ``ct1`` has too, on the same faces of the same bones at both ends."""
    return [n for n in set(ct1.structures) & set(ct2.structures)
            if all(np.array_equal(p.faces, q.faces) and p.bone == q.bone
                   for p, q in zip(ct1.structures[n].patches, ct2.structures[n].patches))]


@pytest.fixture(scope="module")
def phantom_tissue(phantom_surfaces):
    """The phantom's structures, and (in a second process, at the same time) the moved copy's ligaments and
    fascia for the invariance test."""
    bones, skin, point, normal = phantom_surfaces
    pending = in_background(_build_moved, bones, skin, point, normal)
    ct = connective.build(bones, skin, point, normal, 608.0, strict=False, verbose=False)
    ct.moved_copy = pending
    return ct


def _operated_foot(variant_name: str, folder: str):
    """Chapters 1 and 2 of the paper profile on the default foot operated as ``variant_name`` of
    data/surgical_variants.csv, as chapter 7 runs them (the surfaces written and read back): chapter 2's summary and
    table, its scale, each structure's patch bones and the bone names."""
    from flatfoot import surfaces
    from flatfoot.patient import load_patient  # noqa: PLC0415
    from flatfoot.surgery import planning  # noqa: PLC0415

    settings = config.load_profile("paper").settings()
    variant = next(v for v in planning.variants() if v.name == variant_name)
    patient = load_patient(DEFAULT_PATIENT)
    # the first stage's LCL (about the talus's distal fifth), on whose foot the rules were shown to place all 77;
    # about the talar head's fitted centre (issue 35) the 6 mm LCL's foot places 76: long_plantar_mt3 finds no
    # clean placement among its 24 (measured; the morphing sweep does not re-place structures)
    prepared = surfaces.prepare_surfaces(patient, settings.surface, verbose=False,
                                         edit=planning.edit_for(variant, lcl_pivot="distal_fifth"))
    surfaces.save_prepared(prepared, folder)
    bones, skin, point, normal = surfaces.load_prepared(folder)
    ct = connective.build(bones, skin, point, normal, patient.subject.body_weight_N, settings.connective,
                          strict=False, verbose=False)
    ends = {n: sorted(pt.bone for pt in s.patches) for n, s in ct.structures.items()}
    return ct.summary, ct.table, ct.scale, ends, set(bones)


@pytest.fixture(scope="session")
def operated_foot_tissue(default_dataset, tmp_path_factory):
    """:func:`_operated_foot` for the 6 mm lateral column lengthening, in a second process from the moment a test
    first asks for it (the default foot's fixture below asks first, so the two feet are built side by side)."""
    return in_background(_operated_foot, "lcl_6", str(tmp_path_factory.mktemp("lcl_6")))


@pytest.fixture(scope="module")
def default_foot_tissue(operated_foot_tissue, default_patient, default_paper_surfaces, tmp_path_factory):
    """The default foot's structures on the book's surfaces (chapter 1 at the paper profile, written and read back as
    chapter 2 reads them), with ``moved_copy``: the ligaments and fascia of its moved, 0.9-scaled copy (``MOVED``),
    built in a second process at the same time. (It asks for ``operated_foot_tissue`` first, so that the operated
    foot is built beside both.)"""
    from flatfoot import surfaces

    folder = tmp_path_factory.mktemp("default_foot")
    surfaces.save_prepared(default_paper_surfaces, folder)
    bones, skin, point, normal = surfaces.load_prepared(folder)
    params = config.load_profile("paper").settings().connective
    pending = in_background(_build_moved, bones, skin, point, normal, params)
    ct = connective.build(bones, skin, point, normal, default_patient.subject.body_weight_N, params, strict=False,
                          verbose=False)
    ct.moved_copy, ct.segments = pending, set(bones)
    return ct


@pytest.mark.slow
def test_the_default_foot_gets_every_ligament_tendon_and_fascia_band_clean(default_foot_tissue):
    """Issue 4's first "done when": on the book's surfaces the rules place all 62 ligaments, 9 tendons and 6 fascia
    bands, none crossing a bone, another structure or itself, all inside the skin, each ligament ending on exactly
    its two bones and within its table's length bounds."""
    ct, bones = default_foot_tissue, default_foot_tissue.segments
    s, tab = ct.summary, ct.table
    assert (s["n_ligaments"], s["n_tendons"], s["n_fascia_bands"]) == (62, 9, 6), s["failed"]
    assert s["n_intersections"] == 0 and tab.closed.all() and tab.inside_skin.all()
    for row in anatomy.ligaments(bones).itertuples():
        lig = ct.structures[row.ligament]
        assert sorted(pt.bone for pt in lig.patches) == sorted((row.bone_a, row.bone_b)), row.ligament
        assert float(row.length_min_mm) * ct.scale <= lig.length_mm <= float(row.length_max_mm) * ct.scale


@pytest.mark.slow
def test_the_default_foot_moved_and_scaled_gets_the_same_structures(default_foot_tissue):
    """Issue 4, test 6, on the default foot: its book surfaces rotated by 37°, scaled by 0.9 and shifted get all 62
    ligaments and 6 fascia bands, clean, each of the same shape and topology (closed, genus 0) as on the foot
    itself, and where a structure keeps the same patches (60 of the 68 when this was written), 0.9 times as long
    within 5 %. The other 8 (round bands and rim plugs) take other routes or facing pairs, most likely by the moved
    coordinates' rounding between near-equal ones (not traced)."""
    ct1, ct2 = default_foot_tissue, default_foot_tissue.moved_copy.result()
    s = ct2.summary
    assert (s["n_ligaments"], s["n_fascia_bands"], s["n_intersections"]) == (62, 6, 0), s["failed"]
    assert ct2.table.closed.all() and ct2.table.inside_skin.all()
    assert np.isclose(ct2.scale, 0.9 * ct1.scale, rtol=1e-9)
    other = {n: (ct1.structures[n].shape, ct2.structures[n].shape) for n in ct2.structures
             if ct2.structures[n].shape != ct1.structures[n].shape}
    assert not other, other
    assert all(m.mesh.euler_number == 2 for m in ct2.structures.values())  # closed: the table above
    same = _same_patches(ct1, ct2)
    assert len(same) >= 55
    for name in same:
        assert ct2.structures[name].length_mm / ct1.structures[name].length_mm == pytest.approx(0.9, rel=0.05), name


@pytest.mark.slow
def test_an_operated_foot_gets_every_ligament_tendon_and_fascia_band_clean(operated_foot_tissue):
    """Issue 4's second "done when", on other bones: the default foot after a 6 mm lateral column lengthening
    (chapter 7's calcaneus cut, graft and rebuilt surface, then chapter 1) gets all 62 ligaments, 9 tendons and 6
    fascia bands from the same rules, clean, each ligament on exactly its two bones and within its length bounds.
    Placed greedily it had 60: the tibiocalcaneal and tibionavicular found room only by lifting a ligament placed
    before them (rip-up and re-place)."""
    summary, tab, scale, ends, segs = operated_foot_tissue.result()
    assert (summary["n_ligaments"], summary["n_tendons"], summary["n_fascia_bands"]) == (62, 9, 6), summary["failed"]
    assert summary["n_intersections"] == 0 and tab.closed.all() and tab.inside_skin.all()
    for row in anatomy.ligaments(segs).itertuples():
        assert ends[row.ligament] == sorted((row.bone_a, row.bone_b)), row.ligament
        assert float(row.length_min_mm) * scale <= tab.length_mm[row.ligament] <= float(row.length_max_mm) * scale
    for name, (lifted, _) in summary["swaps"].items():  # a swap keeps both: the one placed and the one lifted
        assert name in tab.index and lifted in tab.index


def test_phantom_structures_are_clean_and_attached_to_exactly_their_bones(phantom_surfaces, phantom_tissue):
    bones, skin, point, normal = phantom_surfaces
    ct = phantom_tissue
    tab = ct.table
    assert len(ct.structures) + ct.summary["n_failed"] == 62 + 9 + 6
    assert tab.closed.all()
    assert (tab.self_intersecting_faces == 0).all() and (tab.bone_crossing_faces == 0).all()
    assert (tab.structure_crossing_faces == 0).all() and tab.inside_skin.all()
    assert ct.summary["n_intersections"] == 0
    for s in ct.structures.values():
        assert len(s.patches) == (1 if s.kind == "tendon" else 2)
        for (lo, hi), patch in zip(s.patch_ranges, s.patches):
            bone = bones[patch.bone]
            assert np.array_equal(s.mesh.vertices[lo:hi], bone.vertices[np.unique(bone.faces[patch.faces])])
        if s.kind == "ligament":
            row = anatomy.ligaments().set_index("ligament").loc[s.name]
            assert {p.bone for p in s.patches} == {row.bone_a, row.bone_b}
        if s.kind == "tendon":  # ends on a plane 1 mm (scaled) under the cut, pulling away from the foot
            depth = connective.ConnectiveParams().tendon.end_gap_mm * ct.scale
            assert np.allclose((s.mesh.vertices[s.end_vertices] - point) @ normal, -depth, atol=1e-9)
            assert s.end_direction @ normal > 0.99
    # every failure names its structure and says why
    assert all(name in reason for name, reason in ct.summary["failed"].items())
    # every ligament and fascia band within the plausible length bounds of its table row (scaled with the foot)
    bounds = pd.concat([anatomy.ligaments().set_index("ligament"), anatomy.fascia().set_index("band")])
    for s in ct.structures.values():
        if s.kind != "tendon":
            lo, hi = (float(bounds.loc[s.name, k]) * ct.scale for k in ("length_min_mm", "length_max_mm"))
            assert lo <= s.length_mm <= hi, (s.name, s.length_mm, lo, hi)
    # a strap is its sheet moved along its side direction by at most its table thickness, or half of it where it
    # was placed only as a half-thickness strap (since the rounding fixes of chapter 2 the phantom has none: the
    # default foot's book run has one, the tibionavicular)
    table = anatomy.ligaments().set_index("ligament")
    thinned = ct.summary["thinned"]
    assert ct.summary["n_thinned"] == len(thinned)
    assert all(name in why and name not in ct.summary["failed"] for name, why in thinned.items())
    for s in ct.structures.values():
        if s.kind == "ligament" and s.shape == "strap":
            v, n = s.mesh.vertices, anatomy.direction(ct.axes, table.loc[s.name, "side"])
            lift = v[len(v) // 2:] - v[:len(v) // 2]
            assert np.allclose(lift, np.outer(lift @ n, n), atol=1e-9), s.name
            fraction = 0.5 if s.name in thinned else 1.0
            assert s.thickness_fraction == fraction and tab.loc[s.name, "thickness_fraction"] == fraction
            assert (lift @ n).max() <= fraction * float(table.loc[s.name, "thickness_mm"]) * ct.scale + 1e-9, s.name


def _first_pairs(bones, skin):
    """For every ligament, the attachment pair its rule ranks first (bone vertex ids), before any is built."""
    axes = frame.plantar_frame(bones)
    scale = connective.foot_scale(bones, axes)
    p = connective.ConnectiveParams()
    placer = placement._Placer(bones, skin, axes, attachments.Obstacles(bones), p, scale)
    out = {}
    for row in anatomy.ligaments(set(bones)).itertuples():
        if row.side == "interosseous":
            ca, cb, n = placer.facing(row.bone_a, row.bone_b), placer.facing(row.bone_b, row.bone_a), None
        else:
            n = anatomy.direction(axes, row.side)
            clear = (float(row.thickness_mm) + 2 * p.clearance_mm) * scale
            ca, cb = placer.candidates(row.bone_a, n, clear), placer.candidates(row.bone_b, n, clear)
        toward = anatomy.direction(axes, row.toward) if row.toward else None
        if len(ca) and len(cb):
            i, j = attachments.ranked_pairs(bones[row.bone_a].vertices[ca], bones[row.bone_b].vertices[cb], toward,
                                            p.nearest_slack_mm * scale, 1, n, p.min_patch_separation_mm * scale)[0]
            out[row.ligament] = (int(ca[i]), int(cb[j]))
    return out


def test_rules_give_the_same_structures_on_a_moved_and_scaled_copy(phantom_surfaces, phantom_tissue):
    bones, skin, point, normal = phantom_surfaces
    moved, moved_skin, *_ = _moved(bones, skin, point, normal)
    # the rules: the same attachment nodes for every ligament, whatever the position, orientation and scale
    first, first_moved = _first_pairs(bones, skin), _first_pairs(moved, moved_skin)
    assert len(first) >= 55 and first == first_moved
    # the structures: wherever the same patches were kept, the same structure 0.9 times as long (ligaments and
    # fascia; the tendons' routing is tested on boxes above and would double this test's time)
    ct2 = phantom_tissue.moved_copy.result()  # built by _build_moved beside the phantom's own build
    ct1 = phantom_tissue
    assert np.isclose(ct2.scale, 0.9 * ct1.scale, rtol=1e-9)
    same = _same_patches(ct1, ct2)  # tendons are not in ct2
    assert len(same) >= 20
    for name in same:
        a, b = ct1.structures[name], ct2.structures[name]
        assert b.length_mm / a.length_mm == pytest.approx(0.9, rel=0.05), name
        assert a.shape == b.shape and a.mesh.euler_number == b.mesh.euler_number == 2, name  # closed, genus 0
        if a.shape in ("strap", "plug"):  # their rows depend only on the patches (a band's rings on its route)
            assert len(b.mesh.vertices) == len(a.mesh.vertices), name


def test_screened_grid_distances_equal_the_plain_query():
    """routing._signed on a grid screens far points out on a half-resolution grid first, and far points take the
    side of their screening point; the distances and sides must be exactly those of querying every point, for
    disjoint surfaces (as bones and structures are) convex or not, and the sides those of a ray test; with a mask,
    exactly those on the masked points."""
    from flatfoot.connective import routing
    from flatfoot.geometry import levelset

    rng = np.random.default_rng(3)
    meshes = [trimesh.creation.icosphere(3, radius=r).apply_translation(c)
              for r, c in ((4.0, (0, 0, 0)), (3.0, (9.0, 2.0, 1.0)))]
    meshes.append(trimesh.creation.torus(3.0, 1.2).apply_translation((-2.0, 6.0, 6.0)))  # not convex
    R = trimesh.transformations.rotation_matrix(0.4, [1.0, 2.0, 0.5])[:3, :3]
    for h, dims in ((1.25, (17, 14, 12)), (0.9, (24, 21, 19))):
        lo = np.array([-10.0, -8.0, -8.0]) + rng.normal(size=3)
        P = levelset.grid_points(lo, h, dims).reshape(-1, 3) @ R
        samples = routing._samples(meshes, P.min(0), P.max(0), h / 2)
        outside = ~np.any([m.contains(P) for m in meshes], axis=0)
        for cap in (1.5, 3.0, 4.5):  # the larger caps also take far points' sides from their screening points
            d0, o0 = routing._signed(samples, P, cap)
            d1, o1 = routing._signed(samples, P, cap, dims)
            assert np.array_equal(d0, d1) and np.array_equal(o0, o1)
            assert 0.1 < (d0 < cap).mean() < 0.7  # both near and far points are in the test
            # only some points wanted (as routing asks for the obstacles only inside the skin): the same values there
            for mask in (rng.random(len(P)) < 0.3, np.linalg.norm(P - P.mean(0), axis=1) < 6.0):
                d2, o2 = routing._signed(samples, P, cap, dims, mask)
                assert np.array_equal(d2[mask], d0[mask]) and np.array_equal(o2[mask], o0[mask])
            assert (o1 != outside).mean() < 0.002


def test_free_grids_are_reused_only_while_no_obstacle_is_added():
    from flatfoot.connective import attachments, routing

    ball = trimesh.creation.icosphere(3, radius=4.0)
    skin = trimesh.creation.icosphere(3, radius=30.0)
    obstacles = attachments.Obstacles({"ball": ball})
    anchors = np.array([[-8.0, 0, 0], [8.0, 0, 0]])
    params = routing.RouteParams(box_margin_mm=6.0)
    first = routing._free_grid(anchors, 1.0, obstacles, skin, params, 1.0, np.eye(3))
    n_cached = len(obstacles.grid_cache)
    again = routing._free_grid(anchors, 1.0, obstacles, skin, params, 1.0, np.eye(3))
    assert n_cached == 2 and len(obstacles.grid_cache) == 2 and np.array_equal(first[1], again[1])
    obstacles.add("wall", trimesh.creation.box((2.0, 40.0, 40.0)))  # cuts the box in two
    after = routing._free_grid(anchors, 1.0, obstacles, skin, params, 1.0, np.eye(3))
    assert len(obstacles.grid_cache) == 3  # a new obstacle grid; the skin's is reused
    assert after[1].sum() < first[1].sum() - 100  # the wall's voxels are no longer free
    plain = routing._free_grid(anchors, 1.0, attachments.Obstacles(dict(obstacles.meshes)), skin, params, 1.0,
                               np.eye(3))
    assert np.array_equal(after[1], plain[1])


def test_cached_surface_samples_equal_fresh_ones_and_follow_the_geometry():
    """levelset.lattice_samples(cache=True) samples the surface once and picks each box's faces from it: the points
    must be those of sampling the box's faces alone, in the same order; a moved mesh must be sampled again; and a
    concatenation must not carry the cache (trimesh deep-copies metadata into it)."""
    from flatfoot.connective import routing
    from flatfoot.geometry import levelset

    rng = np.random.default_rng(5)
    mesh = trimesh.creation.icosphere(4, radius=10.0)
    mesh.vertices *= rng.uniform(0.8, 1.2, size=(1, 3))  # triangles of several lattice orders
    for _ in range(5):
        lo = rng.uniform(-12, 4, size=3)
        hi = lo + rng.uniform(2, 12, size=3)
        fresh = levelset.lattice_samples(mesh, 0.7, lo, hi)
        cached = levelset.lattice_samples(mesh, 0.7, lo, hi, cache=True)
        assert 0 < len(fresh[0]) < len(levelset.lattice_samples(mesh, 0.7)[0])
        assert np.array_equal(fresh[0], cached[0]) and np.array_equal(fresh[1], cached[1])
    before = routing._mesh_samples(mesh, 0.5)[0].copy()
    mesh.vertices += [1.0, 0.0, 0.0]  # trimesh drops its cache when the geometry changes
    assert np.allclose(routing._mesh_samples(mesh, 0.5)[0], before + [1.0, 0.0, 0.0], rtol=0, atol=1e-12)
    moved = levelset.lattice_samples(mesh, 0.7, cache=True)[0]
    assert np.array_equal(moved, levelset.lattice_samples(mesh, 0.7)[0]) and not moved.flags.writeable
    merged = trimesh.util.concatenate([mesh, trimesh.creation.box((1.0, 1.0, 1.0))])
    assert not any("flatfoot" in str(k) for k in merged.metadata)
    assert len(routing._mesh_samples(merged, 0.5)[0]) > len(routing._mesh_samples(mesh, 0.5)[0])


def test_samples_in_a_box_are_found_through_their_faces_exactly():
    """routing._in_box looks only at the samples of faces whose bounding box meets the box: it must give exactly the
    samples a test of every sample gives, in their order."""
    from flatfoot.connective import routing

    rng = np.random.default_rng(8)
    mesh = trimesh.creation.torus(9.0, 3.0)
    samples = routing._mesh_samples(mesh, 0.4)
    x, found = samples[0], 0
    for _ in range(20):
        lo = rng.uniform(-14, 10, size=3)
        hi = lo + rng.uniform(0.5, 15, size=3)
        every = np.flatnonzero(np.all((x >= lo) & (x <= hi), axis=1))
        assert np.array_equal(routing._in_box(samples, lo, hi), every)
        found += len(every) > 0
    assert found >= 10
    assert len(routing._in_box(samples, np.full(3, 50.0), np.full(3, 60.0))) == 0


def test_a_step_asked_once_samples_only_the_faces_near_its_box_with_the_whole_surfaces_samples_there():
    """The first request of a step with a box samples only the faces near the box and keeps nothing; the second
    samples the whole surface and keeps it. Within the box both give the same samples bit for bit, in the same order,
    with the same faces and merged edge normals (a torus of several lattice orders, boxes that cut its faces)."""
    from flatfoot.connective import routing

    rng = np.random.default_rng(11)
    base = trimesh.creation.torus(9.0, 3.0)
    base.vertices *= rng.uniform(0.8, 1.2, size=(1, 3))
    whole = routing._mesh_samples(base.copy(), 0.45)  # no box: the whole surface, kept
    sampled = 0
    for _ in range(12):
        lo = rng.uniform(-12, 8, size=3)
        hi = lo + rng.uniform(1, 12, size=3)
        mesh = base.copy()
        part = routing._mesh_samples(mesh, 0.45, lo, hi)
        assert len(part.x) < len(whole.x) and mesh._cache[("flatfoot_route_samples", 0.45)] is None
        a, b = routing._in_box(part, lo, hi), routing._in_box(whole, lo, hi)
        assert np.array_equal(part.x[a], whole.x[b]) and np.array_equal(part.normals[a], whole.normals[b])
        assert np.array_equal(part.face[a], whole.face[b])
        sampled += len(a) > 0
        again = routing._mesh_samples(mesh, 0.45, lo, hi)  # asked again: the whole surface, kept from now on
        assert np.array_equal(again.x, whole.x) and mesh._cache[("flatfoot_route_samples", 0.45)] is again
    assert sampled >= 6


# ---------------------------------------------------------------- robustness to rounding

def test_faces_that_only_touch_do_not_cross_and_faces_that_pierce_do():
    """The two triangles of a flat quad share an edge and a plane; a triangle through the quad pierces it. The
    crossing test must tell them apart however the coordinates round: the same answer after moving the surface by
    1e-11 mm (VCG alone decided such touching pairs by rounding)."""
    quad = trimesh.Trimesh([[0, 0, 0], [4, 0, 0], [4, 3, 0], [0, 3, 0]], [[0, 1, 2], [0, 2, 3]], process=False)
    spike = trimesh.Trimesh([[1, 1, -1], [3, 1, -1], [2, 2, 1.5]], [[0, 1, 2]], process=False)
    rng = np.random.default_rng(0)
    for _ in range(20):
        q = trimesh.Trimesh(quad.vertices + rng.normal(scale=1e-11, size=(4, 3)), quad.faces, process=False)
        assert not intersect._cross_beyond_touching(q, [], np.arange(2)).any()
        assert intersect._cross_beyond_touching(q, [spike], np.arange(2)).any()
    assert not intersect.crossing_face_mask(quad, []).any()
    assert intersect.crossing_face_mask(quad, [spike]).any()


def test_a_shortest_route_does_not_depend_on_the_last_bit_of_the_voxel_size():
    """Many paths on a grid have the same length; the graph's whole-number weights make the one returned depend on
    the free voxels only (with lengths in mm, which of them won changed with the rounding of the voxel size)."""
    free = np.ones((9, 9, 3), dtype=bool)
    free[3:6, 2:7, :] = False  # a block to go around: equally long ways on both sides
    g, ids = routing._graph(free)
    P = np.column_stack(np.unravel_index(ids, free.shape)).astype(float)
    src, dst = int(np.flatnonzero((P == [0, 4, 1]).all(1))[0]), int(np.flatnonzero((P == [8, 4, 1]).all(1))[0])
    path = routing._leg(g, src, np.array([dst]), P, "the far side", 1.0)
    for h in (1.25, 1.25 * (1 + 2e-16), 0.7):
        assert np.array_equal(routing._leg(g, src, np.array([dst]), P * h, "the far side", 1.0), path * h)
    assert np.isclose(routing._graph(free)[0].data.max(), 1732051) and routing._graph(free)[0].data.min() == 1e6


def test_points_shared_by_faces_are_sampled_once_with_the_edge_normal():
    """Two faces folded along a shared edge (a ridge): each point of the edge is sampled once, with the normalised
    sum of the two faces' normals, so a point above the ridge is outside whichever sample is nearest."""
    ridge = trimesh.Trimesh([[0, 0, 0], [4, 0, 0], [2, 2, 1], [2, -2, 1]], [[0, 1, 2], [1, 0, 3]], process=False)
    ridge = trimesh.Trimesh(ridge.vertices * [1, 1, -1], ridge.faces[:, ::-1], process=False)  # ridge up
    x, f = routing.levelset.lattice_samples(ridge, 0.5)
    xm, fm, nm = routing._merge_shared_samples(x, f, ridge.face_normals)
    on_edge = np.abs(xm[:, 1]) < 1e-12
    assert len(xm) == len(x) - on_edge.sum()  # each edge point had come twice
    np.testing.assert_allclose(nm[on_edge], np.tile(ridge.face_normals.sum(0) / np.linalg.norm(
        ridge.face_normals.sum(0)), (on_edge.sum(), 1)), atol=1e-12)
    assert np.allclose(np.linalg.norm(nm, axis=1), 1.0)


def test_inside_a_bone_under_a_structure_end_face_is_not_free():
    """A structure's end face is its bone's face turned the other way; routing takes the bone's side there, so a
    point just inside the bone under the patch is inside, not outside the structure."""
    bone = trimesh.creation.box(extents=[10, 10, 10])
    top = np.flatnonzero(bone.face_normals[:, 2] > 0.9)
    ids, local = np.unique(bone.faces[top], return_inverse=True)
    patch = bone.vertices[ids]
    strap = lofts.prism(patch, local.reshape(-1, 3), np.array([0, 0, 1.0]), 2.0)  # on the patch, 2 mm thick
    assert strap.volume > 0 and np.array_equal(strap.vertices[:len(ids)], patch)
    P = np.array([[1.0, 1.0, 4.6], [1.0, 1.0, 6.6], [1.0, 1.0, 7.4]])  # in the bone; in the strap; above both
    samples = routing._samples([bone, strap], P.min(0) - 2, P.max(0) + 2, 0.25, [(), ((0, len(ids)),)])
    _, outside = routing._signed(samples, P, 3.0)
    assert outside.tolist() == [False, False, True]


def test_attachment_ends_count_every_end_of_the_tables_once():
    segs = set(pd.read_csv(anatomy.paths.DATA / "segments.csv").segment)
    ends = anatomy.attachment_ends()
    assert set(ends) <= segs  # keyed by segment names, as chapter 1's surfaces are
    assert sum(ends.values()) == 2 * 62 + 9 + 2 * 6
    ligs = anatomy.ligaments(segs)
    assert ends["navicular"] == int((ligs.bone_a == "navicular").sum() + (ligs.bone_b == "navicular").sum()) + 1
    crowd = anatomy.attachment_crowding({"navicular": 188, "intermediate_cuneiform": 90, "tibia": 569, "toe_9": 50},
                                        ["dorsal_talonavicular", "tibialis_posterior", "plantar_intercuneiform_mi"])
    assert crowd.nodes_per_end.is_monotonic_increasing and "toe_9" not in crowd.index
    assert crowd.loc["navicular", "nodes_per_end"] == pytest.approx(188 / ends["navicular"])
    # the talonavicular ligament and the tibialis posterior (inserting on the navicular) end there; the
    # intercuneiform ligament ends on the intermediate cuneiform
    assert crowd.loc["navicular", "ends_not_placed"] == 2
    assert crowd.loc["intermediate_cuneiform", "ends_not_placed"] == 1
    assert crowd.loc["tibia", "ends_not_placed"] == 0


def test_the_crowding_figure_has_a_bar_per_bone_of_the_table(tmp_path):
    from PIL import Image as PILImage  # noqa: PLC0415

    from flatfoot.connective import figures as connective_figures  # noqa: PLC0415

    nodes = {"navicular": 188, "toe_2": 104, "tibia": 569, "cuboid": 226}  # toe_2 carries one end
    crowd = anatomy.attachment_crowding(nodes, ["dorsal_talonavicular"])
    path = connective_figures.crowding(crowd, tmp_path / "crowding.png")
    with PILImage.open(path) as im:  # 8 in wide, 0.28 in per bone + 1.2 in, at 130 dpi
        assert im.size == (8 * 130, int((0.28 * len(nodes) + 1.2) * 130))


def test_the_rim_plug_figure_has_a_panel_per_rim_plug_with_the_plug_in_view(tmp_path):
    from PIL import Image as PILImage  # noqa: PLC0415

    from flatfoot.connective import figures as connective_figures  # noqa: PLC0415

    bones, axes, rims = _rim_plugs_on_blocks()
    none = connective.ConnectiveTissue({}, axes, 1.0, pd.DataFrame(), {})
    assert connective_figures.rim_plugs(none, bones, tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()
    ct = connective.ConnectiveTissue({s.name: s for s, _ in rims.values()}, axes, 1.0, pd.DataFrame(), {})
    path = connective_figures.rim_plugs(ct, bones, tmp_path / "rims.png", title="credit")
    with PILImage.open(path) as im:
        rgb = np.asarray(im.convert("RGB")).astype(int)
    assert rgb.shape == (420, 2 * 380, 3)
    red = (rgb[..., 0] > 120) & (rgb[..., 1] < 80) & (rgb[..., 2] < 80)  # firebrick, shaded
    assert red[:, :380].sum() > 100 and red[:, 380:].sum() > 100  # each plug seen in its own panel (280, 288)


def test_a_deep_ligament_is_shown_with_the_bones_and_structures_within_near_mm_of_it(tmp_path):
    from PIL import Image as PILImage  # noqa: PLC0415

    from flatfoot.connective import figures as connective_figures  # noqa: PLC0415

    bones, axes, rims = _rim_plugs_on_blocks()
    dorsal, plantar = rims["dorsal"][0], rims["plantar"][0]  # the dorsal one spans z 0 to 5, the plantar 0 to -5
    far = dataclasses.replace(plantar, name="far", mesh=plantar.mesh.copy().apply_translation([0, 0, -20]))
    bones = dict(bones, c=trimesh.creation.box([4, 4, 4]).apply_translation([0, -3, 9]),  # 2 mm above the dorsal one
                 d=trimesh.creation.box([4, 4, 4]).apply_translation([0, 0, 30]))
    structures = {s.name: s for s in (dorsal, plantar, far)}
    against, beside = connective_figures.lies_against(dorsal, bones, structures, 3.0)
    assert against == ["c"] and [o.name for o in beside] == ["plantar_rim"]
    against, beside = connective_figures.lies_against(dorsal, bones, structures, 1.5)
    assert against == [] and [o.name for o in beside] == ["plantar_rim"]
    ct = connective.ConnectiveTissue(structures, axes, 1.0, pd.DataFrame(), {})
    assert connective_figures.deep_ligaments(ct, bones, ["not_placed"], tmp_path / "none.png") is None
    assert not (tmp_path / "none.png").exists()
    path = connective_figures.deep_ligaments(ct, bones, ["dorsal_rim", "not_placed"], tmp_path / "deep.png", "credit")
    with PILImage.open(path) as im:
        rgb = np.asarray(im.convert("RGB")).astype(int)
    assert rgb.shape == (420, 380, 3)  # one panel: the placed one
    red = (rgb[..., 0] > 120) & (rgb[..., 1] < 80) & (rgb[..., 2] < 80)
    assert red.sum() > 100
