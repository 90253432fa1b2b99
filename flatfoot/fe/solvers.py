"""Sparse symmetric positive-definite factorisation, factorised once and reused for every solve.

Order of preference (``FLATFOOT_SOLVER`` = ``pardiso`` | ``cholmod`` | ``superlu`` forces one):

1. MKL PARDISO through pypardiso (pip only), SPD mode (mtype 2) on the upper triangle, parallel
   nested-dissection ordering and parallel forward/backward substitution; the solve phase is called directly so
   repeated solves skip pypardiso's matrix comparison;
2. CHOLMOD supernodal through scikit-sparse, where it is installed (needs Debian's SuiteSparse);
3. scipy's SuperLU with a symmetric ordering — always available, 10–20× slower to factorise.
"""

from __future__ import annotations

import os
import time
import weakref
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla


@dataclass
class Factor:
    """A factorised SPD matrix: ``solve(b)`` for a vector or a block of columns."""
    name: str
    n: int
    _solve: object = field(repr=False)
    solve_s: float = 0.0  #: wall time spent in solves so far
    n_solves: int = 0

    def solve(self, b: np.ndarray) -> np.ndarray:
        b = np.asarray(b, dtype=float)
        if b.shape[0] != self.n:
            raise ValueError(f"right-hand side has {b.shape[0]} rows, the matrix {self.n}")
        t0 = time.perf_counter()
        x = self._solve(b)
        self.solve_s += time.perf_counter() - t0
        self.n_solves += 1
        return x


def _pardiso(A: sp.csr_matrix) -> Factor:
    import pypardiso  # noqa: PLC0415

    solver = pypardiso.PyPardisoSolver(mtype=2)
    # pypardiso searches sys.prefix for MKL on every new solver (0.5 s each); name the library it found for the rest
    os.environ.setdefault("PYPARDISO_MKL_RT", solver.libmkl._name)
    solver.set_iparm(1, 3)  # parallel (OpenMP) nested dissection: measured 3.7× faster multi-column solves
    # parallel forward/backward substitution (iparm[24] = 1): on the default foot's step matrix (35k DOFs, 2 cores)
    # one solve 21.9 → 7.8 ms, a block of 256 columns 0.86 → 0.51 s, residuals alike (≈ 1e-10)
    solver.set_iparm(24, 1)
    upper = sp.triu(A, format="csr")
    upper.sort_indices()
    try:
        solver.factorize(upper)  # phases 11 + 22 (analysis, numerical factorisation)
    except Exception:
        solver.free_memory(True)  # a failed factorisation (e.g. an indefinite tangent) leaves MKL's memory too
        raise
    solver.remove_stored_factorization()  # keep no copy of A; solves below call phase 33 directly

    def solve(b):
        solver.set_phase(33)
        return solver._call_pardiso(upper, np.asfortranarray(b))

    factor = Factor("pardiso (MKL, SPD)", A.shape[0], solve)
    # MKL keeps the factor in its own memory until told: free it with the Factor (a Newton solve factorises tens of
    # tangents; without this each one's factor stayed, and the default foot's physiological run ran out of memory)
    weakref.finalize(factor, solver.free_memory, True)
    return factor


def _cholmod(A: sp.csr_matrix) -> Factor:
    from sksparse.cholmod import cholesky  # noqa: PLC0415

    factor = cholesky(A.tocsc())
    return Factor("cholmod (supernodal)", A.shape[0], factor)


def _superlu(A: sp.csr_matrix) -> Factor:
    lu = spla.splu(A.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options={"SymmetricMode": True})
    return Factor("superlu (scipy, symmetric mode)", A.shape[0], lu.solve)


BACKENDS = {"pardiso": _pardiso, "cholmod": _cholmod, "superlu": _superlu}


def factorize(A: sp.spmatrix, backend: str | None = None) -> Factor:
    """Factorise the SPD matrix ``A`` with the first backend that works (or the one named)."""
    A = sp.csr_matrix(A)
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"matrix must be square, got {A.shape}")
    wanted = backend or os.environ.get("FLATFOOT_SOLVER", "").strip() or None
    names = [wanted] if wanted else list(BACKENDS)
    if wanted and wanted not in BACKENDS:
        raise ValueError(f"unknown solver '{wanted}'; choose one of {', '.join(BACKENDS)}")
    errors = []
    for name in names:
        try:
            return BACKENDS[name](A)
        except (ImportError, OSError) as err:  # backend not installed here: try the next one
            errors.append(f"{name}: {err}")
    raise RuntimeError("no sparse solver available: " + "; ".join(errors))


def report(factor: Factor | None = None) -> str:
    """One line: the solver in use and the BLAS / threading libraries loaded."""
    from threadpoolctl import threadpool_info  # noqa: PLC0415

    libs = sorted({f"{i.get('internal_api')} {i.get('version') or ''}".strip() + f" ({i.get('num_threads')} threads)"
                   for i in threadpool_info()})
    name = factor.name if factor is not None else "not yet chosen"
    return f"solver: {name}; BLAS/threads: {', '.join(libs) or 'none loaded'}"
