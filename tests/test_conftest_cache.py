"""The suite's shared compilation cache (``tests/conftest.py``): a fresh folder per session
that reaches the test processes and is removed at the end; a folder set by the user is used
and kept; ``ZONOJAX_TEST_COMPILE_CACHE=0`` turns it off. Each case runs a small inner pytest
session with a copy of the conftest in a subprocess."""

import json
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

CONFTEST = pathlib.Path(__file__).with_name("conftest.py")

PROBE = '''
import json, os, pathlib
import jax

def test_probe():
    folder = os.environ.get("JAX_COMPILATION_CACHE_DIR")
    record = {"env": folder, "config": jax.config.jax_compilation_cache_dir,
              "exists": bool(folder) and os.path.isdir(folder),
              "worker": os.environ.get("PYTEST_XDIST_WORKER")}
    pathlib.Path(os.environ["PROBE_OUT"]).write_text(json.dumps(record))
'''


def _inner_session(tmp_path, extra_env=None, args=()):
    """Run the probe under a copy of the conftest; the probe's record of what it saw."""
    root = tmp_path / "inner"
    root.mkdir()
    shutil.copy(CONFTEST, root / "conftest.py")
    (root / "test_probe.py").write_text(PROBE)
    out = tmp_path / "probe.json"
    env = {k: v for k, v in os.environ.items()
           if k not in ("JAX_COMPILATION_CACHE_DIR", "ZONOJAX_TEST_COMPILE_CACHE",
                        "PYTEST_XDIST_WORKER", "PYTEST_ADDOPTS")}
    env.update({"PROBE_OUT": str(out), "JAX_PLATFORMS": "cpu"}, **(extra_env or {}))
    done = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                           *args, str(root)], cwd=root, env=env, capture_output=True,
                          text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stdout + done.stderr
    return json.loads(out.read_text())


def test_fresh_cache_folder_reaches_the_tests_and_is_removed(tmp_path):
    seen = _inner_session(tmp_path)
    assert seen["env"] and "zonojax-xla-cache-" in os.path.basename(seen["env"])
    assert seen["exists"]
    assert seen["config"] == seen["env"]  # this process imported jax before the hook ran
    assert not os.path.exists(seen["env"])


def test_xdist_workers_inherit_the_controllers_folder(tmp_path):
    pytest.importorskip("xdist")
    seen = _inner_session(tmp_path, args=("-n", "1"))
    assert seen["worker"] == "gw0"
    assert seen["env"] and seen["exists"] and seen["config"] == seen["env"]
    assert not os.path.exists(seen["env"])


def test_a_folder_set_by_the_user_is_used_and_kept(tmp_path):
    mine = tmp_path / "my-cache"
    mine.mkdir()
    seen = _inner_session(tmp_path, {"JAX_COMPILATION_CACHE_DIR": str(mine)})
    assert seen["env"] == str(mine) and seen["config"] == str(mine)
    assert mine.is_dir()


def test_the_cache_can_be_turned_off(tmp_path):
    seen = _inner_session(tmp_path, {"ZONOJAX_TEST_COMPILE_CACHE": "0"})
    assert seen["env"] is None and seen["config"] is None


def test_trace_count_sees_every_retrace(trace_count):
    """The ``trace_count`` fixture the no-recompilation tests use: a repeated call traces
    nothing, a new shape traces once."""
    import jax
    import jax.numpy as jnp

    f = jax.jit(lambda x: x * 2.0 + 1.0)
    x3, x4 = jnp.ones(3), jnp.ones(4)  # (creating them traces too)
    f(x3)
    before = trace_count()
    f(x3)
    assert trace_count() == before
    f(x4)
    assert trace_count() == before + 1
