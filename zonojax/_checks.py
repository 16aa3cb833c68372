"""Argument checks shared by the sub-packages (plain Python, run at trace time only).

Configs are frozen dataclasses used as static ``jit`` arguments, so their checks are
ordinary Python in ``__post_init__``; array arguments are checked on their static shapes,
which works on tracers too. Every message names the owner and the argument.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import jax
import jax.numpy as jnp
import numpy as np


def _scalar(value):
    """A concrete 0-d numpy/jax array as its Python number (tracers and others unchanged)."""
    if (getattr(value, "shape", None) == () and hasattr(value, "item")
            and not isinstance(value, jax.core.Tracer)):
        return value.item()
    return value


def static_int(owner: str, name: str, value, lo: int | None = None) -> int:
    """``value`` as a Python int (numpy ints and 0-d integer arrays accepted, bools and
    floats not), ``>= lo``."""
    value = _scalar(value)
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{owner}: {name} must be an int"
                        + ("" if lo is None else f" >= {lo}") + f", got {value!r}")
    value = int(value)
    if lo is not None and value < lo:
        raise ValueError(f"{owner}: {name} must be an int >= {lo}, got {value}")
    return value


def static_bool(owner: str, name: str, value) -> bool:
    """``value`` as a Python bool (numpy bools and 0-d bool arrays accepted; ints and strings
    not)."""
    value = _scalar(value)
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{owner}: {name} must be a bool, got {value!r}")
    return bool(value)


def broadcastable(owner: str, name: str, shape: tuple, target: tuple, what: str,
                  onto: bool = False) -> None:
    """Raise ``ValueError`` unless ``shape`` broadcasts against ``target`` (``onto``: to
    exactly ``target``); ``what`` names the target in the message."""
    shape, target = tuple(shape), tuple(target)
    try:
        ok = jnp.broadcast_shapes(shape, target) == target or not onto
    except ValueError:
        ok = False
    if not ok:
        raise ValueError(f"{owner}: {name} shape {shape} does not broadcast "
                         f"{'to' if onto else 'against'} {what} {target}")


def step_counts(owner: str, name: str, value, what: str) -> np.ndarray:
    """Concrete ``value`` (a number or an array) as int32 whole numbers ``>= 0``;
    ``ValueError`` saying ``name`` must be ``what`` otherwise."""
    b = np.asarray(value)
    if not np.issubdtype(b.dtype, np.number) or np.issubdtype(b.dtype, np.complexfloating) \
            or not np.all(np.isfinite(b) & (b >= 0) & (b == np.round(b))):
        raise ValueError(f"{owner}: {name} must be {what}, got {value!r}")
    return b.astype(np.int32)


def finite_real(owner: str, name: str, value, lo: float | None = None,
                strict: bool = False, optional: bool = False) -> float | None:
    """``value`` as a finite Python float, ``> lo`` (``strict``) or ``>= lo``; ``None``
    passes when ``optional``."""
    if value is None and optional:
        return None
    value = _scalar(value)
    what = ("None or " if optional else "") + "a finite number" + (
        "" if lo is None else f" {'>' if strict else '>='} {lo}")
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{owner}: {name} must be {what}, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or (lo is not None and not (value > lo if strict
                                                              else value >= lo)):
        raise ValueError(f"{owner}: {name} must be {what}, got {value!r}")
    return value


def real_pair(owner: str, name: str, value, ordered: bool = True) -> tuple[float, float]:
    """``value`` as a tuple of two finite floats (``low <= high`` when ``ordered``); a
    concrete 1-D numpy/jax array of two numbers is accepted like a tuple."""
    if hasattr(value, "shape") and not isinstance(value, jax.core.Tracer):
        value = tuple(np.asarray(value).tolist()) if np.ndim(value) == 1 else value
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
        raise TypeError(f"{owner}: {name} must be a pair of numbers (low, high), got {value!r}")
    lo, hi = (finite_real(owner, f"{name}[{i}]", v) for i, v in enumerate(value))
    if ordered and not lo <= hi:
        raise ValueError(f"{owner}: {name} must be (low, high) with low <= high, got {value!r}")
    return lo, hi


def shaped(owner: str, name: str, x, trailing: tuple[int | None, ...],
           batch: bool = True) -> jax.Array:
    """``x`` as a jax array whose last axes are ``trailing`` (``None``: any length), with
    any leading axes when ``batch``, none otherwise. Lists, tuples, numpy arrays and
    tracers are accepted; only the static shape is read."""
    if not hasattr(x, "shape"):  # lists/tuples (of numbers or tracers) become arrays first
        x = jnp.asarray(x)
    shape = tuple(x.shape)
    k = len(trailing)
    ok = len(shape) >= k if batch else len(shape) == k
    ok = ok and all(t is None or s == t for s, t in zip(shape[len(shape) - k:], trailing))
    if not ok:
        want = ", ".join("n" if t is None else str(t) for t in trailing)
        want = f"(..., {want})" if batch else f"({want}{',' if k == 1 else ''})"
        raise ValueError(f"{owner}: {name} must have shape {want}, got {shape}")
    return jnp.asarray(x)
