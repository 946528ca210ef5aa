"""The pinned numerical kernels (omase.reproducible): what `omase design` runs its studies with so that its reports
are the same on every x86-64 machine."""

from __future__ import annotations

import json
import subprocess
import sys

from omase.reproducible import NUMPY_ABOVE_AVX2, OPENBLAS_CORE, PIN_FLAG, has_avx2_fma, pinned_environment

CHILD = """
import json
import numpy._core._multiarray_umath as m
from threadpoolctl import threadpool_info
blas = [i.get("architecture") for i in threadpool_info() if i.get("internal_api") == "openblas"]
above = [f for f in m.__cpu_dispatch__ if f.startswith(("X86_V4", "AVX512"))]  # the kernels numpy may dispatch
print(json.dumps({"avx512": any(m.__cpu_features__[f] for f in above), "avx2": bool(m.__cpu_features__["AVX2"]),
                  "blas": blas}))
"""


def test_cpu_flags_are_read_from_cpuinfo():
    assert has_avx2_fma("processor : 0\nflags : fpu sse2 avx fma avx2 avx512f\n")
    assert not has_avx2_fma("processor : 0\nflags : fpu sse2 avx\n")  # no AVX2: nothing to pin to
    assert not has_avx2_fma("")


def test_a_pinned_process_runs_the_avx2_kernels():
    """In a process started with the pinned environment numpy dispatches no AVX-512 kernel and OpenBLAS runs its
    Haswell (AVX2 + FMA) kernels, whatever this CPU has; a setting the user made is kept."""
    env, note = pinned_environment()
    if not has_avx2_fma():  # not x86-64 with AVX2: the environment is left as it was, and the note says so
        assert PIN_FLAG not in env and "not pinned" in note
        return
    assert env[PIN_FLAG] == "1" and env["NPY_DISABLE_CPU_FEATURES"] == NUMPY_ABOVE_AVX2
    out = json.loads(subprocess.run([sys.executable, "-c", CHILD], env=env, capture_output=True, text=True).stdout)
    assert out["avx2"] and not out["avx512"]
    assert all(b.lower() == OPENBLAS_CORE.lower() for b in out["blas"]) and out["blas"]
    kept, _ = pinned_environment({"OPENBLAS_CORETYPE": "Sandybridge"})
    assert kept["OPENBLAS_CORETYPE"] == "Sandybridge"
