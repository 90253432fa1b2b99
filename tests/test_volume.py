"""Volume mesh (issue 5), first pieces: the merged PLC, TetGen with regions, and the quality measures."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from flatfoot import volume


def _regular_tet() -> tuple[np.ndarray, np.ndarray]:
    x = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    return x, np.array([[0, 1, 2, 3]])


def test_quality_measures_of_the_regular_tet():
    x, t = _regular_tet()
    if volume.tet_volumes(x, t)[0] < 0:
        t = t[:, [0, 2, 1, 3]]
    assert np.isclose(volume.tet_volumes(x, t)[0], 8 / 3)  # a third of the cube [-1, 1]³
    assert np.allclose(volume.dihedral_angles_deg(x, t), np.degrees(np.arccos(1 / 3)))  # 70.53°
    assert np.isclose(volume.radius_edge_ratio(x, t)[0], np.sqrt(6) / 4)  # R / a of the regular tet
    flat = x.copy()
    flat[3] = [0.0, 0.0, -1.0 + 1e-3]  # nearly on the face (0, 1, 2): a sliver with a small dihedral angle
    assert volume.dihedral_angles_deg(flat, t).min() < 1.0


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
    assert plc.regions == ["skin", "bone", "lig"] and plc.materials == ["soft_tissue", "bone", "ligament"]
    assert len(plc.faces) == len(skin.faces) + len(bone.faces) + len(lid.faces) - on.sum()  # shared faces once
    mesh, info = volume.tetrahedralize(plc, volume.MeshParams(radius_edge=1.5, min_dihedral_deg=10.0))
    vols = volume.tet_volumes(mesh.nodes_mm, mesh.tets)
    assert vols.min() > 0
    meshed = np.bincount(mesh.region, weights=vols, minlength=3)
    assert np.allclose(meshed, plc.surface_volume_mm3, rtol=1e-9)
    assert np.isclose(plc.surface_volume_mm3[2], 16.0 * 3.0)  # the ligament: 4 × 4 × 3 mm
    assert (volume.region_components(mesh.tets, mesh.region, 3) == 1).all()
    assert volume.duplicate_nodes(mesh.nodes_mm) == 0
    # the ligament shares exactly the patch's nodes with the bone (``Y``: interfaces keep their input nodes)
    lig_nodes = np.unique(mesh.tets[mesh.region == 2])
    bone_nodes = np.unique(mesh.tets[mesh.region == 1])
    shared = mesh.nodes_mm[np.intersect1d(lig_nodes, bone_nodes)]
    assert len(shared) == len(patch.vertices)
    assert np.allclose(np.sort(shared, axis=0), np.sort(patch.vertices, axis=0))
    assert mesh.material_of_tet()[mesh.region == 2][0] == "ligament"
    assert np.allclose(mesh.nodes_m, mesh.nodes_mm * 1e-3)


def test_intersecting_surfaces_are_refused_and_diagnosed_in_a_subprocess(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    skin = _subdivided_box([40, 40, 40], [0, 0, 0], 4.0)
    a = _subdivided_box([10, 10, 10], [-3, 0, 0], 2.5)
    b = _subdivided_box([10, 10, 10], [3, 1, 1], 2.5)  # overlaps a
    plc = volume.build_plc(skin, {"a": a, "b": b}, {})
    with pytest.raises(volume.VolumeMeshError, match="TetGen failed on the merged surfaces"):
        volume.tetrahedralize(plc)
    report = volume.diagnose(plc)
    assert report["n_faces"] > 0 and {"a", "b"} <= set(report["surfaces"]) <= {"a", "b", "(not an input face)"}
    assert not list(tmp_path.iterdir())  # TetGen's temporary files stay out of the working folder
