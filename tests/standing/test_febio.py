"""The FEBio 4.0 file of the standing case: it reads back into the same model, its checks catch what FEBio would
refuse, a model it cannot hold is refused by name, and FElupe solving the file's case agrees with our solve."""

from __future__ import annotations

import re

import numpy as np
import pytest
from test_standing import block_foot  # noqa: F401 - the shared fixture

from flatfoot import standing
from flatfoot.fe import integrate
from flatfoot.fe.hyperelastic import load_laws
from flatfoot.standing import febio, febio_read, peer


def _tilted_up() -> np.ndarray:
    """A ground normal off every axis (the default foot's is 4° off z): the file's joint axis must carry it."""
    v = np.array([0.05, -0.03, 1.0])
    return v / np.linalg.norm(v)


@pytest.mark.parametrize("penalty", ["paper", "area"])
def test_the_file_reads_back_into_the_same_stiffness_and_standing(block_foot, tmp_path, penalty):  # noqa: F811
    mesh, tendons = block_foot
    params = standing.StandingParams(penalty=penalty)
    sm = standing.build(mesh, tendons, 40.0, _tilted_up(), params, static=True)
    path = febio.write(tmp_path / "block.feb", sm, mesh, params, "test")
    rt = febio_read.roundtrip(sm, path)
    assert rt["febio_roundtrip_K_rel_diff"] <= 1e-12  # the bound; the same assembly gives ~1e-16
    assert rt["febio_roundtrip_u_rel_diff"] < 1e-9 and rt["febio_roundtrip_contact_force_rel_diff"] < 1e-9
    feb, rb = rt["file"], rt["rebuilt"]
    assert set(feb.parts) == set(mesh.regions) | {"ground", "floor"}
    np.testing.assert_array_equal(rb.model.nodes, sm.model.nodes)  # 17 digits: the coordinates bit for bit
    np.testing.assert_array_equal(rb.model.f_ext, sm.model.f_ext)
    np.testing.assert_array_equal(rb.plantar, sm.plantar)
    np.testing.assert_allclose(rb.model.ground.normal, sm.model.ground.normal, rtol=0, atol=1e-15)
    assert rb.model.ground.force_N == sm.model.ground.force_N == 40.0
    # the pressure penalty FEBio runs: eq. 4's k spread with the same total over the candidates' areas
    eps = feb.contacts[0]["penalty"] * 1e9  # N/mm³ → Pa/m
    k, area = sm.model.contact.k_N_per_m, sm.plantar_area_mm2 * 1e-6
    assert eps * area.sum() == pytest.approx(k.sum(), rel=1e-12)
    if penalty == "area":
        assert np.allclose(k / area, eps, rtol=1e-12)  # the area form is FEBio's own


def test_the_checks_name_each_rule_a_broken_file_breaks(block_foot, tmp_path):  # noqa: F811
    mesh, tendons = block_foot
    params = standing.StandingParams()
    sm = standing.build(mesh, tendons, 40.0, np.array([0, 0, 1.0]), params, static=True)
    good = febio.text(sm, mesh, params)
    n = len(mesh.nodes_mm)
    breaks = {
        "version": (good.replace('version="4.0"', 'version="3.0"', 1), 'febio_spec version="4.0"'),
        "material parameter": (re.sub(r"<v>[^<]*</v>", "", good, count=1), "has no <v>"),
        "element node": (good.replace('<elem id="1">', f'<elem id="1">{n + 99},', 1), "nodes of 1…"),
        "element id": (good.replace('<elem id="2">', '<elem id="7">', 1), "element id 7 where 2 comes next"),
        "node set": (good.replace('node_set="fixed"', 'node_set="shank"', 1), "no node set 'shank'"),
        "inverted tet": (re.sub(r'<elem id="3">(\d+),(\d+),', r'<elem id="3">\2,\1,', good, count=1),
                         "1 tet4 elements with a volume ≤ 0 (first: element 3)"),
        "load curve": (good.replace('lc="1"', 'lc="2"', 1), "load curve 2"),
        "domain": (good.replace('<SolidDomain name="ground" mat="ground"/>', ""), "part 'ground' has no"),
        "section": (good.replace("<Loads>", "<Loadz>").replace("</Loads>", "</Loadz>"), "<Loadz>: not a section"),
        "order": (good.replace("  <Module type=\"solid\"/>\n", "").replace("</Control>", "</Control>\n  <Module "
                                                                          "type=\"solid\"/>"), "order"),
        "joint body": (good.replace("<body_b>", "<body_b>9", 1), "<body_b> is not a rigid body"),
        "surface pair": (good.replace("<secondary>ground_top", "<secondary>floor_top"), "no surface 'floor_top'"),
    }
    for what, (text, expected) in breaks.items():
        path = tmp_path / f"{what.replace(' ', '_')}.feb"
        path.write_text(text)
        with pytest.raises(febio_read.FebioFileError, match=re.escape(expected)):
            febio_read.read(path)
    path = tmp_path / "good.feb"
    path.write_text(good)
    assert febio_read.read(path).meta["body_weight_N"] == 40.0


