"""The platform fingerprint: what decides the last bits of a flight on this machine.

The same Python, numpy and PyBullet on two x86-64 CPUs may still compute
different last bits: numpy picks float64 kernels by the CPU features it
finds (an AVX-512 machine takes other transcendental and reduction paths
than an AVX2 one, and `NPY_DISABLE_CPU_FEATURES` narrows the choice),
OpenBLAS picks its kernels by CPU core (np.dot, @, norm), and the C
library's libm picks FMA variants of sin, exp, ... the same way. Every log
records this fingerprint (metadata record `platform_fingerprint`), so that
an exact re-fly that fails elsewhere can say whether the platform differs.
"""

from __future__ import annotations

import functools
import os
import platform
import sys
from collections.abc import Mapping
from importlib import metadata
from typing import Any

FINGERPRINT_METADATA = "platform_fingerprint"

# the keys whose values decide float results; the rest describe the machine
NUMERIC_KEYS = (
    "machine",
    "numpy_cpu_features",
    "numpy",
    "blas",
    "blas_core",
    "pybullet",
    "python",
    "libc",
    "glibc_tunables",
)


def _version(dist: str) -> str:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return "absent"


def _numpy_features() -> str:
    """The SIMD extensions numpy dispatches to here: its baseline plus the targets enabled."""
    import numpy

    # numpy 2 keeps its C core in numpy._core, numpy 1 in numpy.core
    core = getattr(numpy, "_core", None) or numpy.core
    umath: Any = core._multiarray_umath
    found: dict[str, bool] = getattr(umath, "__cpu_features__", {})
    baseline = list(getattr(umath, "__cpu_baseline__", []))
    # a dispatch target counts only when the CPU has it and NPY_DISABLE_CPU_FEATURES left it on
    enabled = [t for t in getattr(umath, "__cpu_dispatch__", []) if found.get(t, False)]
    return " ".join(baseline + enabled)


def _blas() -> tuple[str, str]:
    """(library and version, kernel core) of the BLAS numpy calls, as threadpoolctl finds it."""
    import numpy  # noqa: F401  (threadpoolctl lists the libraries already loaded)
    from threadpoolctl import threadpool_info

    for lib in threadpool_info():
        if lib.get("user_api") == "blas":
            name = f"{lib.get('internal_api', '?')} {lib.get('version') or '?'}"
            return name, str(lib.get("architecture") or "unknown")
    return "none found", "unknown"


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


@functools.cache
def platform_fingerprint() -> dict[str, str]:
    """This process's fingerprint as strings (an MCAP metadata record); computed once.

    numpy's dispatch is fixed when numpy is imported, so one value holds for the process.
    """
    import numpy

    blas, core = _blas()
    libc_name, libc_version = platform.libc_ver()
    return {
        "machine": platform.machine(),
        "cpu_model": _cpu_model(),
        "numpy_cpu_features": _numpy_features(),
        "numpy": numpy.__version__,
        "blas": blas,
        "blas_core": core,
        "pybullet": _version("pybullet"),
        "python": f"{platform.python_implementation()} {sys.version.split()[0]}",
        "libc": f"{libc_name} {libc_version}".strip() or "unknown",
        # glibc.cpu.hwcaps can turn off the FMA variants of libm (math.sin, exp, ...)
        "glibc_tunables": os.environ.get("GLIBC_TUNABLES", "") or "none",
    }


def fingerprint_differences(logged: Mapping[str, str], here: Mapping[str, str]) -> list[str]:
    """'key: logged -> here' for each numeric key that differs (empty: the same numerics)."""
    return [
        f"{k}: {logged.get(k, '?')} -> {here.get(k, '?')}"
        for k in NUMERIC_KEYS
        if logged.get(k) != here.get(k)
    ]


__all__ = [
    "FINGERPRINT_METADATA",
    "NUMERIC_KEYS",
    "fingerprint_differences",
    "platform_fingerprint",
]
