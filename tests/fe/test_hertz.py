"""The ground contact against Hertz's elastic sphere on a rigid plane (issue 32 item 2)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from flatfoot.fe import hertz


def test_hertz_formulas_give_the_cases_contact_radius_and_peak():
    case = hertz.HertzCase()
    assert case.a_m == pytest.approx(2.0e-3, rel=1e-3) and case.a_m / case.radius_m == pytest.approx(0.1, rel=1e-3)
    assert case.p0_Pa == pytest.approx(3 * case.force_N / (2 * np.pi * case.a_m ** 2))
    # the force is the pressure integrated: F = (2/3) p0 π a²
    assert 2 / 3 * case.p0_Pa * np.pi * case.a_m ** 2 == pytest.approx(case.force_N, rel=1e-12)


def test_the_graded_hemisphere_is_closed_and_outward():
    V, F = hertz.graded_hemisphere(0.02, 5e-4)
    m = trimesh.Trimesh(V, F, process=False)
    assert m.is_watertight and m.volume == pytest.approx(2 / 3 * np.pi * 0.02 ** 3, rel=0.02)


@pytest.fixture(scope="module")
def levels():
    return hertz.study()


def test_the_contact_radius_and_peak_come_within_five_percent_of_hertz_on_the_finest_level(levels):
    coarse, fine = levels[0], levels[-1]
    assert all(r["force_balance_rel_error"] < 1e-9 for r in levels)  # the ground is in force balance
    assert fine["radius_rel_error"] < 0.05 and fine["peak_rel_error"] < 0.05
    assert fine["radius_rel_error"] < coarse["radius_rel_error"] and fine["peak_rel_error"] < coarse["peak_rel_error"]
    assert fine["n_contact_nodes"] > 2 * coarse["n_contact_nodes"]  # the patch is resolved more finely
    assert fine["shape_rms_rel"] < 0.15  # the nodal pressures follow the semi-ellipse
