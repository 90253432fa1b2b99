"""The executor of the fan-outs (issue 36), on loopback only: a local cluster gives what a serial run gives bit for
bit, a failing task is a row, a killed worker's task is run again elsewhere with the same result, an unreachable
scheduler is refused in seconds, and the in-process executor keeps the tasks' dependencies."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
from distributed import LocalCluster
from threadpoolctl import threadpool_limits

from flatfoot.interfaces import cluster

cloudpickle.register_pickle_by_value(sys.modules[__name__])  # the workers cannot import the tests' folder


def _solve(seed: int) -> np.ndarray:
    """A dense SPD solve (BLAS), seeded: the same numbers for the same seed and thread count."""
    rng = np.random.default_rng(seed)
    a = rng.normal(size=(300, 300))
    return np.linalg.solve(a @ a.T + 300 * np.eye(300), rng.normal(size=300))


def _refuse_three(seed: int) -> float:
    if seed == 3:
        raise ValueError("seed 3 is refused\nsecond line")
    return float(seed) ** 2


def _slow(folder: str, seed: int) -> np.ndarray:
    """Leave this worker's pid in ``folder``, wait, then solve: a task to kill a worker under."""
    Path(folder, f"{os.getpid()}.pid").write_text(str(seed))
    time.sleep(3.0)
    return _solve(seed)


@pytest.fixture(scope="module")
def local():
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                      env=cluster.ONE_THREAD) as lc:
        yield lc.scheduler_address


def test_a_local_cluster_gives_what_a_serial_run_gives_bit_for_bit():
    with threadpool_limits(1):
        serial = [_solve(s) for s in range(4)]
    with cluster.Executor(workers=2, progress=False) as ex:
        assert ex.name == "dask.distributed" and ex.n_workers == 2
        got = ex.map(_solve, list(range(4)), keys=[f"solve-{s}" for s in range(4)])
    assert all(np.array_equal(a, b) for a, b in zip(got, serial))


@pytest.mark.parametrize("where", ["serial", "cluster"])
def test_a_failing_task_is_a_row_naming_it_and_the_others_finish(local, where):
    with cluster.Executor(workers=1, address=local if where == "cluster" else "", progress=False) as ex:
        got = ex.map(_refuse_three, [1, 2, 3, 4], keys=["a", "b", "c", "d"], retries=0)
    assert got[:2] == [1.0, 4.0] and got[3] == 16.0
    assert got[2] == cluster.Failure("c", "ValueError: seed 3 is refused")


def test_a_killed_workers_task_runs_again_elsewhere_with_the_same_result(local, tmp_path):
    with threadpool_limits(1):
        expected = _solve(7)
    with cluster.Executor(address=local, progress=False) as ex:
        future = ex.submit(_slow, str(tmp_path), 7, key="slow-7")
        deadline = time.time() + 30
        while not list(tmp_path.glob("*.pid")) and time.time() < deadline:
            time.sleep(0.05)
        first = int(next(tmp_path.glob("*.pid")).stem)
        os.kill(first, signal.SIGKILL)
        (got,) = ex.results([future])
    pids = {int(p.stem) for p in tmp_path.glob("*.pid")}
    assert first in pids and len(pids) == 2  # run again on another worker process
    assert np.array_equal(got, expected)


def test_an_unreachable_scheduler_is_refused_in_seconds_naming_its_address():
    t0 = time.perf_counter()
    with pytest.raises(cluster.ClusterError, match=r"^no Dask scheduler answered at tcp://127\.0\.0\.1:9 within 2 s"):
        with cluster.Executor(address="tcp://127.0.0.1:9", connect_timeout_s=2.0, progress=False):
            pass
    assert time.perf_counter() - t0 < 10


def test_the_environments_scheduler_address_is_used_when_none_is_given(local, monkeypatch):
    monkeypatch.setenv(cluster.ENV_ADDRESS, local)
    with cluster.Executor(workers=1, progress=False) as ex:
        assert ex.name == "dask.distributed" and ex.n_workers == 2
    monkeypatch.delenv(cluster.ENV_ADDRESS)
    with cluster.Executor(workers=1, progress=False) as ex:
        assert ex.name == "serial" and ex.n_workers == 1


def test_in_this_process_a_task_runs_after_its_inputs_and_not_at_all_after_a_failed_one():
    calls = []

    def step(name, *inputs):
        calls.append(name)
        if name == "bad":
            raise RuntimeError("stage bad failed")
        return name + "(" + ",".join(inputs) + ")"

    with cluster.Executor(workers=1, progress=False) as ex:
        a = ex.submit(step, "a", key="a")
        b = ex.submit(step, "b", a, key="b")
        bad = ex.submit(step, "bad", a, key="bad")
        after = ex.submit(step, "after", bad, key="after")
        assert calls == []  # nothing runs until asked for
        got = ex.results([after, b])
    assert got[1] == "b(a())" and got[0] == cluster.Failure("after", "RuntimeError: stage bad failed")
    assert calls == ["a", "bad", "b"]  # 'a' once for both, 'after' never
