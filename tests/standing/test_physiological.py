"""Standing with hyperelastic soft tissue (issue 33) on the block 'foot' of test_standing: balance, the small-load
limit against the linear model, and the heel pad."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from test_standing import block_foot  # noqa: F401 - the shared fixture

from flatfoot import standing
from flatfoot.fe import integrate
from flatfoot.standing import physiological

UP = np.array([0, 0, 1.0])
AREA = dict(penalty="area", area_penalty_Pa_per_m=1e11)


def test_hyperelastic_standing_balances_and_gives_far_more_than_the_linear_tissue(block_foot):  # noqa: F811
    mesh, tendons = block_foot
    params = standing.StandingParams(soft_tissue_law="petre2013_ogden", soft_tissue_element="nodal_pressure_tet4",
                                     load_steps=4, **AREA)
    figs, det = physiological.run(mesh, tendons, 40.0, np.array([1.0, 0, 0]), UP, params)
    assert figs["newton_residual_rel"] <= 1e-8
    assert figs["force_balance_error_pct"] < 1e-4 and figs["reaction_balance_error_pct"] < 1e-4
    lin = standing.build(mesh, tendons, 40.0, UP, dataclasses.replace(params, soft_tissue_law=""), static=True)
    ref = integrate.static_equilibrium(lin.model)
    # E = 2.49 MPa against an Ogden pad of μ = 13 kPa that stiffens as it compresses: the pad gives far more
    sole = lin.plantar
    rise = np.abs(det["state"].u.reshape(-1, 3)[sole, 2]).max()
    assert rise > 10 * np.abs(ref.u.reshape(-1, 3)[sole, 2]).max()
    assert rise < 0.02  # but less than the 20 mm of tissue under the bone: it stiffens
    # standing.run dispatches a profile with a soft-tissue law to the same solve
    again = standing.run(mesh, tendons, 40.0, np.array([1.0, 0, 0]), UP, params)
    assert again["sensor_peak_pressure_kPa"] == pytest.approx(figs["sensor_peak_pressure_kPa"], rel=1e-6)


def test_at_a_small_load_the_paper_moduli_in_large_deformation_give_the_linear_answer(block_foot):  # noqa: F811
    """neo-Hooke with Table I's soft-tissue moduli (μ = E/2(1+ν), κ = E/3(1−2ν)) at 0.4 N: strains of 1e-4, where
    large-deformation kinematics and the linear model must agree (same mesh, element, contact and ground)."""
    mesh, tendons = block_foot
    small = {"pull": {**tendons["pull"], "force_N": 0.06}}
    params = standing.StandingParams(soft_tissue_law="paper_neo_hooke", **AREA)
    state = physiological.solve(mesh, small, 0.4, UP, params).state
    lin = standing.build(mesh, small, 0.4, UP, dataclasses.replace(params, soft_tissue_law=""), static=True)
    ref = integrate.static_equilibrium(lin.model)
    assert np.abs(state.u - ref.u).max() < 1e-3 * np.abs(ref.u).max()
    assert np.abs(state.contact_f - ref.contact_f).max() < 1e-3 * ref.contact_f.max()


def test_the_heel_pad_is_measured_under_the_calcaneus(block_foot):  # noqa: F811
    """The block's bone, renamed the calcaneus, ends 16 mm above the sole: that is the pad, and it compresses."""
    mesh, tendons = block_foot
    renamed = dataclasses.replace(mesh, regions=["calcaneus" if r == "tibia" else r for r in mesh.regions])
    params = standing.StandingParams(soft_tissue_law="petre2013_ogden", load_steps=4, **AREA)
    figs, det = physiological.run(renamed, tendons, 40.0, np.array([1.0, 0, 0]), UP, params)
    assert figs["heel_pad_mm"] == pytest.approx(16.0, abs=1e-9)
    assert 0 < figs["heel_pad_compression_pct"] < 100
    assert np.isnan(physiological.heel_pad(mesh, det["sm"], det["state"].u, UP)["heel_pad_mm"])  # no calcaneus


def test_a_hyperelastic_profile_has_no_dynamics_and_an_unknown_law_is_named(block_foot):  # noqa: F811
    mesh, tendons = block_foot
    with pytest.raises(ValueError, match="static equilibrium only"):
        standing.build(mesh, tendons, 40.0, UP, standing.StandingParams(soft_tissue_law="petre2013_ogden"))
    with pytest.raises(ValueError, match="not in data/hyperelastic_laws.csv"):
        physiological.run(mesh, tendons, 40.0, np.array([1.0, 0, 0]), UP,
                          standing.StandingParams(soft_tissue_law="mooney_rivlin"))