def test_a_model_febio_cannot_hold_is_refused_by_name_and_leaves_no_file(block_foot, tmp_path):  # noqa: F811
    mesh, tendons = block_foot
    for params, expected in ((standing.StandingParams(soft_tissue_element="nodal_pressure_tet4"), "nodal_pressure"),
                             (standing.StandingParams(ground_rotates=True), "ground_rotates"),
                             (standing.StandingParams(soft_tissue_law="paper_neo_hooke"), "quadratic"),
                             (standing.StandingParams(articulated=True), "articulated")):
        sm = standing.build(mesh, tendons, 40.0, np.array([0, 0, 1.0]), params, static=True)
        path = tmp_path / "refused.feb"
        with pytest.raises(febio.FebioExportError, match=expected) as err:
            febio.write(path, sm, mesh, params)
        assert str(path) in str(err.value) and not path.exists()


def test_an_ogden_soft_tissue_is_written_by_febios_own_parameters(block_foot, tmp_path):  # noqa: F811
    mesh, tendons = block_foot
    params = standing.StandingParams(soft_tissue_law="petre2013_ogden")
    sm = standing.build(mesh, tendons, 40.0, np.array([0, 0, 1.0]), params, static=True)
    feb = febio_read.read(febio.write(tmp_path / "ogden.feb", sm, mesh, params))
    law = load_laws()["petre2013_ogden"]
    (ogden,) = [m for m in feb.materials.values() if m["type"] == "Ogden"]
    # FEBio: W = c1/m1² (Σ λ̃^m1 − 3) + k/2 (ln J)²; ours: 2μ/α² (Σ λ̄^α − 3) + κ/2 (ln J)²  (MPa in the file)
    assert ogden["c1"] == pytest.approx(2 * law.mu_Pa * 1e-6, rel=1e-15) and ogden["m1"] == law.alpha
    assert ogden["k"] == pytest.approx(law.bulk_Pa * 1e-6, rel=1e-15)
    with pytest.raises(febio_read.FebioFileError, match="Ogden"):
        febio_read.to_model(feb)  # the linear rebuild takes isotropic elastic parts only


def test_felupe_solving_the_files_case_agrees_with_our_static_standing(block_foot, tmp_path):  # noqa: F811
    mesh, tendons = block_foot
    params = standing.StandingParams()
    sm = standing.build(mesh, tendons, 40.0, _tilted_up(), params, static=True)
    rt = febio_read.roundtrip(sm, febio.write(tmp_path / "block.feb", sm, mesh, params))
    lines = []
    run = peer.solve(rt["rebuilt"], log=lines.append)
    got = peer.compare(rt["static_ours"], run, sm.plantar_area_mm2)
    assert got["peer_displacement_max_rel_diff"] < 1e-8 and got["peer_contact_force_rel_diff"] < 1e-8
    assert got["peer_peak_pressure_rel_diff"] < 1e-8 and got["peer_contact_area_rel_diff"] == 0.0
    assert abs(run["contact_force_N"].sum() - 40.0) < 1e-6 * 40.0 and len(lines) == run["solves"]
    # the plane's advance FElupe found is where our ground went
    rest = integrate.initial_state(sm.model)
    assert run["advance_m"] == pytest.approx(rt["static_ours"].ground_z - rest.ground_z, rel=1e-7)
    area = standing.StandingParams(penalty="area")
    sm_a = standing.build(mesh, tendons, 40.0, _tilted_up(), area, static=True)
    rb_a = febio_read.to_model(febio_read.read(febio.write(tmp_path / "area.feb", sm_a, mesh, area)))
    with pytest.raises(ValueError, match="one penalty"):
        peer.solve(rb_a)


