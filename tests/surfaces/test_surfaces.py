"""Surface repair, segment fusion and joint gaps (issue: surface meshes ready for meshing) — partial."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from flatfoot import surfaces
from flatfoot.geometry import intersect, proximity
from flatfoot.interfaces import manifold
from flatfoot.patient import bones as canon
from flatfoot.surfaces import gaps, segments, simplify
from flatfoot.surfaces.repair import SurfaceError, repair_surface

#: The phantom's small surfaces (the class defaults before they became the paper profile's, bar the budget).
SMALL = surfaces.SurfaceParams(surface_node_budget=3000, skin_node_weight=0.4, nodes_per_attachment=0)


def test_repair_drops_the_stray_sliver_of_distal_phalanx_5(default_patient):
    mesh, rep = repair_surface(default_patient.bones["distal_phalanx_5"], "distal_phalanx_5.stl")
    assert rep.dropped_components == 1 and rep.dropped_faces == 14
    assert mesh.is_watertight and mesh.body_count == 1 and mesh.volume == pytest.approx(143.13, abs=0.05)


def test_repair_fixes_winding_duplicates_and_small_holes():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=5.0)
    inverted = trimesh.Trimesh(sphere.vertices, sphere.faces[:, ::-1], process=False)
    fixed, rep = repair_surface(inverted, "inverted.stl")
    assert rep.flipped and fixed.volume == pytest.approx(sphere.volume, rel=1e-9)
    holed = trimesh.Trimesh(sphere.vertices, np.vstack([sphere.faces[1:], sphere.faces[:1], sphere.faces[:1]]),
                            process=False)
    holed.update_faces(np.r_[np.ones(len(holed.faces) - 2, bool), True, False])
    keep = np.ones(len(holed.faces), dtype=bool)
    keep[-1] = False  # remove one triangle: a 3-edge hole
    holed.update_faces(keep)
    fixed, rep = repair_surface(holed, "holed.stl")
    assert fixed.is_watertight and rep.holes_filled == 3 and rep.duplicate_faces == 0


def test_repair_refuses_a_surface_with_a_large_opening():
    sphere = trimesh.creation.icosphere(subdivisions=3, radius=5.0)
    top = sphere.triangles_center[:, 2] > 3.0
    open_mesh = trimesh.Trimesh(sphere.vertices, sphere.faces[~top], process=False)
    with pytest.raises(SurfaceError, match=r"^cup\.stl: not closed: \d+ open-boundary edges"):
        repair_surface(open_mesh, "cup.stl", max_hole_edges=5)


def test_default_foot_gives_the_papers_17_segments_plus_shank(default_patient):
    bones = {n: repair_surface(m, n)[0] for n, m in default_patient.bones.items()}
    segs = segments.build_segments(bones, canon.segment_table())
    foot = [s for s in segs if s not in ("tibia", "fibula")]
    assert len(foot) == 17 and len(segs) == 19
    assert all(m.is_watertight and m.body_count == 1 for m in segs.values())
    # a fused toe holds its phalanges (less the thin layer carved where they touch) plus the bridge across
    # the joint space: within a few per cent of their summed volume
    total = bones["proximal_phalanx_1"].volume + bones["distal_phalanx_1"].volume
    assert 0.97 * total <= segs["toe_1"].volume <= 1.02 * total
    # and its surface has no creases sharper than 120° (uniting interpenetrating phalanges left 119)
    assert (np.degrees(segs["toe_1"].face_adjacency_angles) > 120).sum() <= 5


def test_phantom_toes_are_bridged_across_their_joint_spaces(phantom):
    segs = segments.build_segments(phantom.bones, canon.segment_table())
    for k in range(1, 6):
        toe = segs[f"toe_{k}"]
        assert toe.is_watertight and toe.body_count == 1
    separate = segments.build_segments(phantom.bones, canon.separate_phalanges(canon.segment_table()))
    assert len(separate) == 28


def test_gap_resolution_opens_an_overlap_and_splits_it_by_volume():
    big = trimesh.creation.icosphere(subdivisions=4, radius=6.0)
    small = trimesh.creation.icosphere(subdivisions=4, radius=3.0)
    small.apply_translation([8.0, 0, 0])  # centres 8 mm apart: 1 mm overlap
    assert proximity.min_gap(big, small) == pytest.approx(-1.0, abs=0.02)
    out, rep = gaps.resolve_gaps({"big": big, "small": small}, min_gap_mm=1.0)
    gap = proximity.min_gap(out["big"], out["small"])
    assert gap >= 0.97 and rep.min_gap_after_mm == pytest.approx(gap)
    # 2 mm to remove, split by volume: the big sphere (8× the volume) gives most of it
    assert rep.max_move_mm["big"] > 5 * rep.max_move_mm["small"]
    assert rep.max_move_mm["big"] >= 2.0 * 8 / 9
    # far from the contact nothing moved
    far = big.vertices[:, 0] < 0
    assert np.abs(out["big"].vertices[far] - big.vertices[far]).max() == 0.0
    assert out["big"].is_watertight and out["small"].is_watertight


def test_volume_lost_to_gap_repair_comes_back_away_from_the_gap():
    """gaps.restore_volumes: each sphere regains its volume to 1e-6, nothing within the clear zone moves, the gap holds,
    and the offset elsewhere is the uniform one a sphere needs (ΔV over the free area)."""
    big = trimesh.creation.icosphere(subdivisions=4, radius=6.0)
    small = trimesh.creation.icosphere(subdivisions=4, radius=3.0)
    small.apply_translation([8.0, 0, 0])
    volumes = {"big": big.volume, "small": small.volume}
    opened, _ = gaps.resolve_gaps({"big": big, "small": small}, min_gap_mm=1.0)
    lost = 1 - opened["big"].volume / big.volume
    assert lost > 0.005  # the repair cost the big sphere some volume
    gap = proximity.min_gap(opened["big"], opened["small"])
    out = gaps.restore_volumes(opened, volumes, clear_of_mm=1.5, ramp_mm=1.5)
    for n in out:
        assert out[n].volume == pytest.approx(volumes[n], rel=1e-6)
        assert out[n].is_watertight
    d = proximity.signed_gap(opened["big"].vertices, opened["small"])
    still = d < 1.5
    assert still.sum() > 10
    assert np.abs(out["big"].vertices[still] - opened["big"].vertices[still]).max() == 0.0
    assert proximity.min_gap(out["big"], out["small"]) == pytest.approx(gap, abs=1e-9)
    # far side of the big sphere: moved outward along the normal by about ΔV / free area
    far = opened["big"].vertices[:, 0] < -3
    radial = np.linalg.norm(out["big"].vertices[far], axis=1) - np.linalg.norm(opened["big"].vertices[far], axis=1)
    free = (d >= 3.0)
    vertex_area = np.bincount(opened["big"].faces.ravel(), np.repeat(opened["big"].area_faces / 3, 3))
    expect = (volumes["big"] - opened["big"].volume) / vertex_area[free].sum()
    assert radial.min() > 0 and radial.mean() == pytest.approx(expect, rel=0.1)


@pytest.mark.parametrize("which", ["default", "phantom"])
def test_shank_cut_caps_conform_and_do_not_overlap(which, request):
    from flatfoot.patient import frame
    from flatfoot.surfaces import shank

    p = request.getfixturevalue("default_patient" if which == "default" else "phantom")
    axes = frame.foot_axes(p.bones)
    skin = repair_surface(p.skin, "skin", closed=False)[0]
    h = shank.default_cut_height_mm(axes, p.bones, skin)
    cut = shank.cut_shank(p.bones["tibia"], p.bones["fibula"], skin, axes, h)
    level = cut.plane_point @ cut.plane_normal
    env = cut.skin
    assert env.is_watertight and env.volume > 0
    assert cut.tibia.is_watertight and cut.fibula.is_watertight
    for m in (env, cut.tibia, cut.fibula):
        assert (m.vertices @ cut.plane_normal).max() == pytest.approx(level, abs=1e-6)
    on_plane = np.abs(env.vertices @ cut.plane_normal - level)[env.faces].max(axis=1) < 1e-6
    # the envelope's flat top is the skin's cross-section, tiled once: the annulus plus the two bone caps
    top_area = env.area_faces[on_plane].sum()
    bone_caps = sum(m.area_faces[np.abs(m.vertices @ cut.plane_normal - level)[m.faces].max(axis=1) < 1e-6].sum()
                    for m in (cut.tibia, cut.fibula))
    section = trimesh.intersections.mesh_plane(skin, cut.plane_normal, cut.plane_point)
    assert len(section) > 0 and bone_caps < top_area
    # every bone cap vertex is also an envelope vertex (shared nodes at the fixed boundary)
    for name, mesh in (("tibia", cut.tibia), ("fibula", cut.fibula)):
        caps = mesh.vertices[cut.cap_nodes[name]]
        d = np.min(np.linalg.norm(env.vertices[None, :, :] - caps[:, None, :], axis=2), axis=1)
        assert d.max() < 1e-9


def test_shank_cut_refuses_a_skin_that_is_too_short(phantom):
    from flatfoot.patient import frame
    from flatfoot.surfaces import shank

    axes = frame.foot_axes(phantom.bones)
    with pytest.raises(SurfaceError, match="does not cross the cut plane|does not reach the cut height"):
        shank.cut_shank(phantom.bones["tibia"], phantom.bones["fibula"], phantom.skin, axes, 400.0)


@pytest.fixture(scope="module")
def phantom_prepared(phantom):
    """Chapter 1 on the phantom at the ci profile's budget."""
    from flatfoot import surfaces

    return surfaces.prepare_surfaces(phantom, SMALL, verbose=False)


