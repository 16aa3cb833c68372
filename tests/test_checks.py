"""The shared argument checks (``zonojax._checks``) that every config and public function
uses: what each accepts, what it returns, and the message naming the owner and argument."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax._checks import (
    broadcastable,
    finite_real,
    real_pair,
    shaped,
    static_bool,
    static_int,
    step_counts,
)


def test_static_int():
    assert static_int("o", "n", np.int64(3), lo=1) == 3
    assert type(static_int("o", "n", jnp.array(3))) is int  # concrete 0-d array
    for bad in (2.0, True, "3", jnp.array(2.0)):
        with pytest.raises(TypeError, match="o: n must be an int"):
            static_int("o", "n", bad)
    with pytest.raises(ValueError, match="o: n must be an int >= 1, got 0"):
        static_int("o", "n", 0, lo=1)


def test_static_bool():
    assert static_bool("o", "flag", np.bool_(True)) is True
    assert static_bool("o", "flag", jnp.array(False)) is False
    for bad in (1, 0, "yes", None):
        with pytest.raises(TypeError, match="o: flag must be a bool"):
            static_bool("o", "flag", bad)


def test_finite_real():
    assert finite_real("o", "x", np.float32(0.5), lo=0.0) == 0.5
    assert finite_real("o", "x", None, optional=True) is None
    with pytest.raises(ValueError, match=r"o: x must be a finite number > 0"):
        finite_real("o", "x", 0.0, lo=0.0, strict=True)
    for bad in (float("nan"), float("inf")):
        with pytest.raises(ValueError, match="o: x must be a finite number"):
            finite_real("o", "x", bad)
    with pytest.raises(TypeError, match="o: x must be a finite number"):
        finite_real("o", "x", "1.0")


def test_real_pair():
    assert real_pair("o", "p", [1, 2]) == (1.0, 2.0)
    assert real_pair("o", "p", jnp.array([0.5, 0.25]), ordered=False) == (0.5, 0.25)
    with pytest.raises(ValueError, match="low <= high"):
        real_pair("o", "p", (2.0, 1.0))
    with pytest.raises(TypeError, match="o: p must be a pair"):
        real_pair("o", "p", (1.0, 2.0, 3.0))
    with pytest.raises(ValueError, match=r"o: p\[1\] must be a finite number"):
        real_pair("o", "p", (0.0, float("nan")))


def test_shaped_reads_static_shapes_also_of_tracers():
    assert shaped("o", "x", [[1.0, 2.0]], (2,)).shape == (1, 2)
    with pytest.raises(ValueError, match=r"o: x must have shape \(\.\.\., 2\), got \(3,\)"):
        shaped("o", "x", np.zeros(3), (2,))
    with pytest.raises(ValueError, match=r"o: x must have shape \(4,\), got \(2, 4\)"):
        shaped("o", "x", np.zeros((2, 4)), (4,), batch=False)
    f = jax.jit(lambda x: shaped("o", "x", x, (None, 2)).sum())
    assert float(f(jnp.ones((3, 5, 2)))) == 30.0
    with pytest.raises(ValueError, match="o: x must have shape"):
        f(jnp.ones((3, 2, 5)))


def test_broadcastable():
    broadcastable("o", "m", (1, 4), (3, 4), "the target")  # against: either way
    broadcastable("o", "m", (3, 1), (1, 4), "the target")
    broadcastable("o", "m", (4,), (3, 4), "the target", onto=True)
    with pytest.raises(ValueError, match=r"o: m shape \(3, 1\) does not broadcast to the "
                                         r"target \(1, 4\)"):
        broadcastable("o", "m", (3, 1), (1, 4), "the target", onto=True)
    with pytest.raises(ValueError, match=r"o: m shape \(2,\) does not broadcast against"):
        broadcastable("o", "m", (2,), (3,), "the target")


def test_step_counts():
    np.testing.assert_array_equal(step_counts("o", "b", [0, 3.0, 7], "counts"), [0, 3, 7])
    assert step_counts("o", "b", np.int64(4), "counts").dtype == np.int32
    for bad in ([-1, 2], [1.5], [np.nan], ["3"], [1 + 0j]):
        with pytest.raises(ValueError, match="o: b must be counts"):
            step_counts("o", "b", bad, "counts")
