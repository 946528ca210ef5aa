"""The same round-off on every x86-64 machine: numpy and OpenBLAS pinned to their AVX2 code paths.

numpy picks each ufunc's SIMD kernel (exp, log, the complex absolute value, ...) for the CPU it runs on, and
OpenBLAS (``DYNAMIC_ARCH``) its BLAS kernels. The AVX-512 kernels round differently in the last bits from the AVX2
ones, and an optimiser that stops short (an iteration limit, a kink of J) turns those bits into another design:
on an AMD EPYC 9005 (AVX-512) the AFW-like ``omase design`` gave 149 numbers of ``designs.json`` apart from a
machine without AVX-512 and one design no longer verified; with the kernels pinned here it gave the other
machine's reports byte for byte. The pin is the idea of Intel MKL's conditional numerical reproducibility
(``MKL_CBWR=AVX2``): every x86-64 CPU with AVX2 and FMA (Intel since 2013, AMD since 2015) runs the same code.

Both libraries read their settings when they load, so :func:`pinned_environment` gives the environment of a new
process; ``omase design`` runs its studies in one (``--native-simd`` keeps this machine's fastest kernels).
"""

from __future__ import annotations

import os
import platform
from pathlib import Path

PIN_FLAG = "OMASE_PINNED_SIMD"  # set in a process that runs with the pinned kernels
# numpy's names of every feature above AVX2 (x86-64-v3) in its releases 1.22-2.4; a name a release does not know is
# ignored by it, one the CPU does not have as well.
NUMPY_ABOVE_AVX2 = (
    "X86_V4 AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR AVX512_FP16"
)
OPENBLAS_CORE = "Haswell"  # OpenBLAS's AVX2 + FMA kernels


def has_avx2_fma(cpuinfo: str | None = None) -> bool:
    """Whether this x86-64 CPU has AVX2 and FMA (the pinned kernels' instructions), from ``/proc/cpuinfo``."""
    if cpuinfo is None:
        if platform.machine().lower() not in ("x86_64", "amd64"):
            return False
        try:
            cpuinfo = Path("/proc/cpuinfo").read_text()
        except OSError:
            return False
    flags = next((line.split(":", 1)[1].split() for line in cpuinfo.splitlines() if line.startswith("flags")), [])
    return "avx2" in flags and "fma" in flags


def pinned_environment(env: dict[str, str] | None = None) -> tuple[dict[str, str], str]:
    """``(environment, note)``: ``env`` (default: this process's) with numpy and OpenBLAS pinned to their AVX2
    kernels, or unchanged where that cannot be done (not x86-64 with AVX2 and FMA: the note says so). A setting the
    user made (``NPY_DISABLE_CPU_FEATURES``, ``OPENBLAS_CORETYPE``) is kept."""
    env = dict(os.environ if env is None else env)
    if not has_avx2_fma():
        return env, "numerical kernels not pinned (not an x86-64 CPU with AVX2 and FMA): round-off is this machine's"
    env.setdefault("NPY_DISABLE_CPU_FEATURES", NUMPY_ABOVE_AVX2)
    env.setdefault("OPENBLAS_CORETYPE", OPENBLAS_CORE)
    env[PIN_FLAG] = "1"
    return env, "numpy and OpenBLAS pinned to their AVX2 kernels: the same round-off on every x86-64 machine"


def is_pinned() -> bool:
    """Whether this process was started with :func:`pinned_environment`."""
    return os.environ.get(PIN_FLAG) == "1"
