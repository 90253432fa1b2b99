"""Volume mesh (issue 5), first pieces: the merged PLC, TetGen with regions, and the quality measures."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from conftest import grid_box as _grid_box

from flatfoot.fe.assembly import degenerate
from flatfoot.geometry.tets import tet_volumes
from flatfoot.interfaces import tetgen
from flatfoot.mesh import containers, heal, node_sets, quality, volume


def _regular_tet() -> tuple[np.ndarray, np.ndarray]:
    x = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    return x, np.array([[0, 1, 2, 3]])


def test_quality_measures_of_the_regular_tet():
    x, t = _regular_tet()
    if tet_volumes(x, t)[0] < 0:
        t = t[:, [0, 2, 1, 3]]
    assert np.isclose(tet_volumes(x, t)[0], 8 / 3)  # a third of the cube [-1, 1]³
    assert np.allclose(quality.dihedral_angles_deg(x, t), np.degrees(np.arccos(1 / 3)))  # 70.53°
    assert np.isclose(quality.radius_edge_ratio(x, t)[0], np.sqrt(6) / 4)  # R / a of the regular tet
    flat = x.copy()
    flat[3] = [0.0, 0.0, -1.0 + 1e-3]  # nearly on the face (0, 1, 2): a sliver with a small dihedral angle
    assert quality.dihedral_angles_deg(flat, t).min() < 1.0


def _subdivided_box(extents, centre, size=2.0):
    b = trimesh.creation.box(extents=extents)
    b.apply_translation(centre)
    v, f = trimesh.remesh.subdivide_to_size(b.vertices, b.faces, size)
    return trimesh.Trimesh(v, f)


def test_a_bone_with_a_ligament_in_soft_tissue_meshes_into_three_conforming_regions():
    """A 'bone' block inside a 'skin' block and a 'ligament' block standing on the bone's top face, sharing the
    bone's faces under it: three regions whose meshed volumes equal the enclosed volumes, sharing their nodes."""
    skin = _subdivided_box([40, 40, 40], [0, 0, 0], 4.0)
    bone = _subdivided_box([16, 16, 16], [0, 0, -4], 2.0)
    top = bone.vertices[:, 2].max()
    # the ligament: the bone faces of its top within |x|, |y| <= 2 and a lid 3 mm above them
    c = bone.triangles_center
    on = (np.abs(c[:, 2] - top) < 1e-9) & (np.abs(c[:, 0]) < 2) & (np.abs(c[:, 1]) < 2)
    patch = trimesh.Trimesh(bone.vertices, bone.faces[on], process=False)
    patch.remove_unreferenced_vertices()
    lid = trimesh.creation.extrude_triangulation(patch.vertices[:, :2], patch.faces, 3.0)
    lid.apply_translation([0, 0, top])
    lid.merge_vertices()
    assert lid.is_watertight
    assert np.isin(np.round(patch.vertices, 9).view("f8,f8,f8"), np.round(lid.vertices, 9).view("f8,f8,f8")).all()
    plc = volume.build_plc(skin, {"bone": bone}, {"lig": ("ligament", lid)})
    assert plc.regions == ["soft_tissue", "bone", "lig"] and plc.materials == ["soft_tissue", "bone", "ligament"]
    assert len(plc.faces) == len(skin.faces) + len(bone.faces) + len(lid.faces) - on.sum()  # shared faces once
    mesh, info = volume.tetrahedralize(plc, containers.MeshParams(radius_edge=1.5, min_dihedral_deg=10.0))
    vols = tet_volumes(mesh.nodes_mm, mesh.tets)
    assert vols.min() > 0
    meshed = np.bincount(mesh.region, weights=vols, minlength=3)
    assert np.allclose(meshed, plc.surface_volume_mm3, rtol=1e-9)
    assert np.isclose(plc.surface_volume_mm3[2], 16.0 * 3.0)  # the ligament: 4 × 4 × 3 mm
    assert (heal.region_components(mesh.tets, mesh.region, 3) == 1).all()
    assert quality.duplicate_nodes(mesh.nodes_mm) == 0
    # the ligament shares exactly the patch's nodes with the bone (``Y``: interfaces keep their input nodes)
    lig_nodes = np.unique(mesh.tets[mesh.region == 2])
    bone_nodes = np.unique(mesh.tets[mesh.region == 1])
    shared = mesh.nodes_mm[np.intersect1d(lig_nodes, bone_nodes)]
    assert len(shared) == len(patch.vertices)
    assert np.allclose(np.sort(shared, axis=0), np.sort(patch.vertices, axis=0))
    assert mesh.material_of_tet()[mesh.region == 2][0] == "ligament"
    assert np.allclose(mesh.nodes_m, mesh.nodes_mm * 1e-3)


