"""The numerical kernels make pins (flatfoot.reproducibility): what they are, and that they reach a process."""

from __future__ import annotations

import json
import os
import platform
import subprocess
import sys
from pathlib import Path

from conftest import make

from flatfoot import reproducibility

PINS = ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE", "MKL_CBWR")


def _avx2_x86() -> bool:
    cpuinfo = Path("/proc/cpuinfo")
    return platform.machine() == "x86_64" and cpuinfo.is_file() and " avx2" in cpuinfo.read_text()


def test_pinned_asks_for_avx2_numpy_haswell_openblas_and_mkl_avx2_on_x86_only():
    fp = {"machine": "x86_64", "cpu": "any", "numpy_dispatch": "X86_V3", "blas_cores": "openblas Haswell, openblas "
          "Haswell", "mkl_cbwr": "AVX2"}
    assert reproducibility.pinned(fp)
    for key, other in (("numpy_dispatch", "X86_V4"), ("numpy_dispatch", "AVX512_SPR"), ("mkl_cbwr", "unset"),
                       ("blas_cores", "openblas Haswell, openblas SkylakeX")):
        assert not reproducibility.pinned({**fp, key: other}), (key, other)
    assert reproducibility.pinned({**fp, "machine": "aarch64", "numpy_dispatch": "ASIMDHP", "mkl_cbwr": "unset"})


def test_make_pins_the_kernels_and_without_the_pins_a_process_reports_its_own():
    run = make("kernels")
    assert run.returncode == 0, run.stderr
    got = json.loads(run.stdout)
    if _avx2_x86():
        assert got["pinned"] is True and got["numpy_dispatch"] in ("X86_V2", "X86_V3"), got
        assert set(got["blas_cores"].split(", ")) == {"openblas Haswell"} and got["mkl_cbwr"] == "AVX2"
    bare = {k: v for k, v in os.environ.items() if k not in PINS and not k.startswith("MAKE")}
    out = subprocess.run([sys.executable, "-m", "flatfoot.cli", "kernels"], capture_output=True, text=True,
                         env=bare, check=True)
    free = json.loads(out.stdout)
    assert free["mkl_cbwr"] == "unset" and free["cpu"] == got["cpu"]
    flags = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").is_file() else ""
    if _avx2_x86() and " avx512f" in flags and " avx512bw" in flags:  # this processor's own kernels are others
        assert free["numpy_dispatch"] not in ("X86_V2", "X86_V3") and free["pinned"] is False