def test_prepare_surfaces_on_the_phantom(phantom_prepared):
    """End to end on the phantom: what already holds (the issue's remaining checks are listed in its note)."""
    r = phantom_prepared
    s = r.summary
    assert s["n_bone_segments"] == 17 and s["all_watertight"]
    assert s["min_bone_gap_mm"] >= 1.0 and s["min_skin_clearance_mm"] >= 1.0
    assert s["max_hausdorff_mm"] <= 1.0
    assert abs(s["surface_nodes_after"] / 3000 - 1) < 0.10
    assert r.skin.is_watertight and r.cut.tibia.is_watertight
    assert set(r.table.index) == set(r.bones) | {"skin"}
    # the cap plane is tiled exactly once, nothing rises above it, and no faces cross anywhere else
    assert s["cap_overlap_mm2"] < 1e-6 and s["max_height_above_cut_mm"] < 1e-9
    assert s["n_intersecting_faces"] == 0, s["intersections"]


def test_nodes_per_attachment_gives_the_crowded_phantom_bones_their_floor_on_top_of_the_budget(phantom,
                                                                                               phantom_prepared):
    from flatfoot import surfaces
    from flatfoot.patient import anatomy

    plain = phantom_prepared
    params = surfaces.SurfaceParams(surface_node_budget=3000, skin_node_weight=0.4, nodes_per_attachment=20)
    floored = surfaces.prepare_surfaces(phantom, params, verbose=False)
    ends = anatomy.attachment_ends()
    raised = [b for b, m in plain.bones.items() if b in ends and len(m.vertices) < 0.9 * 20 * ends[b]]
    assert "navicular" in raised  # 14 ends on a small bone: the phantom's budget leaves it far fewer than 280 nodes
    for b in raised:  # decimation reaches its target within a few nodes; gap repair may add some
        assert len(floored.bones[b].vertices) >= 0.95 * 20 * ends[b], b
    added = floored.summary["surface_nodes_added_for_attachments"]
    assert plain.summary["surface_nodes_added_for_attachments"] == 0 < added
    more = floored.summary["surface_nodes_after"] - plain.summary["surface_nodes_after"]
    assert more == pytest.approx(added, rel=0.1)
    budget_row = surfaces.acceptance(floored, params).loc["surface nodes vs budget (%)"]
    assert budget_row["met"], budget_row