def test_a_flat_tet_between_two_diagonals_of_a_quad_is_flipped_away():
    """TetGen's flat tet: a planar quad ABCD meshed with diagonal AC on one side (two tets to apex p) and BD on the
    other (two tets to apex q), glued by the flat tet ABCD. The 2-2 flip leaves four positive tets that meet face to
    face, with each region's volume and every node unchanged; a flat tet no flip removes is refused by name."""
    X = np.array([[0, 0, 0], [2, 0, 0], [2, 2, 0], [0, 2, 0], [0.8, 1.1, 1.5], [1.2, 0.9, -1.3]], float)
    A, B, C, D, P, Q = range(6)
    tets = np.array([[A, B, C, P], [A, C, D, P], [A, B, C, D], [A, B, D, Q], [B, C, D, Q]])
    vol = tet_volumes(X, tets)
    tets[vol < 0] = tets[vol < 0][:, [0, 2, 1, 3]]
    mesh = containers.VolumeMesh(X, tets, np.array([1, 1, 0, 0, 0]), ["soft_tissue", "lig"],
                                 ["soft_tissue", "ligament"])
    before = np.bincount(mesh.region, weights=np.abs(tet_volumes(X, tets)), minlength=2)
    assert degenerate(X, tets).sum() == 1
    assert heal.flip_flat_tets(mesh) == 1
    vol = tet_volumes(mesh.nodes_mm, mesh.tets)
    assert len(mesh.tets) == 4 and vol.min() > 0 and not degenerate(mesh.nodes_mm, mesh.tets).any()
    assert np.allclose(np.bincount(mesh.region, weights=vol, minlength=2), before, rtol=1e-12)
    a, b, shared, boundary = heal.face_neighbours(mesh.tets)
    assert len(a) == 4 and len(boundary) == 8  # the double pyramid: 4 inner faces, 8 outer ones
    lig = mesh.tets[mesh.region == 1]
    assert all({B, D} <= set(t) and P in t for t in lig)  # the lig side now uses the other diagonal, BD
    # one tet on each side of the flat one: no 2-2 flip exists
    lone = containers.VolumeMesh(X, np.array([[A, B, C, P], [A, B, C, D]]), np.array([1, 0]), ["soft_tissue", "lig"],
                             ["soft_tissue", "ligament"])
    lone.tets[tet_volumes(X, lone.tets) < 0] = lone.tets[tet_volumes(X, lone.tets) < 0][:, [0, 2, 1, 3]]
    with pytest.raises(containers.VolumeMeshError, match="1 flat tet.*soft_tissue"):
        heal.flip_flat_tets(lone)


