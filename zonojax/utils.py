"""Process-level helpers: the machine a run is on (``machine_info``), and memory maps for long
JAX sessions (notebooks, sweeps, test workers).

Why this exists: on the CPU each compiled XLA program keeps its machine code in memory maps of
its own — about 1 700 for one ESN-MPC ``solve`` at P = 30 with the paper's rows, 2 000 with
``zonojax navigate``'s Definition 1 rows and recovery (jax 0.10.2) — and Linux caps a process at
``vm.max_map_count`` maps (65 530 by default). A process that compiles some 35 distinct solver
programs (other configs, crowd capacities, batch sizes, ``jax.grad``/``jax.jvp`` of them) and
keeps them all reaches the cap, and the next compilation aborts the process with
``LLVM ERROR: Unable to allocate section memory`` (``Fatal Python error: Aborted``).
Dropping JAX's caches (``jax.clear_caches``) frees those maps; programs still needed are
compiled again on their next call. See docs/troubleshooting.md.
"""

from __future__ import annotations

import gc
import os
import platform

import jax

__all__ = [
    "machine_info",
    "memory_map_limit",
    "memory_maps_in_use",
    "release_compiled_programs_if_near_map_limit",
]

_MAPS = "/proc/self/maps"
_LIMIT = "/proc/sys/vm/max_map_count"


def memory_maps_in_use() -> int | None:
    """Number of memory maps this process holds, or ``None`` where the OS does not say
    (anything but Linux)."""
    try:
        with open(_MAPS, "rb") as f:
            return sum(1 for _ in f)
    except OSError:
        return None


def memory_map_limit() -> int | None:
    """The kernel's cap on memory maps per process (``vm.max_map_count``), or ``None`` where
    the OS does not say."""
    try:
        with open(_LIMIT) as f:
            return int(f.read().split()[0])
    except (OSError, ValueError, IndexError):
        return None


def release_compiled_programs_if_near_map_limit(fraction: float = 0.8) -> bool:
    """Drop JAX's compiled programs (``jax.clear_caches()``) once this process holds more than
    ``fraction`` of ``vm.max_map_count`` memory maps; return whether it did.

    Cheap enough to call between jobs of a sweep or after every test: counting the maps
    takes about 0.8 ms per thousand (32 ms at 40 000 on the 2-core CPU). A no-op where the
    OS reports neither number. Programs in use are compiled again on their next call;
    nothing else changes.
    """
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must lie in (0, 1], got {fraction!r}")
    used, limit = memory_maps_in_use(), memory_map_limit()
    if used is None or limit is None or used <= fraction * limit:
        return False
    jax.clear_caches()
    gc.collect()
    return True


def machine_info() -> dict:
    """What a benchmark or evaluation ran on: JAX's platform, device kind and count, the
    CPU count, the Python and JAX versions (recorded in the JSON the CLI and
    ``experiments/`` write)."""
    d = jax.devices()
    return {"platform": d[0].platform, "device": d[0].device_kind, "devices": len(d),
            "cpu_count": os.cpu_count(), "python": platform.python_version(),
            "jax": jax.__version__}
