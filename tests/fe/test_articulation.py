"""Deformable contact (issue 34): the closest point, the energy's derivatives, the contact patch test, Hertz between
two deformable bodies, and the joints opened in a mesh."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import grid_box
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from flatfoot.fe import articulation as art
from flatfoot.fe import articulation_checks as checks
from flatfoot.fe import assembly, newton
from flatfoot.fe.reference_meshes import box_mesh
from flatfoot.mesh import containers, joints, volume
from flatfoot.mesh.containers import VolumeMeshError


def test_the_closest_point_on_a_triangle_is_never_beaten_by_a_dense_sample_of_it():
    rng = np.random.default_rng(0)
    a, b, c = (rng.normal(size=(300, 3)) for _ in range(3))
    p = 2 * rng.normal(size=(300, 3))
    w = art.closest_on_triangles(p, a, b, c)
    assert (w >= -1e-12).all() and np.allclose(w.sum(axis=1), 1.0)
    d = np.linalg.norm(w[:, :1] * a + w[:, 1:2] * b + w[:, 2:] * c - p, axis=1)
    s, t = np.meshgrid(np.linspace(0, 1, 121), np.linspace(0, 1, 121))
    keep = s + t <= 1
    samples = a[:, None] + s[keep][None, :, None] * (b - a)[:, None] + t[keep][None, :, None] * (c - a)[:, None]
    sampled = np.linalg.norm(samples - p[:, None], axis=2).min(axis=1)
    assert (d <= sampled + 1e-12).all() and (sampled - d).max() < 1e-2  # the sample only approaches it


def _pressed_blocks(shift: float = 0.0):
    """Two unit-ish blocks, the upper one (finer) pushed 1 µm into the lower one and shifted sideways."""
    lo, up = box_mesh((0.01, 0.01, 0.004), (3, 3, 2)), box_mesh((0.008, 0.008, 0.004), (4, 4, 2))
    nodes = np.vstack([lo.nodes - [0, 0, 0.004], up.nodes + [0.001 + shift, 0.001, -1e-6]])
    tets = np.vstack([lo.tets, up.tets + len(lo.nodes)])
    K = assembly.stiffness(nodes, tets, np.full(len(tets), 1e6), np.full(len(tets), 5e5))
    top = np.flatnonzero(np.isclose(nodes[:, 2], 0.0) & (np.arange(len(nodes)) < len(lo.nodes)))
    master = checks._outward(nodes, checks.faces_on(lo, np.isin(np.arange(len(lo.nodes)), top)),
                             np.array([0, 0, 1.0]))
    bottom = np.isclose(up.nodes[:, 2], 0.0)
    itf = art.Interface("pressed", checks.faces_on(up, bottom) + len(lo.nodes), master, 1e11)
    return art.ContactBody(art.LinearBody(nodes, K), [itf])


def test_the_contact_force_is_the_energys_gradient_and_the_tangent_its_derivative():
    body = _pressed_blocks(shift=3.3e-4)  # points off the master's edges: the gap is smooth there
    rng = np.random.default_rng(1)
    u = 1e-8 * rng.normal(size=body.n_dof)
    f, K = body.evaluate(u)
    fb, _ = body.body.evaluate(u)
    assert np.abs(f - fb).max() > 0.1 * np.abs(fb).max()  # the contact carries force here
    v = rng.normal(size=body.n_dof)
    eps = 1e-10
    dE = (body.energy(u + eps * v) - body.energy(u - eps * v)) / (2 * eps)
    assert dE == pytest.approx(f @ v, rel=1e-6)
    df = (body.evaluate(u + eps * v, tangent=False)[0] - body.evaluate(u - eps * v, tangent=False)[0]) / (2 * eps)
    assert np.linalg.norm(df - K @ v) < 1e-3 * np.linalg.norm(K @ v)  # the small-sliding tangent
    forces = body.forces(u)["pressed"]
    assert forces.min() >= 0 and forces.sum() > 0


def test_a_uniform_pressure_crosses_non_matching_meshes_within_one_percent():
    """The contact patch test: 5 × 5 cells on 7 × 7; the issue asks 5 %."""
    fine = checks.two_blocks(level=1)
    assert fine["p_rel_error_max"] < 0.01 and fine["force_balance_rel_error"] < 1e-8
    coarse = checks.two_blocks(level=0)  # one point per slave triangle: the quadrature is what carries it
    assert coarse["p_rel_error_max"] > 3 * fine["p_rel_error_max"]
    # uniaxial stress in both blocks: the top sinks by δ = 2 p H / E (and the penalty's p / k_p, 1e-7 m)
    assert fine["top_uz_m"] == pytest.approx(-2 * 1e4 * 0.005 / 1e6, rel=0.01)


def test_a_hinge_of_two_bones_and_a_ligament_turns_as_its_lever_arm_predicts():
    r = checks.hinge()
    assert r["rotation_rel_error"] < 0.05, r  # 2.7 % measured
    assert 0 < r["pivot_height_mm"] < 1.0 and r["off_axis_rotation_rad"] < 0.05 * r["theta_rad"]
    # no net force but the couple: the pivot pushes as hard as the ligament pulls, M / lever
    assert r["pivot_force_N"] == pytest.approx(0.05 / ((9.5 - r["pivot_height_mm"]) * 1e-3), rel=0.02)


@pytest.fixture(scope="module")
def two_bones():
    """Two bone blocks 2 mm apart inside a soft-tissue box, the 'talus' and the 'navicular'."""
    skin = grid_box([-20, -12, -12], [20, 12, 12], 4.0)
    talus = grid_box([-12, -6, -6], [-1, 6, 6], 1.0)
    navicular = grid_box([1, -6, -6], [12, 6, 6], 1.0)
    plc = volume.build_plc(skin, {"talus": talus, "navicular": navicular}, {})
    mesh, _ = volume.tetrahedralize(plc, containers.MeshParams(radius_edge=1.6, min_dihedral_deg=10.0))
    return mesh


TABLE = [{"joint": "talonavicular", "proximal": "talus", "distal": "navicular"}]


def test_a_joint_is_opened_along_the_proximal_bones_face_with_a_cartilage_layer(two_bones):
    mesh = two_bones
    opened, found = joints.articulate(mesh, max_gap_mm=3.0, table=TABLE)
    (j,) = found
    assert j.name == "talonavicular" and j.area_mm2 == pytest.approx(144.0, rel=0.05)  # the 12 × 12 mm face
    assert len(j.slave_faces) > 0.5 * len(j.master_faces) and j.n_cartilage_tets > 0
    n0 = len(mesh.nodes_mm)
    assert len(opened.nodes_mm) > n0 and (opened.tets[:, :] < len(opened.nodes_mm)).all()
    np.testing.assert_array_equal(opened.nodes_mm[:n0], mesh.nodes_mm)  # copies are appended
    assert (j.slave_faces >= n0).all() and (j.master_faces < n0).all()
    used = np.zeros(len(opened.nodes_mm), bool)
    used[opened.tets.ravel()] = True
    assert used.all()
    rows = np.repeat(np.arange(len(opened.tets)), 4)
    A = sp.csr_matrix((np.ones(len(rows)), (rows, opened.tets.ravel())), shape=(len(opened.tets), len(used)))
    assert connected_components(A.T @ A, directed=False)[0] == 1  # still one body beyond the joint
    assert "cartilage:talonavicular" in opened.regions
    # the talus's own tets keep the original nodes; the tissue across the face holds the copies
    talus = opened.tets[opened.region == opened.regions.index("talus")]
    assert (talus < n0).all()


def test_an_open_joint_parts_under_tension_and_carries_compression(two_bones):
    """The talus held, the navicular pulled and then pushed along x, against the same mesh and materials with the
    joint closed again (each copy merged back into its node): closed, the gap's cartilage carries both; opened, only
    the soft tissue around the joint resists the pull, while the push crosses the joint's contact as it did."""
    opened, found = joints.articulate(two_bones, max_gap_mm=3.0, table=TABLE)
    n0 = len(two_bones.nodes_mm)
    original = cKDTree(opened.nodes_mm[:n0]).query(opened.nodes_mm)[1]  # each copy sits on its node
    closed = dataclasses.replace(opened, nodes_mm=opened.nodes_mm[:n0], tets=original[opened.tets])

    def move(mesh, interfaces, force_N):
        X = mesh.nodes_m
        E = np.array([7.3e9 if m == "bone" else 1e6 if m == "cartilage" else 2.49e6 for m in mesh.materials])
        nu = np.array([0.3 if m == "bone" else 0.4 if m == "cartilage" else 0.49 for m in mesh.materials])
        E, nu = E[mesh.region], nu[mesh.region]
        K = assembly.stiffness(X, mesh.tets, E * nu / ((1 + nu) * (1 - 2 * nu)), E / (2 * (1 + nu)))
        talus = np.unique(mesh.tets[mesh.region == mesh.regions.index("talus")])
        nav = np.unique(mesh.tets[mesh.region == mesh.regions.index("navicular")])
        f = np.zeros((len(X), 3))
        f[nav, 0] = force_N / len(nav)
        body = art.ContactBody(art.LinearBody(X, K), interfaces)
        res = newton.solve(newton.StaticProblem(body, f.ravel(), (3 * talus[:, None] + np.arange(3)).ravel()),
                           steps=1, tol=1e-9)
        return float(res.u.reshape(-1, 3)[nav, 0].mean())

    itfs = [art.Interface(j.name, j.slave_faces, j.master_faces, 1e11) for j in found]
    pull = {"closed": move(closed, [], 20.0), "open": move(opened, itfs, 20.0)}
    push = {"closed": move(closed, [], -20.0), "open": move(opened, itfs, -20.0)}
    assert pull["open"] > 2 * pull["closed"] > 0  # the joint parts: only the capsule's tissue holds it
    assert push["open"] == pytest.approx(push["closed"], rel=0.25)  # compressed: the contact carries it


def test_a_bone_left_bonded_to_nothing_is_named():
    m = box_mesh((0.01, 0.01, 0.01), (2, 2, 2))
    mesh = containers.VolumeMesh(np.vstack([m.nodes, m.nodes + 0.02]) * 1e3,
                                 np.vstack([m.tets, m.tets + len(m.nodes)]),
                                 np.r_[np.zeros(len(m.tets), int), np.ones(len(m.tets), int)],
                                 ["soft_tissue", "talus"], ["soft_tissue", "bone"])
    with pytest.raises(VolumeMeshError, match="bone 'talus'"):
        joints._check_held(mesh, {"talus": 1})