def test_intersecting_surfaces_are_refused_and_diagnosed_in_a_subprocess(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    skin = _subdivided_box([40, 40, 40], [0, 0, 0], 4.0)
    a = _subdivided_box([10, 10, 10], [-3, 0, 0], 2.5)
    b = _subdivided_box([10, 10, 10], [3, 1, 1], 2.5)  # overlaps a
    plc = volume.build_plc(skin, {"a": a, "b": b}, {})
    with pytest.raises(containers.VolumeMeshError, match="TetGen failed on the merged surfaces"):
        volume.tetrahedralize(plc)
    report = volume.diagnose(plc)
    assert report["n_faces"] > 0 and set(report["surfaces"]) == {"a", "b"}  # every skipped face traced to its surface
    assert not list(tmp_path.iterdir())  # TetGen's temporary files stay out of the working folder


def _box_in_a_box_plc():
    """A bone box inside a skin box, away from the origin (centring moves it)."""
    skin = _subdivided_box([40, 40, 40], [120, -40, 35], 4.0)
    bone = _subdivided_box([16, 16, 16], [121, -43, 31], 2.0)
    return volume.build_plc(skin, {"bone": bone}, {})


def _failing_runs(runs: list, n_first: int, error: str, tmp_path):
    """A stand-in for ``tetgen.run`` that records each run's (points, switches) in ``runs``, answers the first
    ``n_first`` with ``error`` and runs TetGen for the others."""
    real = tetgen.run

    def run(script, arrays, *args):
        runs.append((arrays["points"], str(arrays["switches"])))
        if len(runs) <= n_first:
            return None, f"TETGEN-ERROR {error}", tmp_path
        return real(script, arrays, *args)
    return run


def test_an_internal_tetgen_error_is_met_once_more_in_centred_coordinates(tmp_path, monkeypatch):
    """TetGen's refinement can stop on a point it fails to locate (the ci profile's phantom with an 8 mm LCL did) where
    the same PLC moved meshes: such an error is met by one more run centred on the PLC's bounding box, whose mesh comes
    back in the input's coordinates with the input nodes bit for bit. Another failure is not run again."""
    plc, runs = _box_in_a_box_plc(), []

    def failing_first(error):
        return _failing_runs(runs, 1, error, tmp_path)

    monkeypatch.setattr(tetgen, "run", failing_first("Internal TetGen error within `locate_point_walk`."))
    mesh, info = volume.tetrahedralize(plc, containers.MeshParams(radius_edge=1.5, min_dihedral_deg=10.0))
    assert info["tetgen_frame"] == "centred" and len(runs) == 2
    assert np.allclose(runs[1][0].min(axis=0) + runs[1][0].max(axis=0), 0.0)  # the second run saw the PLC centred
    assert np.array_equal(mesh.nodes_mm[:len(plc.points_mm)], plc.points_mm)
    vols = tet_volumes(mesh.nodes_mm, mesh.tets)
    assert vols.min() > 0 and np.allclose(np.bincount(mesh.region, weights=vols), plc.surface_volume_mm3, rtol=1e-9)
    assert mesh.nodes_mm.min(axis=0)[0] > 99  # the Steiner nodes are moved back too
    runs.clear()
    monkeypatch.setattr(tetgen, "run", failing_first("no answer within 900 s"))
    with pytest.raises(containers.VolumeMeshError, match="no answer within 900 s"):
        volume.tetrahedralize(plc)
    assert len(runs) == 1


def _shank_box():
    """A 40 mm 'skin' cube with a 'tibia' block whose top is part of the skin's top face (the shank cut z = 20)."""
    skin = _grid_box([-20, -20, -20], [20, 20, 20], 4.0)
    tibia = _grid_box([-4, -4, 8], [4, 4, 20], 4.0)
    plc = volume.build_plc(skin, {"tibia": tibia}, {})
    mesh, _ = volume.tetrahedralize(plc, containers.MeshParams(radius_edge=1.5, min_dihedral_deg=10.0))
    return skin, tibia, plc, mesh


def test_node_sets_fixed_cap_plantar_nodes_with_tributary_areas_and_loading_nodes():
    skin, tibia, plc, mesh = _shank_box()
    assert len(plc.faces) == len(skin.faces) + len(tibia.faces) - 8  # the tibia's cap is part of the skin's top
    node_sets.node_sets(mesh, plc, cut_point=np.array([0, 0, 20.0]), cut_normal=np.array([0, 0, 1.0]),
                     up=np.array([0, 0, 1.0]), tendon_vertices={"tibia": np.array([0, 5])})
    fixed = mesh.nodes_mm[mesh.node_sets["fixed"]]
    assert len(fixed) == 9 and np.allclose(fixed[:, 2], 20) and np.abs(fixed[:, :2]).max() == 4  # the 3 × 3 cap
    plantar = mesh.nodes_mm[mesh.node_sets["plantar"]]
    assert len(plantar) == 11 * 11 and np.allclose(plantar[:, 2], -20)  # the sole only, not the sides
    area = mesh.plantar_area_mm2
    assert np.isclose(area.sum(), 40 * 40)  # the tributary areas tile the sole
    inner = (np.abs(plantar[:, :2]) < 19).all(axis=1)
    assert np.allclose(area[inner], 16.0)  # a node inside the grid: one 4 × 4 mm square
    assert np.allclose(mesh.nodes_mm[mesh.node_sets["tendon:tibia"]], tibia.vertices[[0, 5]])


def test_regions_are_healed_across_non_input_faces_and_pockets_get_their_own_region():
    _, _, plc, mesh = _shank_box()
    good = mesh.region.copy()
    c = mesh.nodes_mm[mesh.tets].mean(axis=1)
    wrong = [int(np.argmin(np.linalg.norm(c - [0, 0, 14], axis=1))),  # inside the tibia
             int(np.argmin(np.linalg.norm(c - [10, 10, -10], axis=1)))]  # in the soft tissue
    mesh.region[wrong] = 1 - mesh.region[wrong]
    assert heal.heal_regions(mesh, plc) == 2
    assert np.array_equal(mesh.region, good)
    # a hollow bone: its cavity is reached by no seed, so it is soft tissue closed in by bone — a pocket
    skin = _grid_box([-20, -20, -20], [20, 20, 20], 4.0)
    outer, cavity = _grid_box([-12, -12, -12], [12, 12, 12], 4.0), _grid_box([-4, -4, -4], [4, 4, 4], 4.0)
    cavity.invert()
    shell = trimesh.util.concatenate([outer, cavity])
    assert np.isclose(shell.volume, 24 ** 3 - 8 ** 3)
    plc = volume.build_plc(skin, {"shell": shell}, {})
    mesh, _ = volume.tetrahedralize(plc, containers.MeshParams(radius_edge=1.5, min_dihedral_deg=10.0))
    assert heal.region_components(mesh.tets, mesh.region, 2).tolist() == [2, 1]  # soft tissue in two pieces
    assert heal.split_pockets(mesh) == 1
    assert mesh.regions[2] == "soft_tissue_pocket_1" and mesh.materials[2] == "soft_tissue"
    vols = np.bincount(mesh.region, weights=tet_volumes(mesh.nodes_mm, mesh.tets))
    assert np.allclose(vols, [40 ** 3 - 24 ** 3, 24 ** 3 - 8 ** 3, 8 ** 3])
    assert (heal.region_components(mesh.tets, mesh.region, 3) == 1).all()


def test_an_input_face_split_by_a_steiner_point_still_borders_its_regions():
    """TetGen may split an input triangle with a Steiner point on it (seen on the phantom's fibula): the three
    sub-faces are not input faces, but they lie on the input surface, so healing must not join the two sides.
    Two tetrahedra on either side of the triangle (0, 1, 2), each split into three around its centroid (node 5)."""
    from types import SimpleNamespace

    pts = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [3, 3, 8], [3, 3, -8]], float)
    nodes = np.vstack([pts, pts[:3].mean(axis=0)])
    ring = [(0, 1), (1, 2), (2, 0)]
    tets = np.array([[i, j, 5, apex] for apex in (3, 4) for i, j in ring])
    flip = tet_volumes(nodes, tets) < 0  # positively oriented, as TetGen's tets are made
    tets[flip] = tets[flip][:, [0, 2, 1, 3]]
    faces = np.array([[0, 1, 2]] + [[i, j, apex] for apex in (3, 4) for i, j in ring])
    plc = SimpleNamespace(points_mm=pts, faces=faces)
    region = np.array([1, 1, 1, 0, 0, 0])
    mesh = containers.VolumeMesh(nodes, tets, region.copy(), ["soft_tissue", "bone_above"], ["soft_tissue", "bone"])
    assert heal.heal_regions(mesh, plc) == 0 and np.array_equal(mesh.region, region)
    # moved 0.1 mm off the triangle, node 5 is an inner node, and the sub-faces join the two sides
    mesh.nodes_mm[5, 2] = 0.1
    assert heal.heal_regions(mesh, plc) == 3