def test_grid_inside_matches_a_sphere_exactly():
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=5.0)
    sphere.apply_translation([0.013, -0.021, 0.007])
    origin, h, dims = np.array([-8.0, -8.0, -8.0]), 0.2, np.array([81, 81, 81])
    inside = proximity.grid_inside(sphere, origin, h, dims)
    X, Y, Z = np.meshgrid(*[origin[i] + h * np.arange(dims[i]) for i in range(3)], indexing="ij")
    r = np.linalg.norm(np.stack([X, Y, Z], axis=-1) - [0.013, -0.021, 0.007], axis=-1)
    clear = np.abs(r - 5.0) > 0.02  # the icosphere's facets lie within 0.02 mm of the sphere
    assert np.array_equal(inside[clear], (r < 5.0)[clear])


def test_the_sample_tree_finds_the_exact_nearest_sample_of_a_box_lattice():
    """levelset.tree (midpoint splits, for the pathological lattice samples): capped nearest-sample distances and
    points on a grid around a box's surface lattice (duplicates along its edges) equal a brute-force search's."""
    from flatfoot.geometry import levelset

    box = trimesh.creation.box([20.0, 12.0, 8.0])
    samples, _ = levelset.lattice_samples(box, 1.0)
    assert len(samples) > len(np.unique(samples.round(12), axis=0))  # coincident samples on the shared edges
    P = levelset.grid_points(np.array([-14.0, -10.0, -8.0]), 1.1, (27, 19, 15)).reshape(-1, 3)
    cap = 3.0
    d, i = levelset.nearest(samples, P, cap)
    brute = np.concatenate([np.linalg.norm(P[k:k + 2000, None] - samples[None], axis=2).min(axis=1)
                            for k in range(0, len(P), 2000)])
    within = brute < cap
    assert 0.05 < within.mean() < 0.95
    np.testing.assert_array_equal(i >= 0, within)
    np.testing.assert_allclose(d[within], brute[within], rtol=0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(P[within] - samples[i[within]], axis=1), brute[within], atol=1e-12)
    assert np.all(d[~within] == cap)


