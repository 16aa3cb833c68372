"""One thread for the OpenBLAS behind jaxlib's CPU LAPACK calls.

``solve_implicit``'s derivative solves its KKT system by a pseudo-inverse, an SVD that jaxlib
runs through SciPy's OpenBLAS; OpenBLAS's own thread pool busy-waits, and on a shared CPU
(other jobs on the cores) that made the batched loss-and-gradient program of
``zonojax.learn`` 19 times slower (2.4 s instead of 0.13 s per batch of 16 on the 2-core
CPU, same results bit for bit; docs/learning.md). ``OPENBLAS_NUM_THREADS=1`` in the
environment does the same before Python starts.
"""

from __future__ import annotations

import contextlib
import ctypes

__all__ = ["limit_openblas_threads", "openblas_threads"]

# (set, get) symbol pairs of the OpenBLAS builds NumPy and SciPy ship, and of plain OpenBLAS
_SYMBOLS = (("scipy_openblas_set_num_threads", "scipy_openblas_get_num_threads"),
            ("scipy_openblas_set_num_threads64_", "scipy_openblas_get_num_threads64_"),
            ("openblas_set_num_threads", "openblas_get_num_threads"),
            ("openblas_set_num_threads64_", "openblas_get_num_threads64_"))


def _loaded_openblas() -> list[str]:
    try:
        with open("/proc/self/maps") as fh:
            paths = {line.split()[-1] for line in fh if "openblas" in line.lower()}
    except OSError:  # not Linux
        return []
    return sorted(p for p in paths if p.startswith("/"))


def _libraries():
    """``[(path, set, get)]`` of every OpenBLAS loaded, after loading jaxlib's LAPACK."""
    import jax
    import jax.numpy as jnp

    with jax.default_device(jax.devices("cpu")[0]):  # loads jaxlib's LAPACK (and its BLAS)
        jnp.linalg.pinv(jnp.eye(2)).block_until_ready()
    out = []
    for path in _loaded_openblas():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for set_name, get_name in _SYMBOLS:
            setter, getter = getattr(lib, set_name, None), getattr(lib, get_name, None)
            if setter is not None:
                out.append((path, setter, getter))
                break
    return out


def limit_openblas_threads(n: int = 1) -> list[str]:
    """Set every OpenBLAS loaded in this process (after loading jaxlib's LAPACK kernels) to
    ``n`` threads; returns the libraries changed (empty where none is found, e.g. not on
    Linux). Process-wide: affects NumPy and SciPy too."""
    done = []
    for path, setter, _ in _libraries():
        setter(ctypes.c_int(int(n)))
        done.append(path)
    return done


@contextlib.contextmanager
def openblas_threads(n: int = 1):
    """:func:`limit_openblas_threads` for the ``with`` block; the previous thread counts
    are restored after it."""
    libs = _libraries()
    before = [None if get is None else int(get()) for _, _, get in libs]
    for _, setter, _ in libs:
        setter(ctypes.c_int(int(n)))
    try:
        yield [p for p, _, _ in libs]
    finally:
        for (_, setter, _), b in zip(libs, before):
            if b is not None:
                setter(ctypes.c_int(b))
