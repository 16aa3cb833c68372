"""Suite-wide set-up.

Each XLA CPU executable a process holds keeps its code in memory maps of its own (about 1 700
for one ESN-MPC solve, see docs/troubleshooting.md), and Linux caps a process at
``vm.max_map_count`` maps (65 530 by default). A pytest-xdist worker that runs a hundred tests
keeps every program it compiled, so without a release it reaches the cap after some 35 solver
programs and the next compilation aborts the worker ("LLVM ERROR: Unable to allocate section
memory"). After each test, drop JAX's compiled programs once the worker holds more than 60 %
of the cap; tests then recompile what they need, nothing else changes.

Compiling is most of the suite's time (tracing, lowering and XLA compiling took 2 080 of the
2 860 s the in-process tests ran, measured with ``jax.monitoring``), and some programs are
compiled more than once: by both xdist workers, again after a release, and in the notebooks'
kernels (tests share notebook settings on purpose, see ``test_sensitivity.py``). The session
therefore shares one persistent XLA compilation cache: a fresh temporary folder, removed at
the end, so every run still compiles every program at least once. Tests choose shapes and
configs that other tests already compile (the MPC tests' 10 pedestrian slots, the heatmap
test's 5 x 5 grid), and the notebooks that share programs with a test module run on its
worker after or before it, not at the same time (``xdist_group`` marks, honoured by
``pytest -n 2 --dist loadgroup`` as in ``.ci/run``; see ``test_notebooks.py``). Set
``JAX_COMPILATION_CACHE_DIR`` to use a folder of your own instead (kept), or
``ZONOJAX_TEST_COMPILE_CACHE=0`` to compile without one.
"""

import os
import shutil
import tempfile

import jax
import pytest

from zonojax.utils import release_compiled_programs_if_near_map_limit

_CACHE_ENV = "JAX_COMPILATION_CACHE_DIR"


def pytest_configure(config):
    if hasattr(config, "workerinput"):  # an xdist worker: inherits the controller's folder
        return
    if os.environ.get("ZONOJAX_TEST_COMPILE_CACHE", "1") == "0" or os.environ.get(_CACHE_ENV):
        return
    folder = tempfile.mkdtemp(prefix="zonojax-xla-cache-")
    config._zonojax_compile_cache = folder
    # the environment reaches the xdist workers and the notebook kernels; this process has
    # imported jax already (it runs the tests without xdist), so it is told directly
    os.environ[_CACHE_ENV] = folder
    jax.config.update("jax_compilation_cache_dir", folder)


def pytest_unconfigure(config):
    folder = getattr(config, "_zonojax_compile_cache", None)
    if folder is not None:
        shutil.rmtree(folder, ignore_errors=True)
        os.environ.pop(_CACHE_ENV, None)


_TRACES = [0]


def _count_trace(name, _duration, **_kw):
    if name == "/jax/core/compile/jaxpr_trace_duration":
        _TRACES[0] += 1


jax.monitoring.register_event_duration_secs_listener(_count_trace)


@pytest.fixture
def trace_count():
    """A function returning how many programs JAX has traced in this process so far (every
    ``jit`` cache miss traces once): equal counts around a call mean it recompiled nothing."""
    return lambda: _TRACES[0]


@pytest.fixture(autouse=True)
def _keep_memory_maps_below_the_limit():
    yield
    release_compiled_programs_if_near_map_limit(fraction=0.6)


# Shared inputs. Session-scoped: each xdist worker builds them once (the demo networks alone
# cost ~20 s of flax initialisation), and tests that only read them share the same arrays.

@pytest.fixture(scope="session")
def demo_nets():
    """``(ppn_params, esn_params)`` of the untrained demo networks
    (``zonojax.mpc.demo_params``): for solver tests that need networks of the planner's
    shapes, not trained ones."""
    from zonojax import mpc

    return mpc.demo_params()


@pytest.fixture(scope="session")
def univ_nets():
    """The shipped networks of the UNIV holdout, ``{"ppn": params, "esn": params}``."""
    from zonojax.models import load_pretrained

    return {"ppn": load_pretrained("ppn", "univ"), "esn": load_pretrained("esn", "univ")}


@pytest.fixture(scope="session")
def example_problem(univ_nets):
    """The sensitivity study's example problem (``zonojax.sensitivity.example_problem``:
    three pedestrians in four slots) with the shipped UNIV networks, as notebook 05 solves
    it."""
    from zonojax import sensitivity

    return sensitivity.example_problem(univ_nets["ppn"], univ_nets["esn"])