def test_a_kept_distance_tree_gives_libigls_signed_distances_bit_for_bit():
    """libigl.DistanceTree (one AABB tree and pseudonormals per surface, kept) against libigl's signed_distance, which
    builds both per call: the same distances, sides and closest points, also for points on the surface's faces,
    edges and vertices (where the side rule picks the face's, the edge's or the vertex's normal); a pickled copy of a
    surface builds its own tree."""
    import pickle

    import igl

    from flatfoot.interfaces import libigl

    rng = np.random.default_rng(7)
    box = trimesh.creation.box([20.0, 12.0, 8.0])
    ball = trimesh.creation.icosphere(subdivisions=3, radius=6.0)
    for mesh in (box, ball):
        V, F = np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64)
        tri = mesh.triangles
        w = rng.dirichlet(np.ones(3), 400)
        P = np.vstack([V, tri[:, :2].mean(axis=1), np.einsum("fk,fkd->fd", w, tri[rng.integers(0, len(F), 400)]),
                       V[rng.integers(0, len(V), 2000)] + rng.normal(0, 2.0, (2000, 3))])
        tree = libigl.DistanceTree(V, F)
        for kind in (libigl.PSEUDONORMAL, libigl.UNSIGNED):
            S, _, C = igl.signed_distance(P, V, F, kind)[:3]
            d, c = tree.query(P, kind)
            np.testing.assert_array_equal(d, S)
            np.testing.assert_array_equal(c, C)
        assert (d >= 0).all() and (S := tree.query(P, libigl.PSEUDONORMAL)[0]).min() < 0 < S.max()
        assert proximity.distance_tree(mesh) is proximity.distance_tree(mesh)  # kept with the mesh
        copy = pickle.loads(pickle.dumps(mesh))
        np.testing.assert_array_equal(proximity.signed_gap(P, copy), proximity.signed_gap(P, mesh))


def test_carving_opens_an_exact_gap_without_touching_the_rest():
    a = trimesh.creation.icosphere(subdivisions=4, radius=5.0)
    b = a.copy()
    b.apply_translation([9.0, 0, 0])  # 1 mm overlap
    a2, b2 = gaps.carve_pair(a, b, 1.2)
    gap = proximity.min_gap(a2, b2)
    assert 1.0 <= gap <= 1.5
    assert a2.is_watertight and b2.is_watertight and a2.body_count == 1
    from flatfoot.geometry import intersect
    from flatfoot.surfaces.repair import self_intersecting_faces

    own = intersect.intersecting_faces(a2) + intersect.intersecting_faces(b2)
    assert intersect.intersecting_faces(a2, b2) == own  # nothing of a crosses b
    # what VCG flags within one surface are slivers of the boolean's seam (simplification removes them); they only
    # touch, so the confirmed count is 0
    assert own == 0 and len(self_intersecting_faces(a2)) + len(self_intersecting_faces(b2)) > 0
    for m in (a2, b2):
        assert (m.area_faces[self_intersecting_faces(m)] < 1e-3).all()
    # each sphere lost a cap of height ≈ (1 + 1.2) / 2 = 1.1 mm: V = π h² (3r − h) / 3
    cap = np.pi * 1.1**2 * (3 * 5.0 - 1.1) / 3
    assert a.volume - a2.volume == pytest.approx(cap, rel=0.15)  # grid error ≈ 0.1 mm of cap height
    far = a.vertices[:, 0] < 2.0
    assert np.abs(proximity.signed_gap(a.vertices[far], a2)).max() < 1e-6
    # the carving report measures only the raw vertices the carved surface lost: the same as measuring them all
    full, quick = proximity.signed_gap(a.vertices, a2), gaps._outside_of(a, a2)
    assert (quick != 0).sum() < 0.2 * len(quick) and (full > 0.5).sum() > 10
    np.testing.assert_allclose(quick, full, atol=1e-9)


