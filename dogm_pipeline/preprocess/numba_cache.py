"""Whether the pipeline's numba kernels came from the on-disk cache or were compiled.

Every kernel is ``numba.njit(cache=True)``: the first process on a machine compiles a kernel
once per argument types and writes it to the cache; every later process (a Dask worker, the
next run) loads it from there. The cache lives in ``__pycache__`` beside the kernel's module
when that folder is writable, else in numba's user-wide cache folder; ``NUMBA_CACHE_DIR``
(``ClusterConfig.numba_cache_dir`` for Dask workers) puts every kernel under one folder. A
kernel's entry is invalidated when its source file changes (numba compares its modification
time and size).

numba keeps per-kernel counters of cache hits (loaded) and misses (compiled) in the process;
:func:`kernel_cache_counts` reads them for every kernel of the modules loaded so far.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from dataclasses import dataclass

from numba.core.registry import CPUDispatcher

#: the packages whose kernels are counted
PACKAGES: tuple[str, ...] = ("dogm_pipeline", "predictor")


@dataclass(frozen=True, kw_only=True)
class KernelCounts:
    """Signatures of one kernel loaded from the cache and compiled, in this process so far."""

    loaded: int
    compiled: int
    cache_dir: str


def _kernels() -> dict[str, CPUDispatcher]:
    """Every numba kernel of the loaded modules of :data:`PACKAGES`, by ``module.name``."""
    found: dict[str, CPUDispatcher] = {}
    for name, module in list(sys.modules.items()):
        if module is None or name.split(".")[0] not in PACKAGES:
            continue
        for attr, value in list(vars(module).items()):
            if isinstance(value, CPUDispatcher) and value.py_func.__module__ == name:
                found[f"{name}.{attr}"] = value
    return found


def kernel_cache_counts() -> dict[str, KernelCounts]:
    """Cache hits and misses of every kernel loaded so far (cumulative over the process)."""
    out: dict[str, KernelCounts] = {}
    for name, kernel in _kernels().items():
        stats = kernel.stats
        out[name] = KernelCounts(
            loaded=sum(stats.cache_hits.values()),
            compiled=sum(stats.cache_misses.values()),
            cache_dir=str(stats.cache_path),
        )
    return out


def counts_since(
    before: Mapping[str, KernelCounts], after: Mapping[str, KernelCounts]
) -> dict[str, object]:
    """What happened between two :func:`kernel_cache_counts`: kernels used, signatures
    loaded and compiled, the compiled kernels' names and the cache folders."""
    zero = KernelCounts(loaded=0, compiled=0, cache_dir="")
    loaded = compiled = 0
    used: list[str] = []
    names_compiled: list[str] = []
    dirs: set[str] = set()
    for name, now in after.items():
        was = before.get(name, zero)
        dl, dc = now.loaded - was.loaded, now.compiled - was.compiled
        if dl or dc:
            used.append(name)
            dirs.add(now.cache_dir)
        loaded += dl
        compiled += dc
        if dc:
            names_compiled.append(name)
    return {
        "kernels": len(used),
        "loaded_from_cache": loaded,
        "compiled": compiled,
        "compiled_kernels": sorted(names_compiled),
        "cache_dirs": sorted(dirs),
    }
