"""Suite-wide fixtures.

Each XLA CPU executable a process holds keeps its code in memory maps of its own (about 1 700
for one ESN-MPC solve, see docs/troubleshooting.md), and Linux caps a process at
``vm.max_map_count`` maps (65 530 by default). A pytest-xdist worker that runs a hundred tests
keeps every program it compiled, so without a release it reaches the cap after some 35 solver
programs and the next compilation aborts the worker ("LLVM ERROR: Unable to allocate section
memory"). After each test, drop JAX's compiled programs once the worker holds more than 60 %
of the cap; tests then recompile what they need, nothing else changes.
"""

import pytest

from zonojax.utils import release_compiled_programs_if_near_map_limit


@pytest.fixture(autouse=True)
def _keep_memory_maps_below_the_limit():
    yield
    release_compiled_programs_if_near_map_limit(fraction=0.6)