def test_carving_pairs_in_two_processes_gives_the_one_process_surfaces_exactly():
    """Spheres in a chain (a–b–c overlapping, b–c the closest, so a–b waits for it) and a separate pair d–e: the
    d–e joint is carved beside the chain's; every surface must come out bit for bit as carved one pair at a time."""
    centres = {"a": (0, 0, 0), "b": (9.2, 0, 0), "c": (18.0, 0, 0), "d": (0, 20, 0), "e": (9.0, 20, 0)}
    spheres = {n: trimesh.creation.icosphere(subdivisions=3, radius=5.0).apply_translation(c)
               for n, c in centres.items()}
    one, rep_one = gaps.carve_gaps(spheres, 1.0, workers=1)
    two, rep_two = gaps.carve_gaps(spheres, 1.0, workers=2)
    for n in spheres:
        assert np.array_equal(one[n].vertices, two[n].vertices) and np.array_equal(one[n].faces, two[n].faces), n
    assert rep_one.min_gap_after_mm == rep_two.min_gap_after_mm >= 1.0 > rep_one.min_gap_before_mm
    assert all(rep_one.moved_vertices[n] > 0 for n in spheres)  # every sphere was carved


def test_a_node_floor_raises_one_surface_on_top_of_the_budget_and_leaves_the_others_their_area_shares():
    from flatfoot.surfaces import simplify

    meshes = {f"ball_{k}": trimesh.creation.icosphere(subdivisions=3, radius=r) for k, r in enumerate((4.0, 6.0, 9.0))}
    meshes["skin"] = trimesh.creation.icosphere(subdivisions=3, radius=30.0)
    by_area = simplify.node_budget(meshes, 2000, weights={"skin": 0.2})
    # icospheres of one subdivision: areas in proportion to r², the skin's weighted by 0.2
    area = {"ball_0": 16.0, "ball_1": 36.0, "ball_2": 81.0, "skin": 0.2 * 900.0}
    for n in meshes:
        assert by_area[n] == pytest.approx(2000 * area[n] / sum(area.values()), abs=0.5)
    floored = simplify.node_budget(meshes, 2000, weights={"skin": 0.2}, floors={"ball_0": 400, "ball_2": 10})
    assert floored["ball_0"] == 400 > by_area["ball_0"]
    assert {n: v for n, v in floored.items() if n != "ball_0"} == {n: v for n, v in by_area.items() if n != "ball_0"}
    assert sum(floored.values()) == sum(by_area.values()) + 400 - by_area["ball_0"]


def test_simplifying_in_two_processes_gives_the_one_process_surfaces_exactly():
    """decimate_within's first pass in worker processes: the same surfaces, budgets and Hausdorff distances bit for
    bit, on closed surfaces of different sizes (one of them given back nodes from the donor in a later round)."""
    from flatfoot.surfaces import prepare, simplify

    rng = np.random.default_rng(5)
    meshes = {f"ball_{k}": trimesh.creation.icosphere(subdivisions=4, radius=r).apply_translation((25.0 * k, 0, 0))
              for k, r in enumerate((4.0, 6.0, 9.0))}
    bumpy = trimesh.creation.icosphere(subdivisions=4, radius=7.0)
    bumpy.vertices *= 1 + 0.15 * rng.random((len(bumpy.vertices), 1))
    meshes["bumpy"] = trimesh.Trimesh(bumpy.vertices + (0, 30.0, 0), bumpy.faces)
    meshes["skin"] = trimesh.creation.icosphere(subdivisions=5, radius=60.0)
    budget = simplify.node_budget(meshes, 900, weights={"skin": 0.2})
    runs = [simplify.decimate_within(meshes, budget, 0.6, donor="skin", fix=prepare._untangled, workers=w,
                                     min_parallel_faces=0) for w in (1, 2)]
    (one, b1, d1), (two, b2, d2) = runs
    assert b1 == b2 and d1 == d2
    assert b1 != budget  # a later round changed some budget, so the test covers the rounds after the first pass
    for n in meshes:
        assert np.array_equal(one[n].vertices, two[n].vertices) and np.array_equal(one[n].faces, two[n].faces), n


