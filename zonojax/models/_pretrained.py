"""Shipped weights: ``zonojax/weights/<net>/<holdout>.msgpack`` (flax msgpack of the
parameter pytree) and ``<holdout>.json`` (the card: config, seed, data file hashes,
metrics, training time). Loading needs no data."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
from flax import serialization

from zonojax.models._networks import init_esn, init_ppn

__all__ = ["WEIGHTS_DIR", "load_card", "load_pretrained", "save_weights", "weights_path"]

WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
NETS = ("ppn", "esn")
HOLDOUTS = ("eth", "hotel", "univ", "zara1", "zara2")


def weights_path(name: str, holdout: str, root: str | Path | None = None) -> Path:
    """``<root>/<name>/<holdout>.msgpack`` (``root`` defaults to the package's weights)."""
    if name not in NETS:
        raise ValueError(f"unknown network {name!r}; expected one of {NETS}")
    if holdout not in HOLDOUTS:
        raise ValueError(f"unknown holdout {holdout!r}; expected one of {HOLDOUTS}")
    return Path(root or WEIGHTS_DIR) / name / f"{holdout}.msgpack"


def _template(name: str):
    # shapes only: no parameters are computed (eager Flax init is slow on a cold start)
    return jax.eval_shape(init_ppn if name == "ppn" else init_esn, jax.random.PRNGKey(0))


def load_pretrained(name: str, holdout: str = "univ", root: str | Path | None = None):
    """Parameters of the shipped ``name`` (``"ppn"`` or ``"esn"``) trained with ``holdout``
    left out; use with ``ppn_predict`` / ``esn_predict``."""
    path = weights_path(name, holdout, root)
    if not path.is_file():
        raise FileNotFoundError(
            f"no weights at {path}; train them with `zonojax train {name} --holdout {holdout}`")
    template = _template(name)
    expected = (f"a flax msgpack of the {name.upper()} parameter tree (as written by "
                f"save_weights / `zonojax train {name}`)")
    try:
        params = serialization.from_bytes(template, path.read_bytes())
    except Exception as err:  # msgpack / flax state-dict errors do not name the file
        raise ValueError(f"load_pretrained: {path} is not {expected}: "
                         f"{type(err).__name__}: {err}") from err
    got = jax.tree_util.tree_leaves_with_path(params)
    want = jax.tree_util.tree_leaves(template)
    bad = [f"{jax.tree_util.keystr(k)} {tuple(jnp.shape(g))} (expected {tuple(w.shape)})"
           for (k, g), w in zip(got, want) if tuple(jnp.shape(g)) != tuple(w.shape)]
    if bad or len(got) != len(want):
        raise ValueError(f"load_pretrained: {path} is not {expected}: parameter shapes differ: "
                         + "; ".join(bad[:3]) + (" ..." if len(bad) > 3 else ""))
    return jax.tree_util.tree_map(jnp.asarray, params)


def load_card(name: str, holdout: str = "univ", root: str | Path | None = None) -> dict:
    """The JSON card next to the weights."""
    path = weights_path(name, holdout, root).with_suffix(".json")
    if not path.is_file():
        raise FileNotFoundError(f"no weight card at {path}")
    return json.loads(path.read_text())


def save_weights(name: str, holdout: str, params, card: dict,
                 root: str | Path | None = None) -> Path:
    """Write ``params`` and ``card``; returns the msgpack path."""
    path = weights_path(name, holdout, root)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(serialization.to_bytes(jax.device_get(params)))
    path.with_suffix(".json").write_text(json.dumps(card, indent=2, sort_keys=True) + "\n")
    return path
