"""zonojax.utils: the memory-map count and the release of compiled programs."""

import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax import utils

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"),
                                reason="/proc/self/maps and vm.max_map_count are Linux's")


@linux_only
def test_map_count_is_the_line_count_of_proc_self_maps():
    with open("/proc/self/maps") as f:
        direct = len(f.readlines())
    assert abs(utils.memory_maps_in_use() - direct) <= 2  # the open file itself maps nothing
    with open("/proc/sys/vm/max_map_count") as f:
        assert utils.memory_map_limit() == int(f.read())


@linux_only
def test_release_frees_the_maps_of_compiled_programs_and_programs_still_run():
    """A batch of distinct compiled programs adds maps; a release past the threshold drops
    them (fewer maps than before it, by at least half of what the programs added) and the
    functions compute the same values afterwards (they are compiled again)."""
    fns = [jax.jit(lambda x, k=k: jnp.sin(x * (k + 1)) @ jnp.cos(x).T + k) for k in range(12)]
    x = jnp.linspace(0.0, 1.0, 64).reshape(8, 8)
    before = utils.memory_maps_in_use()
    first = [np.asarray(f(x)) for f in fns]
    added = utils.memory_maps_in_use() - before
    assert added > 0
    assert not utils.release_compiled_programs_if_near_map_limit(fraction=1.0)
    held = utils.memory_maps_in_use()
    assert utils.release_compiled_programs_if_near_map_limit(fraction=1e-9)
    assert held - utils.memory_maps_in_use() >= added // 2
    for f, v in zip(fns, first):
        np.testing.assert_array_equal(np.asarray(f(x)), v)


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5])
def test_release_rejects_a_fraction_outside_0_1(bad):
    with pytest.raises(ValueError, match="fraction"):
        utils.release_compiled_programs_if_near_map_limit(fraction=bad)