def _ball_in_a_cup(gap_mm: float) -> dict[str, trimesh.Trimesh]:
    """A ball of radius 10 mm in the spherical cavity of a 30 mm cube, ``gap_mm`` between them: the cavity is concave,
    so its simplified chords move toward the ball."""
    ball = trimesh.creation.icosphere(4, radius=10.0)
    cavity = trimesh.creation.icosphere(4, radius=10.0 + gap_mm)
    cup = manifold.from_manifold(manifold.to_manifold(trimesh.creation.box([30, 30, 30]))
                                 - manifold.to_manifold(cavity))
    return {"ball": ball, "cup": cup}


def test_surfaces_whose_simplified_faces_cross_are_redone_with_more_nodes_until_they_do_not():
    """Each surface is simplified on its own: a concave cavity's chords cut toward what it holds, and cross it where
    the gap is below their sagitta (the posed morph's cuboid and lateral cuneiform, issue 39). decimate_within redoes
    both with more nodes until no face crosses; surfaces that do not cross keep their budgets exactly."""
    meshes, budget = _ball_in_a_cup(0.3), {"ball": 60, "cup": 68}
    alone = {n: simplify._simplified(n, meshes[n], budget[n], None)[0] for n in meshes}
    assert intersect.crossing_faces(alone["cup"], [alone["ball"]]) > 0
    assert simplify.crossing_neighbours(alone) == {"ball", "cup"}
    out, grown, _ = simplify.decimate_within(meshes, budget, 100.0)
    assert intersect.crossing_faces(out["cup"], [out["ball"]]) == 0 and simplify.crossing_neighbours(out) == set()
    assert grown["ball"] > budget["ball"] and grown["cup"] > budget["cup"]
    apart = _ball_in_a_cup(2.0)
    out, kept, _ = simplify.decimate_within(apart, budget, 100.0)
    assert kept == budget and simplify.crossing_neighbours(out) == set()


def test_hausdorff_distance_finds_a_hole_inside_a_face_whatever_ran_before():
    """A square of two triangles against the same square with a 4 × 4 mm hole: the farthest point of the square from
    the holed one is the hole's centre, 2 mm away, off every edge of the square, so only face samples find it.
    MeshLab's own face sampling gave 1.71-1.89 mm in four calls, one after another; ours gives one value however
    MeshLab's generator has moved on, and each seed comes within 0.5 mm of 2 mm (about 107 samples fall in the hole)."""
    from flatfoot.interfaces import pymeshlab as vcg
    from flatfoot.surfaces import simplify

    square = trimesh.Trimesh([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0]], [[0, 1, 3], [1, 2, 3]], process=False)
    x, y = np.meshgrid(np.arange(11.0), np.arange(11.0), indexing="ij")
    node = np.arange(121).reshape(11, 11)
    cells = [(i, j) for i in range(10) for j in range(10) if not (2 <= i < 6 and 2 <= j < 6)]
    faces = [f for i, j in cells for f in ([node[i, j], node[i + 1, j], node[i + 1, j + 1]],
                                           [node[i, j], node[i + 1, j + 1], node[i, j + 1]])]
    holed = trimesh.Trimesh(np.c_[x.ravel(), y.ravel(), np.zeros(121)], faces, process=False)
    first = simplify.hausdorff_mm(square, holed)
    for _ in range(3):
        vcg.meshset(holed).generate_sampling_montecarlo(samplenum=500)  # moves MeshLab's generator on
        assert simplify.hausdorff_mm(square, holed) == first
    assert all(1.5 < simplify.hausdorff_mm(square, holed, seed=s) <= 2.0 for s in range(4))
    assert simplify.hausdorff_mm(holed, square) == simplify.hausdorff_mm(square, holed)  # symmetric


