"""dask.distributed, wrapped in one place: the executor of the project's fan-outs (chapter 7's variants, cohorts).

* **A local cluster** by default (``workers`` ≥ 2): one worker process per core, one thread each, and BLAS, MKL
  (PARDISO) and OpenMP on one thread inside it (``OMP_NUM_THREADS`` = ``MKL_NUM_THREADS`` =
  ``OPENBLAS_NUM_THREADS`` = 1 in the workers' environment), so that the workers share the cores instead of each
  starting a thread per core.
* **Any running cluster** by its scheduler's address: the ``address`` argument (the command line's ``--scheduler``,
  a profile's ``book.scheduler``), else the ``DASK_SCHEDULER_ADDRESS`` environment variable. An address that does
  not answer within ``connect_timeout_s`` is refused in one line naming it.
* **In this process**, in order, for one worker and no address (nothing to start).

A task that raises becomes a :class:`Failure` (its key and the error's first line), and the other tasks go on; a
task retried once by Dask on an exception, and rescheduled by the scheduler when its worker dies (Dask's own
``allowed-failures``), so a killed worker costs time, not results.
"""

from __future__ import annotations

import logging
import os
import sys
from dataclasses import dataclass

import dask
from distributed import Client, LocalCluster, as_completed
from tqdm import tqdm

ENV_ADDRESS = "DASK_SCHEDULER_ADDRESS"
#: the workers' environment: one thread per worker for every numerical library
ONE_THREAD = {"OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1"}
#: the worker's own statistical profiler (a stack sample every 10 ms) and GIL monitor (every 1 ms) off: with them, two
#: variants of the default foot ran 17.6 and 18.6 s in two workers against 11.6 and 13.3 s in a process pool of two
#: (one run); without, 16.8 and 17.2 s against 15.9 and 16.7 s (another run)
QUIET = {"distributed.worker.profile.enabled": False, "distributed.admin.system-monitor.gil.enabled": False}


class ClusterError(RuntimeError):
    """No scheduler at the address given; names it and what to do."""


@dataclass(frozen=True)
class Failure:
    """A task that raised: its key and ``Type: first line`` of the error."""

    key: str
    error: str


def first_line(exc: BaseException) -> str:
    """``Type: first line`` of an error's text: how a failed task is named."""
    text = str(exc).strip().splitlines()
    return f"{type(exc).__name__}: {text[0] if text else ''}"


class _Lazy:
    """A task of the in-process executor: run when its result is first asked for (its upstream tasks first); a
    failed upstream task fails it unrun."""

    def __init__(self, key: str, fn, args: tuple):
        self.key, self._fn, self._args, self._done, self._out = key, fn, args, False, None

    def get(self):
        if not self._done:
            values = [a.get() if isinstance(a, _Lazy) else a for a in self._args]
            bad = next((v for v in values if isinstance(v, Failure)), None)
            if bad is not None:
                self._out = Failure(self.key, bad.error)
            else:
                try:
                    self._out = self._fn(*values)
                except Exception as exc:  # a task's failure is its row, the others go on
                    self._out = Failure(self.key, first_line(exc))
            self._done, self._fn, self._args = True, None, ()
        return self._out


class Executor:
    """``with Executor(workers, address) as ex: ex.map(fn, jobs)``: see the module's text. ``name`` is
    ``dask.distributed`` or ``serial``, ``n_workers`` the workers the scheduler has, ``dashboard`` its address
    (empty when it serves none)."""

    def __init__(self, workers: int = 2, address: str = "", connect_timeout_s: float = 5.0,
                 progress: bool = True, label: str = "tasks"):
        self.workers, self.address = int(workers), address or os.environ.get(ENV_ADDRESS, "")
        self.connect_timeout_s, self.progress, self.label = connect_timeout_s, progress, label
        self.client: Client | None = None
        self.cluster: LocalCluster | None = None
        self.name, self.dashboard = "serial", ""

    def __enter__(self) -> Executor:
        if self.address:
            try:
                self.client = Client(self.address, timeout=f"{self.connect_timeout_s}s")
            except (OSError, TimeoutError) as exc:
                raise ClusterError(f"no Dask scheduler answered at {self.address} within "
                                   f"{self.connect_timeout_s:g} s ({type(exc).__name__}); start one (`dask "
                                   f"scheduler`) or give no address (and unset {ENV_ADDRESS}) for a local "
                                   "cluster") from None
        elif self.workers > 1:
            with dask.config.set(QUIET):
                self.cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                            dashboard_address=None, env=ONE_THREAD, silence_logs=logging.ERROR)
            self.client = Client(self.cluster)
        if self.client is not None:
            self.name = "dask.distributed"
            services = self.client.scheduler_info().get("services", {})
            self.dashboard = self.client.dashboard_link if "dashboard" in services else ""
            if self.progress:
                print(f"[{self.label}] dask.distributed: {self.n_workers} workers at {self.client.scheduler.address}"
                      + (f", dashboard {self.dashboard}" if self.dashboard else ""), flush=True)
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    @property
    def n_workers(self) -> int:
        if self.client is None:
            return 1
        return len(self.client.scheduler_info().get("workers", {}))

    def submit(self, fn, *args, key: str, retries: int = 1):
        """``fn(*args)`` as a task named ``key``; an argument may be another task's future (its result is passed,
        and the task runs after it; a failed upstream task fails this one, unrun in this process). A key names a
        result on the scheduler, which hands a key it still holds its finished result: a caller's keys are its own
        (the sweep's, a study's and a cohort's carry a run id)."""
        if self.client is not None:
            return self.client.submit(fn, *args, key=key, retries=retries, pure=False)
        return _Lazy(key, fn, args)

    def results(self, futures: list, on_done=None) -> list:
        """Each future's result (or :class:`Failure`), in the order given; ``on_done(key, result)`` as each
        finishes, under a progress bar."""
        out = {}
        bar = tqdm(total=len(futures), desc=self.label, file=sys.stderr, disable=not self.progress,
                   dynamic_ncols=True)

        def finish(key, value):
            out[key] = value
            bar.update()
            if on_done is not None:
                on_done(key, value)

        if self.client is None:
            for f in futures:
                finish(f.key, f.get())
        else:
            for f in as_completed(futures):
                try:
                    finish(f.key, f.result())
                except Exception as exc:  # the task's own error, or an upstream task's
                    finish(f.key, Failure(str(f.key), first_line(exc)))
        bar.close()
        return [out[f.key] for f in futures]

    def map(self, fn, jobs: list, keys: list[str], on_done=None, retries: int = 1) -> list:
        """``fn(job)`` for every job (task ``keys[i]``); results in the jobs' order (see :meth:`results`)."""
        return self.results([self.submit(fn, job, key=k, retries=retries) for job, k in zip(jobs, keys)], on_done)