def test_the_mesh_files_read_back_with_regions_materials_and_node_sets(tmp_path):
    import meshio
    import pyvista as pv

    from flatfoot.fe.materials import load_materials
    from flatfoot.mesh import volume_io

    _, _, plc, mesh = _shank_box()
    node_sets.node_sets(mesh, plc, np.array([0, 0, 20.0]), np.array([0, 0, 1.0]), np.array([0, 0, 1.0]),
                     {"tibia": np.array([0, 5])})
    paths = volume_io.save(mesh, tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["volume_mesh.h5", "volume_mesh.npz", "volume_mesh.vtu",
                                                          "volume_mesh.xdmf", "volume_mesh_legend.json"]
    back = volume_io.load(tmp_path)
    assert np.array_equal(back.tets, mesh.tets) and np.array_equal(back.nodes_mm, mesh.nodes_mm)
    assert back.regions == mesh.regions and back.materials == mesh.materials
    assert {k: v.tolist() for k, v in back.node_sets.items()} == {k: v.tolist() for k, v in mesh.node_sets.items()}
    assert np.array_equal(back.plantar_area_mm2, mesh.plantar_area_mm2)
    inner = tmp_path / "level"  # a mesh for the next chapters only: no ParaView copies, the same mesh read back
    volume_io.save(mesh, inner, paraview=False)
    assert sorted(p.name for p in inner.iterdir()) == ["volume_mesh.npz", "volume_mesh_legend.json"]
    again = volume_io.load(inner)
    assert np.array_equal(again.tets, mesh.tets) and np.array_equal(again.region, mesh.region)
    assert {k: v.tolist() for k, v in again.node_sets.items()} == {k: v.tolist() for k, v in mesh.node_sets.items()}
    names = list(load_materials())
    expect_material = np.array([names.index(m) + 1 for m in mesh.material_of_tet()])
    for suffix in ("vtu", "xdmf"):
        m = meshio.read(paths[suffix])
        assert np.array_equal(m.cells_dict["tetra"], mesh.tets)
        assert np.array_equal(m.cell_data["region"][0].ravel(), mesh.region + 1)
        assert np.array_equal(m.cell_data["material"][0].ravel(), expect_material)
        assert m.point_data["fixed"].sum() == 9
    field = volume_io.save_fields(mesh, tmp_path / "state.vtu", {"displacement_mm": mesh.nodes_mm * 0.01},
                                  {"von_mises_kPa": np.arange(len(mesh.tets), dtype=float)})
    m = meshio.read(field)
    assert np.allclose(m.point_data["displacement_mm"], mesh.nodes_mm * 0.01)
    assert np.array_equal(m.cell_data["von_mises_kPa"][0], np.arange(len(mesh.tets)))
    assert np.array_equal(m.cell_data["region"][0].ravel(), mesh.region + 1)
    grid = pv.read(paths["vtu"])
    assert grid.n_cells == len(mesh.tets) and set(np.unique(grid.cell_data["material"])) == {
        names.index("soft_tissue") + 1, names.index("bone") + 1}
    assert np.isclose(grid.volume, 40 ** 3)


def test_levels_refined_side_by_side_equal_those_refined_one_at_a_time():
    skin = _grid_box([-20, -20, -20], [20, 20, 20], 4.0)
    tibia = _grid_box([-8, -8, -4], [8, 8, 20], 4.0)
    plc = volume.build_plc(skin, {"tibia": tibia}, {})
    levels = [containers.MeshParams(radius_edge=1.6, min_dihedral_deg=10.0, soft_tissue_max_volume_mm3=a,
                                bone_max_volume_mm3=a) for a in (40.0, 8.0)]
    args = ({}, np.array([0, 0, 20.0]), np.array([0, 0, 1.0]), np.array([0, 0, 1.0]))
    both = volume.refine_levels(plc, levels, *args, workers=2)
    alone = volume.refine_levels(plc, levels, *args, workers=1)
    assert len(both[1][0].tets) > 2 * len(both[0][0].tets)  # two different sizes
    for (m2, _), (m1, _) in zip(both, alone):
        assert np.array_equal(m2.nodes_mm, m1.nodes_mm) and np.array_equal(m2.tets, m1.tets)
        assert np.array_equal(m2.region, m1.region) and np.array_equal(m2.node_sets["fixed"], m1.node_sets["fixed"])


def test_an_internal_error_in_both_frames_is_met_with_a_tighter_coplanar_tolerance(tmp_path, monkeypatch):
    """An internal TetGen error left after the centred run (the ci profile's short morph stopped in ``repair_tet`` in
    both frames, issue 39) is met by one run more in the asked frame with the coplanar tolerance a hundredth of the
    profile's; its switches are the ones reported. When that fails too, the error says all three were tried."""
    plc, runs = _box_in_a_box_plc(), []

    def failing(n_first):
        return _failing_runs(runs, n_first, "Internal TetGen error within `repair_tet`.", tmp_path)

    mp = containers.MeshParams(radius_edge=1.5, min_dihedral_deg=10.0, coplanar_tolerance=1e-10)
    monkeypatch.setattr(tetgen, "run", failing(2))
    mesh, info = volume.tetrahedralize(plc, mp)
    assert len(runs) == 3 and [sw.endswith("T1e-10") for _, sw in runs] == [True, True, False]
    assert runs[2][1].endswith("T1e-12") and info["switches"] == runs[2][1] and info["tetgen_frame"] == "input"
    assert np.array_equal(runs[2][0], plc.points_mm)  # the asked frame: the input's coordinates
    assert np.array_equal(mesh.nodes_mm[:len(plc.points_mm)], plc.points_mm)
    vols = tet_volumes(mesh.nodes_mm, mesh.tets)
    assert vols.min() > 0 and np.allclose(np.bincount(mesh.region, weights=vols), plc.surface_volume_mm3, rtol=1e-9)
    runs.clear()
    monkeypatch.setattr(tetgen, "run", failing(3))
    with pytest.raises(containers.VolumeMeshError, match="repair_tet.*centred, and with the coplanar tolerance"):
        volume.tetrahedralize(plc, mp)
    assert len(runs) == 3


def test_a_flat_tet_no_flip_removes_is_met_once_more_in_centred_coordinates(monkeypatch):
    """A flat tet that no 2-2 flip removes is TetGen's rounding, like its internal errors (the default foot's 4 mm³
    convergence level at q 3.2 left one, and meshed without it in centred coordinates): ``refine`` meshes the PLC
    once more, centred on its bounding box, and returns that mesh in the input's coordinates, the same mesh a centred
    run gives at once. A flat tet left in both frames is raised after those two runs."""
    skin = _grid_box([100, -20, -20], [140, 20, 20], 4.0)  # away from the origin: centring moves it
    tibia = _grid_box([112, -8, -4], [128, 8, 20], 4.0)
    plc = volume.build_plc(skin, {"tibia": tibia}, {})
    runs, real_run, real_flip = [], tetgen.run, heal.flip_flat_tets

    def run(script, arrays, *args):
        runs.append(arrays["points"])
        return real_run(script, arrays, *args)

    def left_in_first_run(mesh, neighbours=None):
        if len(runs) == 1:
            raise containers.VolumeMeshError("TetGen left 1 flat tet(s) that no 2-2 flip removes, in: soft_tissue")
        return real_flip(mesh, neighbours)

    monkeypatch.setattr(tetgen, "run", run)
    monkeypatch.setattr(volume, "flip_flat_tets", left_in_first_run)
    args = ({}, np.array([120, 0, 20.0]), np.array([0, 0, 1.0]), np.array([0, 0, 1.0]))
    mp = containers.MeshParams(radius_edge=1.6, min_dihedral_deg=10.0)
    mesh, info = volume.refine(plc, *args, mp)
    assert info["tetgen_frame"] == "centred" and len(runs) == 2
    assert np.allclose(runs[0].min(axis=0) + runs[0].max(axis=0), [240, 0, 0])  # the first run: input coordinates
    assert np.allclose(runs[1].min(axis=0) + runs[1].max(axis=0), 0.0)  # the second: centred
    assert np.array_equal(mesh.nodes_mm[:len(plc.points_mm)], plc.points_mm) and mesh.nodes_mm.min(axis=0)[0] > 99
    assert len(mesh.node_sets["fixed"]) > 0
    direct, direct_info = volume.tetrahedralize(plc, mp, frame="centred")
    assert direct_info["tetgen_frame"] == "centred"
    assert np.array_equal(direct.nodes_mm, mesh.nodes_mm) and np.array_equal(direct.tets, mesh.tets)
    runs.clear()

    def always_left(mesh, neighbours=None):
        raise containers.VolumeMeshError("TetGen left 1 flat tet(s) that no 2-2 flip removes, in: soft_tissue")

    monkeypatch.setattr(volume, "flip_flat_tets", always_left)
    with pytest.raises(containers.VolumeMeshError, match="1 flat tet.*soft_tissue.*again centred"):
        volume.refine(plc, *args, mp)
    assert len(runs) == 2
    with pytest.raises(ValueError, match="frame"):
        volume.tetrahedralize(plc, mp, frame="shifted")
