"""Verification of the FE core (issue: FE formulation and the CSM integrator): every test asserts a number
that a wrong implementation would miss."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from flatfoot.fe import (
    assembly,
    constraints,
    contact,
    integrate,
    loads,
    materials,
    solvers,
    verification,
)
from flatfoot.fe.reference_meshes import box_mesh
from flatfoot.patient import anatomy


@pytest.fixture(scope="module")
def mats():
    return materials.load_materials()


def test_material_table_gives_the_papers_lame_constants(mats):
    assert set(mats) == {"bone", "ligament", "tendon", "fascia", "soft_tissue", "cartilage"}
    # issue 34's cartilage (Cheung et al. 2005: E = 1 MPa, ν = 0.4): λ = 1.43 MPa, μ = 0.357 MPa
    assert mats["cartilage"].lam == pytest.approx(1.4286e6, rel=1e-3) and mats["cartilage"].mu == pytest.approx(
        0.35714e6, rel=1e-3)
    st = mats["soft_tissue"]
    # literature.md §1.6 / §1.3: soft tissue λ = 40.9 MPa, μ = 0.836 MPa; viscous λ = 1644, μ = 33.6 Pa·s
    assert st.lam == pytest.approx(40.94e6, rel=1e-3) and st.mu == pytest.approx(0.8356e6, rel=1e-3)
    assert st.lam_vis == pytest.approx(1644.0, rel=1e-3) and st.mu_vis == pytest.approx(33.56, rel=1e-3)
    assert mats["bone"].lam == pytest.approx(4212e6, rel=1e-3) and mats["bone"].mu == pytest.approx(2808e6, rel=1e-3)
    assert mats["bone"].c_Pa_s == 0.0 and mats["bone"].lam_vis == 0.0  # bone is purely elastic
    assert mats["tendon"].E_Pa == 1.5e9 and mats["fascia"].E_Pa == 3.5e8 and mats["ligament"].nu == 0.4


def test_connection_matrices_equal_textbook_BtDB():
    assert verification.split_vs_textbook() < 1e-13


def test_free_body_has_exactly_six_rigid_modes():
    r = verification.rigid_body_modes()
    assert r["symmetry"] < 1e-15
    assert r["min_eig_rel"] > -1e-12  # positive semi-definite
    assert r["n_zero_modes"] == 6
    assert r["max_K_rigid_rel"] < 1e-13


def test_patch_test_reproduces_uniform_strain():
    assert verification.patch_test() < 1e-15  # displacements are ~1e-5 m: relative error < 1e-10


def test_axial_bar_matches_FL_over_EA():
    assert verification.axial_bar() < 1e-10


def test_cantilever_converges_to_timoshenko_at_second_order():
    c = verification.cantilever()
    assert np.all(np.diff(c["rel_error"]) < 0), c["rel_error"]
    assert c["rel_error"][-1] < 0.06
    assert 1.6 < c["order"][-1] < 2.3, c["order"]  # linear tets: O(h²) once out of the locking regime


def test_assembly_equals_scikit_fem_on_a_multi_material_mesh():
    assert verification.k_vs_skfem() < 1e-12


def test_mass_matrices_carry_the_total_mass(mats):
    mesh = box_mesh((0.03, 0.02, 0.01), (3, 2, 2))
    mesh.material = np.arange(len(mesh.tets)) % 2
    mesh.names = ["bone", "soft_tissue"]
    P = assembly.assemble_partial(mesh.nodes, mesh.tets, mesh.material, mesh.names)
    total = 449 * P.volume["bone"] + 1000 * P.volume["soft_tissue"]
    assert P.volume["bone"] + P.volume["soft_tissue"] == pytest.approx(0.03 * 0.02 * 0.01, rel=1e-12)
    M = P.M(mats)
    ones_x = np.tile([1.0, 0, 0], len(mesh.nodes))
    assert ones_x @ M @ ones_x == pytest.approx(total, rel=1e-12)
    assert P.lumped_mass(mats).sum() == pytest.approx(total, rel=1e-12)
    assert abs(M - M.T).max() == 0 and np.linalg.eigvalsh(M.toarray()).min() > 0


def test_changing_one_material_rebuilds_without_reassembly(mats):
    mesh = box_mesh((0.03, 0.02, 0.01), (3, 2, 2))
    mesh.material = np.arange(len(mesh.tets)) % 2
    mesh.names = ["ligament", "soft_tissue"]
    P = assembly.assemble_partial(mesh.nodes, mesh.tets, mesh.material, mesh.names)
    weak = dict(mats, ligament=mats["ligament"].scaled(stiffness=0.5, viscosity=0.5))
    fresh = assembly.assemble_partial(mesh.nodes, mesh.tets, mesh.material, mesh.names)
    expected = verification.stiffness(mesh, weak)
    assert abs(P.K_ela(weak) - expected).max() / abs(expected).max() < 1e-15
    assert abs(P.K_vis(weak) - fresh.K_vis(weak)).max() == 0
    # and the halving really changed the ligament part
    assert abs(P.K_ela(weak) - P.K_ela(mats)).max() > 1e-3 * abs(expected).max()


def test_inverted_element_is_refused():
    mesh = box_mesh((0.01, 0.01, 0.01), (1, 1, 1))
    mesh.tets[2] = mesh.tets[2][[1, 0, 2, 3]]
    with pytest.raises(assembly.MeshError, match="1 of 6 tetrahedra are inverted"):
        assembly.assemble_partial(mesh.nodes, mesh.tets, mesh.material, mesh.names)


@pytest.mark.parametrize("backend", ["pardiso", "superlu"])
def test_sparse_backends_solve_to_round_off(backend, mats):
    mesh = box_mesh((0.03, 0.02, 0.02), (6, 4, 4))
    K = verification.stiffness(mesh, {mesh.names[0]: mats["bone"]})
    n = K.shape[0]
    fixed = np.arange(3 * 25)
    free = np.setdiff1d(np.arange(n), fixed)
    A = K[free][:, free]
    b = np.random.default_rng(3).normal(size=(len(free), 5))
    x = solvers.factorize(A, backend).solve(b)
    assert np.linalg.norm(A @ x - b) / np.linalg.norm(b) < 1e-9
    assert backend.split()[0] in solvers.factorize(A, backend).name


def test_csm_error_decays_as_1_plus_wt_exp_minus_wt():
    a = verification.csm_decay(dt=1e-5)
    b = verification.csm_decay(dt=5e-6)
    assert a["max_deviation"] < 2e-3
    # backward Euler: first order, so halving the step halves the deviation
    assert b["max_deviation"] / a["max_deviation"] == pytest.approx(0.5, abs=0.05)
    assert a["error"][-1] < 1e-2  # after 8/ω the constraint holds to 1 %


def test_block_on_ground_balances_and_settles_on_the_static_solution():
    r = verification.block_on_ground()
    assert r["force_balance_error_pct"] < 0.5
    assert r["reaction_balance_error_pct"] < 0.5
    assert r["static_force_error_pct"] < 1e-9
    assert r["dynamic_vs_static_rel"] < 1e-3
    hist = r["history"]
    assert np.all(np.isfinite(hist.array()))
    # kinetic energy decays: the last tenth holds far less than the peak
    ke = hist["kinetic_J"]
    assert ke[-len(ke) // 10:].max() < 1e-3 * ke.max()


def test_static_contact_forces_are_compressive_and_sum_to_the_push():
    r = verification.block_on_ground(t_end=1e-3)
    s, model = r["static"], r["model"]
    assert (s.contact_f >= 0).all() and s.contact_f.sum() == pytest.approx(20.0, rel=1e-12)
    heights = model.normal_heights(s.u)
    active = s.contact_f > 0
    np.testing.assert_allclose(s.contact_f[active], model.contact.k_N_per_m[active] * (s.ground_z - heights[active]),
                               rtol=1e-9)
    assert (heights[~active] >= s.ground_z - 1e-12).all()  # inactive nodes do not penetrate


def test_energy_never_grows_with_damping_on():
    r = verification.free_vibration(damped=True)
    assert r["max_increase_J"] <= 1e-15
    assert r["energy_J"][-1] < 0.1 * r["energy_J"][0]


def test_divergence_is_caught_with_a_clear_message(mats):
    mesh = box_mesh((0.01, 0.01, 0.01), (2, 2, 2), "soft_tissue")
    P = assembly.assemble_partial(mesh.nodes, mesh.tets, mesh.material, mesh.names)
    cons = constraints.fixed_nodes(np.flatnonzero(np.isclose(mesh.nodes[:, 2], 0.01)))
    model = integrate.Model(mesh.nodes, P.K_ela(mats), P.K_vis(mats), P.M(mats), cons)
    s0 = integrate.initial_state(model)
    s0.v[:] = np.nan
    with pytest.raises(integrate.SimulationDiverged, match="NaN"):
        integrate.simulate(model, 1e-4, 1e-3, progress=False, initial=s0)


def test_penalty_forms_and_unit_system():
    pc = contact.paper_penalty(np.arange(4))
    assert np.all(pc.k_N_per_m == pytest.approx(2.49e5))  # 0.1 × 2.49 MPa in SI
    area = contact.area_penalty(np.arange(3), np.array([1e-5, 2e-5, 4e-5]), 1e9)
    np.testing.assert_allclose(area.k_N_per_m, [1e4, 2e4, 4e4])
    with pytest.raises(ValueError, match="tributary area"):
        contact.area_penalty(np.arange(3), np.array([1e-5, 0, 1e-5]), 1e9)


def test_active_set_solver_matches_a_brute_force_answer():
    rng = np.random.default_rng(5)
    B = rng.normal(size=(8, 8))
    H = B @ B.T * 1e-6
    c = rng.normal(size=8) * 1e-3
    k = np.full(8, 2e5)
    f, active, _ = contact.solve_penalty(c, k, H)
    np.testing.assert_allclose(f, k * np.maximum(0, c - H @ f), atol=1e-12)


def test_tendon_forces_scale_with_body_weight_and_sum_along_their_lines():
    f683 = anatomy.scaled_tendon_forces(683.0)
    assert f683["achilles"] == pytest.approx(132.53) and f683["tibialis_anterior"] == 0.0
    assert len(f683) == 9
    f62 = anatomy.scaled_tendon_forces(62 * 9.80665)
    assert f62["achilles"] == pytest.approx(132.53 * 608.0123 / 683, rel=1e-6)
    assert anatomy.scaled_tendon_forces(608.0, share=0.5)["tibialis_posterior"] == pytest.approx(26.68 * 304 / 683)
    vec = loads.tendon_load_vector(10, [loads.TendonLoad("achilles", np.array([1, 2, 3]), np.array([0, 0, 2.0]), 90.0),
                                        loads.TendonLoad("fdl", np.array([3]), np.array([1.0, 0, 0]), 5.0)])
    assert vec.reshape(-1, 3).sum(axis=0) == pytest.approx([5.0, 0, 90.0])
    assert vec.reshape(-1, 3)[1, 2] == pytest.approx(30.0)


def _tied_block(mats, with_contact: bool):
    """Soft block fixed at its top; general constraints tie two bottom corners' z and hold the bottom's mean x."""
    mesh = box_mesh((0.02, 0.02, 0.02), (4, 4, 4), "soft_tissue")
    P = assembly.assemble_partial(mesh.nodes, mesh.tets, mesh.material, mesh.names)
    z = mesh.nodes[:, 2]
    top, bottom = np.flatnonzero(np.isclose(z, 0.02)), np.flatnonzero(np.isclose(z, 0.0))
    i, j = bottom[0], bottom[-1]
    n = 3 * len(mesh.nodes)
    cols = [sp.csc_matrix(([1.0, -1.0], ([3 * i + 2, 3 * j + 2], [0, 0])), shape=(n, 1)),
            sp.csc_matrix((np.full(len(bottom), 1.0 / len(bottom)), (3 * bottom, np.zeros(len(bottom), int))),
                          shape=(n, 1))]
    linear = constraints.LinearConstraints(sp.hstack(cols).tocsc(), 1000.0)
    f = np.zeros(n)
    f[3 * bottom] = np.linspace(0.0, 1.0, len(bottom))  # an uneven sideways pull; the mean-x tie resists its sum
    cand = bottom[1:-1]
    kw = dict(contact=contact.paper_penalty(cand), ground=contact.Ground(10.0, 0.05)) if with_contact else {}
    return integrate.Model(mesh.nodes, P.K_ela(mats), P.K_vis(mats), P.M(mats), constraints.fixed_nodes(top), f,
                           linear=linear, **kw), linear, f


@pytest.mark.parametrize("with_contact", [False, True])
def test_general_constraints_hold_statically_and_dynamically(mats, with_contact):
    model, linear, f = _tied_block(mats, with_contact)
    static = integrate.static_equilibrium(model)
    assert np.abs(linear.A.T @ static.u).max() < 1e-12
    # equilibrium: K u = f + A L + contact + support reactions
    total = static.reaction_forces(model.constraints, len(model.nodes), linear).sum(axis=0)
    contact_z = static.contact_f.sum() if with_contact else 0.0
    np.testing.assert_allclose(total + f.reshape(-1, 3).sum(axis=0) + [0, 0, contact_z], 0.0, atol=1e-9)
    final, hist, _ = integrate.simulate(model, 1e-4, 0.06, progress=False)
    assert np.abs(linear.A.T @ final.u).max() < 1e-3 * np.abs(static.u).max()
    assert np.abs(final.u - static.u).max() < 1e-2 * np.abs(static.u).max()
    assert np.abs(final.linear_L - static.linear_L).max() < 1e-2 * np.abs(static.linear_L).max()


def test_general_constraint_error_decays_like_csm():
    mats = materials.load_materials()
    model, linear, _ = _tied_block(mats, False)
    model.f_ext[:] = 0.0
    s0 = integrate.initial_state(model)
    bottom_i = int(linear.A[:, 0].nonzero()[0][0])
    s0.u[bottom_i] = 1e-4  # tie violated by 0.1 mm at t = 0
    _, hist, _ = integrate.simulate(model, 1e-5, 0.006, progress=False, initial=s0)
    e = hist["constraint_error_m"] / 1e-4
    np.testing.assert_allclose(e, constraints.csm_decay(hist["t_s"], 1000.0), atol=3e-3)


def test_one_pass_stiffness_equals_the_partial_matrices_and_scikit_fem():
    from flatfoot.fe.verification import elastic, skfem_stiffness

    rng = np.random.default_rng(4)
    mesh = box_mesh((0.03, 0.02, 0.02), (4, 3, 3))
    mesh.nodes += rng.uniform(-5e-4, 5e-4, size=mesh.nodes.shape)
    mesh.material = rng.integers(0, 3, len(mesh.tets))
    mesh.names = ["bone", "ligament", "soft_tissue"]
    m = {"bone": elastic(7.3e9, 0.3), "ligament": elastic(2.6e8, 0.4), "soft_tissue": elastic(2.49e6, 0.49)}
    lam = np.array([m[n].lam for n in mesh.names])[mesh.material]
    mu = np.array([m[n].mu for n in mesh.names])[mesh.material]
    K = assembly.stiffness(mesh.nodes, mesh.tets, lam, mu)
    K_partial = assembly.assemble_partial(mesh.nodes, mesh.tets, mesh.material, mesh.names).K_ela(m)
    ref = skfem_stiffness(mesh, m)
    assert sp.linalg.norm(K - K_partial) / sp.linalg.norm(K_partial) < 1e-14
    assert sp.linalg.norm(K - ref) / sp.linalg.norm(ref) < 1e-12


@pytest.mark.parametrize("dynamic", [False, True])
def test_tilted_block_lands_flat_on_a_rotating_ground(dynamic):
    """A cube 1° off its ground: the rotating ground turns by the tilt and carries a uniform pressure with its
    centre at the pivot; the ground that only translates loads one edge (issue 32, item 1)."""
    r = verification.tilted_block(tilt_deg=1.0, rotates=True, dynamic=dynamic)
    assert r["found_tilt_deg"] == pytest.approx(1.0, rel=0.15)  # the rest: bending by the start normal's shear
    assert r["pressure_spread"] < 0.02 and r["n_contact"] == r["n_candidates"]
    assert r["cop_offset_mm"] < 0.1 and r["force_balance_error_pct"] < 0.5  # 0.5 % of the 20 mm face
    fixed = verification.tilted_block(tilt_deg=1.0, rotates=False, dynamic=dynamic)
    assert fixed["found_tilt_deg"] == 0.0 and fixed["pressure_spread"] > 0.2
    assert fixed["cop_offset_mm"] > 1.0


def test_rotating_ground_with_no_tilt_is_the_translating_one():
    a = verification.tilted_block(tilt_deg=0.0, rotates=True)
    b = verification.tilted_block(tilt_deg=0.0, rotates=False)
    assert a["found_tilt_deg"] < 1e-9 and a["pressure_spread"] == pytest.approx(b["pressure_spread"], abs=1e-9)


@pytest.mark.parametrize("rotates", [False, True])
def test_flexibility_columns_on_demand_give_the_dense_flexibilitys_run(rotates):
    """Above max_dense_candidates the stepper forms W's columns only for the nodes that touch; the run is the same."""
    t = 1.0 if rotates else 0.0
    mesh = box_mesh((0.02, 0.02, 0.02), (5, 5, 5), "soft_tissue")
    mats = {"soft_tissue": materials.load_materials()["soft_tissue"]}
    P = assembly.assemble_partial(mesh.nodes, mesh.tets, mesh.material, mesh.names)
    z = mesh.nodes[:, 2]
    cons = constraints.fixed_nodes(np.flatnonzero(np.isclose(z, 0.02)))
    bottom = np.flatnonzero(np.isclose(z, 0.0))
    ground = contact.Ground(force_N=20.0, mass_kg=0.05, rotates=rotates, pivot_m=np.array([0.01, 0.008, 0.0]),
                            normal=np.array([0.0, -np.sin(np.radians(t)), np.cos(np.radians(t))]))
    model = integrate.Model(mesh.nodes, P.K_ela(mats), P.K_vis(mats), P.M(mats), cons, None,
                            contact.paper_penalty(bottom), ground, ramp_s=0.01)
    dense = integrate.make_stepper(model, 1e-3)
    lazy = integrate.make_stepper(model, 1e-3, max_dense_candidates=0)
    assert dense.W is not None and lazy.W is None and lazy.columns is not None
    a, _, _ = integrate.simulate(model, 1e-3, 0.03, progress=False, stepper=dense)
    b, _, _ = integrate.simulate(model, 1e-3, 0.03, progress=False, stepper=lazy)
    assert np.abs(a.u - b.u).max() < 1e-9 * np.abs(a.u).max()
    assert np.abs(a.contact_f - b.contact_f).max() < 1e-9 * a.contact_f.max()
    assert 0 < lazy.columns.n_formed <= len(bottom)


def test_a_pardiso_factor_frees_its_memory_with_it():
    """MKL keeps a factor in its own memory until told: each factorisation of a 25³-cell box (0.3 GB) stayed until
    the process ended, and the physiological standing's Newton loop (tens of factorisations) ran out of memory.
    Here a 21³-cell box (0.17 GB a factor, measured)."""
    m = box_mesh((1.0, 1.0, 1.0), (21, 21, 21))
    K = assembly.stiffness(m.nodes, m.tets, np.ones(len(m.tets)), np.ones(len(m.tets)))
    A = K[180:][:, 180:]

    def rss_gb():
        return int(open("/proc/self/statm").read().split()[1]) * 4096 / 1e9

    solvers.factorize(A, "pardiso").solve(np.ones(A.shape[0]))
    before = rss_gb()
    for _ in range(6):
        f = solvers.factorize(A, "pardiso")
        f.solve(np.ones(A.shape[0]))
        del f
    assert rss_gb() - before < 0.15  # six leaked factors would be about 1 GB
