"""Which numerical kernels this process runs: the same inputs give the same bits only on the same kernels.

NumPy, OpenBLAS and MKL pick their kernels at run time by the processor's instruction sets. On a processor with
AVX-512 NumPy's transcendental functions (``exp``, ``log``, ``arccos``, ``arctan2``, ``cbrt``, ``power``…) and
OpenBLAS's dot products give results that differ from those of an AVX2 processor in the last bit. Chapter 2's
placement turns such bits into different ligaments (one strap more or less moves every later figure), so the
Makefile pins every x86-64 processor with AVX2 to the AVX2 kernels (``NPY_DISABLE_CPU_FEATURES``,
``OPENBLAS_CORETYPE``, ``MKL_CBWR``; they take effect only when set before the libraries load). This module
reports what is in force, for the book's first chapter and its ``summary.json``.
"""

from __future__ import annotations

import os
import platform


def numpy_dispatch() -> str:
    """The highest of NumPy's run-time dispatch targets in force ("baseline" if none is)."""
    from numpy._core._multiarray_umath import __cpu_dispatch__, __cpu_features__  # noqa: PLC0415

    on = [t for t in __cpu_dispatch__ if __cpu_features__.get(t)]
    return on[-1] if on else "baseline"


def blas_cores() -> list[str]:
    """The kernel family (``architecture``) of every BLAS library loaded in this process (NumPy's and SciPy's
    OpenBLAS; MKL where loaded), in load order."""
    import numpy  # noqa: F401, PLC0415 — loads NumPy's OpenBLAS
    import scipy.linalg  # noqa: F401, PLC0415 — and SciPy's
    from threadpoolctl import threadpool_info  # noqa: PLC0415

    return [f"{i['internal_api']} {i.get('architecture') or '?'}" for i in threadpool_info()
            if i.get("user_api") == "blas"]


def fingerprint() -> dict[str, str]:
    """The processor, NumPy's dispatch target, the BLAS kernels and MKL's reproducibility branch in force."""
    return {"machine": platform.machine(), "cpu": _cpu_model(), "numpy_dispatch": numpy_dispatch(),
            "blas_cores": ", ".join(blas_cores()) or "none", "mkl_cbwr": os.environ.get("MKL_CBWR", "unset")}


def pinned(fp: dict[str, str] | None = None) -> bool:
    """Whether this process runs the kernels the Makefile pins on x86-64 (true elsewhere, where nothing is
    pinned): NumPy at most its AVX2 target, every OpenBLAS on its Haswell kernels and MKL's AVX2 branch."""
    fp = fp or fingerprint()
    if fp["machine"] not in ("x86_64", "AMD64"):
        return True
    blas = [c for c in fp["blas_cores"].split(", ") if c.startswith("openblas")]
    return (fp["numpy_dispatch"] in ("baseline", "X86_V2", "X86_V3") and all(c == "openblas Haswell" for c in blas)
            and fp["mkl_cbwr"] == "AVX2")


def cpu_models() -> list[str]:
    """The model name of each logical processor (``/proc/cpuinfo``; empty where there is none)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            return [line.split(":", 1)[1].strip() for line in f if line.startswith("model name")]
    except OSError:
        return []


def _cpu_model() -> str:
    names = cpu_models()
    return names[0] if names else (platform.processor() or "unknown")