def test_cap_tiling_check_sees_an_overlap(phantom):
    from flatfoot.patient import frame
    from flatfoot.surfaces import shank

    axes = frame.foot_axes(phantom.bones)
    height = shank.default_cut_height_mm(axes, phantom.bones, phantom.skin)
    cut = shank.cut_shank(phantom.bones["tibia"], phantom.bones["fibula"], phantom.skin, axes, height)
    assert shank.cap_overlap_mm2(cut) < 1e-6
    level = cut.plane_point @ cut.plane_normal
    on = np.flatnonzero(np.abs(cut.skin.vertices @ cut.plane_normal - level)[cut.skin.faces].max(axis=1) < 1e-6)
    doubled = trimesh.Trimesh(cut.skin.vertices, np.vstack([cut.skin.faces, cut.skin.faces[on[:1]]]), process=False)
    cut.skin = doubled
    assert shank.cap_overlap_mm2(cut) == pytest.approx(doubled.area_faces[on[0]], rel=1e-6)


@pytest.mark.parametrize("height", [100.0, 104.0, 108.0, 110.0, 112.0, 115.0])
def test_shank_cut_closes_and_tiles_at_any_height(phantom, height):
    """108 and 110 mm used to leave a hole: ear clipping skipped a vertex on a straight run of the outline."""
    from flatfoot.patient import frame
    from flatfoot.surfaces import shank

    axes = frame.foot_axes(phantom.bones)
    cut = shank.cut_shank(phantom.bones["tibia"], phantom.bones["fibula"], phantom.skin, axes, height)
    assert cut.skin.is_watertight and cut.tibia.is_watertight and cut.fibula.is_watertight
    assert abs(shank.cap_overlap_mm2(cut)) < 1e-6


def test_restore_dropped_vertices_splits_the_spanning_triangle():
    from flatfoot.geometry import lofts

    uv = np.array([[0.0, 0], [1, 0], [2, 0], [2, 1], [0, 1]])  # vertex 1 lies on the edge 0–2
    tri = lofts._restore_dropped_vertices(np.array([[0, 2, 3], [0, 3, 4]]), uv)
    assert len(tri) == 3 and set(tri.ravel()) == set(range(5))
    u, v = uv[tri[:, 1]] - uv[tri[:, 0]], uv[tri[:, 2]] - uv[tri[:, 0]]
    area = np.sum(np.abs(u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0])) / 2  # 2-D cross products, by hand
    assert area == pytest.approx(2.0)


def _spheres_a_restored_volume_closes(seed: int = 0, k: int = 17):
    """Two coarse spheres 1.0006 mm apart, turned so that restoring 5 % of their volume moves a face that spans
    toward the contact (its vertices beyond the clear margin): the gap closes to 0.946 mm."""
    rng = np.random.default_rng(seed)
    for _ in range(k + 1):
        a = trimesh.creation.icosphere(subdivisions=1, radius=10.0)
        b = trimesh.creation.icosphere(subdivisions=1, radius=10.0)
        a.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
        b.apply_transform(trimesh.transformations.random_rotation_matrix(rng.random(3)))
    b.apply_translation([20.0, 0, 0])
    b.apply_translation([1.01 - min(gaps.pair_gaps({"a": a, "b": b}, 5.0).values()), 0, 0])
    return {"a": a, "b": b}


def test_a_gap_the_volume_restore_closes_is_opened_again_and_one_it_keeps_is_left_alone():
    """Issue 39: on five morphs of the default foot at the ci profile chapter 1's last step closed a joint gap to
    0.968–0.998 mm; the restore now opens it again where that happens, and only there."""
    m = _spheres_a_restored_volume_closes()
    vols = {n: abs(x.volume) * 1.05 for n, x in m.items()}
    closed = gaps.restore_volumes(m, vols, 1.0 + 0.5)
    assert min(gaps.pair_gaps(closed, 3.0).values()) < 0.95  # the effect
    kept, report = gaps.restore_volumes_keeping_gaps(m, vols, 1.0, 0.5)
    assert report is not None and min(gaps.pair_gaps(kept, 3.0).values()) >= 1.0
    assert all(abs(kept[n].volume / vols[n] - 1) < 5e-3 for n in m)  # the volume stays restored
    apart = {"a": m["a"], "b": m["b"].copy().apply_translation([2.0, 0, 0])}
    same, none = gaps.restore_volumes_keeping_gaps(apart, vols, 1.0, 0.5)
    alone = gaps.restore_volumes(apart, vols, 1.5)
    assert none is None and all(np.array_equal(same[n].vertices, alone[n].vertices) for n in apart)
