"""The large-deformation hyperelastic solid (issue 33): the laws' stress and tangent, the element's force and
tangent, the small-strain limit against eq. 1 and the nodal-pressure tet, the patch test in large deformation, and
FElupe on uniaxial and confined compression and a rigid-plane indentation."""

from __future__ import annotations

import numpy as np
import pytest

from flatfoot.fe import assembly, large_strain_checks, newton, nodal_pressure
from flatfoot.fe.hyperelastic import HyperelasticLaw, energy_density, load_laws, stress_tangent
from flatfoot.fe.large_strain import Body
from flatfoot.fe.reference_meshes import box_mesh

OGDEN = HyperelasticLaw("ogden", "ogden", 13.26e3, 17.71, 2.652e6, "log")
NEO = HyperelasticLaw("neo", "neo_hooke", 1.0e3, 2.0, 5.0e4, "quadratic")


def _deformations():
    rng = np.random.default_rng(3)
    F = np.eye(3) + 0.25 * rng.normal(size=(6, 3, 3))
    F[F.shape[0] // 2:] = [np.eye(3), np.diag([0.6, 1.2, 1.2]), np.diag([0.8, 0.8, 1.5])]  # repeated eigenvalues
    F[np.linalg.det(F) <= 0] = np.eye(3)
    return F


@pytest.mark.parametrize("law", [OGDEN, NEO], ids=["ogden", "neo_hooke"])
def test_stress_and_tangent_are_the_derivatives_of_the_energy(law):
    """S = 2 ∂W/∂C and ℂ = 2 ∂S/∂C by central differences, including equal eigenvalues (the undeformed state and
    two uniaxial states), where the Daleckii–Krein divided differences must not break."""
    F = _deformations()
    C = np.einsum("nki,nkj->nij", F, F)
    J = np.linalg.det(F)
    S, CC = stress_tangent(C, J, law)
    h = 1e-6
    for i in range(3):
        for j in range(3):
            E = np.zeros((3, 3))
            E[i, j] += h / 2
            E[j, i] += h / 2
            Cp, Cm = C + E, C - E
            Jp, Jm = np.sqrt(np.linalg.det(Cp)), np.sqrt(np.linalg.det(Cm))
            dW = (energy_density(Cp, Jp, law) - energy_density(Cm, Jm, law)) / h
            np.testing.assert_allclose(S[:, i, j], dW, rtol=1e-6, atol=1e-6 * np.abs(S).max())
            dS = (stress_tangent(Cp, Jp, law, tangent=False)[0] - stress_tangent(Cm, Jm, law, tangent=False)[0]) / h
            np.testing.assert_allclose(CC[..., i, j], dS, rtol=1e-5, atol=1e-6 * np.abs(CC).max())
    # the stress-free reference state
    np.testing.assert_allclose(S[F.shape[0] // 2], 0.0, atol=1e-9 * law.mu_Pa)


def test_an_ogden_law_with_alpha_2_is_neo_hooke():
    """Ogden with α = 2 is (μ/2)(Ī₁ − 3): S = μ J^{-2/3} (I − Ī₁/3 C⁻¹) + J U' C⁻¹ (written out here)."""
    as_ogden = HyperelasticLaw("o2", "ogden", NEO.mu_Pa, 2.0, NEO.bulk_Pa, "quadratic")
    F = _deformations()
    C = np.einsum("nki,nkj->nij", F, F)
    J = np.linalg.det(F)
    Ci = np.linalg.inv(C)
    I1 = np.trace(C, axis1=1, axis2=2)
    S_nh = NEO.mu_Pa * J[:, None, None] ** (-2 / 3) * (np.eye(3) - I1[:, None, None] / 3 * Ci) \
        + (J * NEO.bulk_Pa * (J - 1))[:, None, None] * Ci
    np.testing.assert_allclose(stress_tangent(C, J, as_ogden)[0], S_nh, rtol=1e-10, atol=1e-9)
    np.testing.assert_allclose(stress_tangent(C, J, NEO)[1], stress_tangent(C, J, as_ogden)[1], rtol=1e-10, atol=1e-6)


@pytest.mark.parametrize("element", ["tet4", "nodal_pressure_tet4"])
def test_the_tangent_is_the_derivative_of_the_force_and_the_force_of_the_energy(element):
    m = box_mesh((0.01, 0.01, 0.01), (2, 2, 2))
    body = Body(m.nodes, m.tets, np.zeros(len(m.tets), int), [OGDEN], element)
    rng = np.random.default_rng(0)
    u, d, h = 4e-4 * rng.normal(size=body.n_dof), rng.normal(size=body.n_dof), 1e-9
    f, K = body.evaluate(u)
    fd = (body.evaluate(u + h * d, False)[0] - body.evaluate(u - h * d, False)[0]) / (2 * h)
    assert np.abs(K @ d - fd).max() <= 1e-6 * np.abs(fd).max()
    assert abs(K - K.T).max() <= 1e-9 * abs(K).max()  # an energy's Hessian
    assert (body.energy(u + h * d) - body.energy(u - h * d)) / (2 * h) == pytest.approx(f @ d, rel=1e-6)


def test_at_rest_the_tangent_is_the_linear_stiffness_of_eq_1_and_of_the_nodal_pressure_tet():
    """At u = 0 a hyperelastic law is linear elasticity with λ = κ − 2μ/3: the tet4 tangent is eq. 1's K
    (assembly.stiffness) and the nodal-pressure one is K + κ (J_θ − J_λ) of flatfoot.fe.nodal_pressure."""
    m = box_mesh((0.01, 0.012, 0.008), (3, 2, 2))
    lam = NEO.bulk_Pa - 2 * NEO.mu_Pa / 3
    n = len(m.tets)
    K_lin = assembly.stiffness(m.nodes, m.tets, np.full(n, lam), np.full(n, NEO.mu_Pa))
    for element, expected in [("tet4", K_lin), ("nodal_pressure_tet4", K_lin + NEO.bulk_Pa * (
            nodal_pressure.J_theta(m.nodes, m.tets) - assembly.stiffness(m.nodes, m.tets, np.ones(n), np.zeros(n))))]:
        body = Body(m.nodes, m.tets, np.zeros(n, int), [NEO], element)
        f, K = body.evaluate(np.zeros(body.n_dof))
        assert np.abs(f).max() < 1e-12
        assert abs(K - expected).max() <= 1e-9 * abs(expected).max(), element


@pytest.mark.parametrize("element", ["tet4", "nodal_pressure_tet4"])
def test_the_large_strain_patch_test(element):
    """Boundary nodes at x = F X (stretch 1.3, shear, 25 % compression; J = 0.88): the jittered interior nodes land
    on F X and the reactions are the homogeneous stress's nodal forces."""
    out = large_strain_checks.patch_test(OGDEN, element)
    assert out["displacement_error"] < 1e-9 and out["reaction_error"] < 1e-9


def test_uniaxial_compression_to_40_pct_agrees_with_felupe_and_the_homogeneous_solution():
    out = large_strain_checks.uniaxial(OGDEN)
    assert out["compression_pct"][-1] == pytest.approx(40.0)
    assert out["felupe_max_rel_diff"] < 1e-6 and out["exact_max_rel_diff"] < 1e-8
    assert out["force_N"][-1] > 10 * out["force_N"][0] * 8  # the law stiffens: far more than linear
    anp = large_strain_checks.uniaxial(OGDEN, element="nodal_pressure_tet4", with_felupe=False)
    assert anp["exact_max_rel_diff"] < 1e-8  # homogeneous: the nodal-pressure tet is exact too


def test_confined_compression_agrees_with_felupe_and_the_homogeneous_solution():
    out = large_strain_checks.confined(OGDEN)
    assert out["felupe_max_rel_diff"] < 1e-6 and out["exact_max_rel_diff"] < 1e-8
    # confined, the bulk modulus carries it: far stiffer than the unconfined cube at the same strain
    free = large_strain_checks.uniaxial(OGDEN, strain=0.1, steps=5, with_felupe=False)
    assert out["force_N"][-1] > 20 * free["force_N"][-1]


def test_a_domed_block_pressed_on_a_rigid_plane_agrees_with_felupe():
    out = large_strain_checks.indentation(OGDEN)
    assert out["felupe_max_rel_diff"] < 1e-6
    assert out["contact_nodes"] > 4 and np.all(np.diff(out["force_N"]) > 0)  # the contact patch spreads
    assert out["reaction_balance_rel"] < 1e-9  # the held top carries the plane's push


def test_the_law_table_converts_its_sources_and_refuses_a_bad_row(tmp_path):
    laws = load_laws()
    petre = laws["petre2013_ogden"]
    assert petre.mu_Pa == pytest.approx(0.02652e6 / 2) and petre.alpha == 17.71
    assert petre.bulk_Pa == pytest.approx(100 * 0.02652e6) and petre.volumetric == "log"
    assert 0.49 < petre.poisson_ratio < 0.5
    assert laws["chokhandre2012_ogden"].poisson_ratio == pytest.approx(0.475, abs=1e-3)
    bad = tmp_path / "laws.csv"
    bad.write_text("law,model,mu_kPa,alpha,bulk_kPa,volumetric,source\nx,mooney,1,2,3,log,none\n")
    with pytest.raises(ValueError, match="laws.csv.*model must be one of"):
        load_laws(bad)


def test_newton_reports_an_increment_it_cannot_converge():
    """A cube crushed to 99 % in one increment of one iteration cannot converge: the error names the load factor."""
    law = OGDEN
    m = box_mesh((0.01,) * 3, (2, 2, 2))
    body = Body(m.nodes, m.tets, np.zeros(len(m.tets), int), [law])
    bottom, top = np.flatnonzero(m.nodes[:, 2] == 0), np.flatnonzero(np.isclose(m.nodes[:, 2], 0.01))
    fd = np.r_[3 * bottom, 3 * bottom + 1, 3 * bottom + 2, 3 * top + 2]
    pb = newton.StaticProblem(body, fixed_dofs=fd, fixed_values=np.r_[np.zeros(3 * len(bottom)),
                                                                      np.full(len(top), -0.0099)])
    with pytest.raises(newton.NotConverged, match="load factor 0.0000"):
        newton.solve(pb, steps=1, max_iter=1, min_increment=0.5)
