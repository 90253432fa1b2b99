"""Chapter 6's studies as tasks of the executor (issue 36): on a local cluster of two one-thread workers a study gives
the rows a serial run gives, to the last bit, and a run that raises is named (the study stops, or the run is a row)."""

from __future__ import annotations

import sys
from types import SimpleNamespace

import cloudpickle
import numpy as np
import pandas as pd
import pytest
from conftest import grid_box
from threadpoolctl import threadpool_limits

from flatfoot import standing, validation
from flatfoot.interfaces import cluster
from flatfoot.mesh import containers, node_sets, volume
from flatfoot.validation import converged

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import the tests' folder
AXES = SimpleNamespace(long=np.array([1.0, 0, 0]), up=np.array([0, 0, 1.0]))


@pytest.fixture(scope="module")
def block():
    """A 40 mm soft-tissue cube, its top held by a 'tibia' block, its sole on the ground."""
    skin = grid_box([-20, -20, -20], [20, 20, 20], 5.0)
    tibia = grid_box([-10, -10, -5], [10, 10, 20], 5.0)
    plc = volume.build_plc(skin, {"tibia": tibia}, {})
    mesh, _ = volume.tetrahedralize(plc, containers.MeshParams(radius_edge=1.6, min_dihedral_deg=10.0))
    node_sets.node_sets(mesh, plc, np.array([0, 0, 20.0]), np.array([0, 0, 1.0]), np.array([0, 0, 1.0]), {},
                        node_sets.NodeSetParams(plantar_max_height_mm=1.0))
    return mesh


@pytest.fixture(scope="module")
def two_workers():
    with cluster.Executor(workers=2, progress=False, label="studies") as ex:
        yield ex


def _peak(p: standing.StandingParams) -> dict:
    if p.p_coef > 0.15:
        raise ValueError(f"p_coef {p.p_coef} refused\nsecond line")
    return {"peak_pressure_kPa": 1000 * p.p_coef, "arch_index": p.omega}


def test_a_penalty_study_on_two_workers_gives_the_serial_rows_bit_for_bit(block, two_workers):
    params = standing.StandingParams(penalty="area")
    with threadpool_limits(1):  # the workers' BLAS and PARDISO run on one thread: so does the serial run
        alone = converged.penalty_levels(block, {}, 40.0, AXES, params, (1e9, 1e10, 1e11), progress=None)
    seen = []
    both = converged.penalty_levels(block, {}, 40.0, AXES, params, (1e9, 1e10, 1e11), progress=seen.append,
                                    executor=two_workers)
    assert two_workers.name == "dask.distributed" and two_workers.n_workers == 2
    assert list(both.index) == ["k_p 1e+09 Pa/m", "k_p 1e+10 Pa/m", "k_p 1e+11 Pa/m"] and len(seen) == 3
    figures = [c for c in alone.columns if c != "run_time_s" and alone[c].dtype.kind == "f"]
    assert len(figures) > 10
    pd.testing.assert_frame_equal(both[figures], alone[figures], check_exact=True)
    # a stiffer penalty presses the sole in less: a smaller contact patch, the same force
    area = alone.contact_area_cm2
    assert area.is_monotonic_decreasing and area.iloc[0] > area.iloc[-1]
    assert np.allclose(alone.contact_force_N, 40.0, rtol=5e-3)


@pytest.mark.parametrize("where", ["serial", "cluster"])
def test_a_sensitivity_run_that_raises_is_named_and_with_fail_off_is_its_row(two_workers, where):
    ex = two_workers if where == "cluster" else None
    base = standing.StandingParams()
    factors = [validation.Factor("p", "p_coef", (0.05, 0.2)), validation.Factor("w", "omega", (2000.0,))]
    with pytest.raises(validation.StudyError, match=r"sensitivity.*'p = 0.2'.*ValueError: p_coef 0.2 refused$"):
        validation.one_at_a_time(_peak, base, factors, progress=False, executor=ex)
    ok = validation.one_at_a_time(_peak, base, factors[1:], progress=False, executor=ex)
    assert list(ok.setting) == ["base", "2000"] and list(ok.arch_index) == [base.omega, 2000.0]
    jobs = [base, standing.StandingParams(p_coef=0.2)]
    out = validation.run_all(_peak, jobs, ["base", "stiff"], "sensitivity", ex, fail=False, progress=False)
    assert out[0] == _peak(base) and isinstance(out[1], cluster.Failure)
    assert out[1].error == "ValueError: p_coef 0.2 refused"