def _signed_volumes(nodes: np.ndarray, tets: np.ndarray) -> np.ndarray:
    a, b, c, d = (nodes[tets[:, k]] for k in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def test_a_left_foots_file_is_the_mirror_image_and_reads_back_into_the_model_built(block_foot, tmp_path):  # noqa: F811
    """Issue 38: a left foot is built as its mirror image (a right foot); its FEBio file is mirrored back to the
    patient's frame — every node, load and axis x → −x, every element still positive, the sole's facets still
    facing the ground — and reads back into the model the pipeline built, to the last bit."""
    mesh, tendons = block_foot
    params = standing.StandingParams()
    sm = standing.build(mesh, tendons, 40.0, _tilted_up(), params, static=True)
    right = febio_read.read(febio.write(tmp_path / "right.feb", sm, mesh, params, "test"))
    path = febio.write(tmp_path / "left.feb", sm, mesh, params, "test", mirrored=True)
    left = febio_read.read(path)
    assert left.meta["mirrored_x"] is True and right.meta["mirrored_x"] is False
    np.testing.assert_array_equal(left.nodes_mm, right.nodes_mm * [-1.0, 1.0, 1.0])
    for name, (kind, conn) in left.parts.items():
        if kind == "tet4":
            assert (_signed_volumes(left.nodes_mm, conn) > 0).all(), name
    hexes = left.parts["ground"][1]  # the slab: a positive hex has its bottom face's normal pointing into it
    x = left.nodes_mm[hexes[0]]
    assert np.cross(x[1] - x[0], x[3] - x[0]) @ (x[4] - x[0]) > 0
    sole = left.surfaces["sole"]
    n = np.cross(*(left.nodes_mm[sole[:, k]] - left.nodes_mm[sole[:, 0]] for k in (1, 2)))
    axis = left.joints[0]["axis"]  # the ground's normal, mirrored: the sole faces against it
    np.testing.assert_array_equal(axis, right.joints[0]["axis"] * [-1.0, 1.0, 1.0])
    assert (n @ axis < 0).mean() > 0.9
    for (_, _, f_left), (_, _, f_right) in zip(left.nodal_loads, right.nodal_loads):
        np.testing.assert_array_equal(f_left, f_right * [-1.0, 1.0, 1.0])
    rt = febio_read.roundtrip(sm, path)
    assert rt["febio_roundtrip_K_rel_diff"] <= 1e-12 and rt["febio_roundtrip_u_rel_diff"] < 1e-9
    np.testing.assert_array_equal(rt["rebuilt"].model.nodes, sm.model.nodes)
    np.testing.assert_array_equal(rt["rebuilt"].model.f_ext, sm.model.f_ext)


def test_a_left_foots_paraview_files_are_mirrored_back_with_positive_tets(block_foot, tmp_path):  # noqa: F811
    import meshio

    from flatfoot.mesh import volume_io

    mesh, _ = block_foot
    files = volume_io.save(mesh, tmp_path / "left", paraview=True, mirrored=True)
    u = np.tile([1.0, 2.0, 3.0], (len(mesh.nodes_mm), 1))
    vtu = volume_io.save_fields(mesh, tmp_path / "u.vtu", {"u_mm": u}, mirrored=True)
    for path in (files["vtu"], vtu):
        m = meshio.read(path)
        np.testing.assert_array_equal(m.points, mesh.nodes_mm * [-1.0, 1.0, 1.0])
        assert (_signed_volumes(m.points, m.cells_dict["tetra"]) > 0).all()
    np.testing.assert_array_equal(meshio.read(vtu).point_data["u_mm"][0], [-1.0, 2.0, 3.0])
    assert (volume_io.load(tmp_path / "left").nodes_mm == mesh.nodes_mm).all()  # the next chapters' copy: as built
