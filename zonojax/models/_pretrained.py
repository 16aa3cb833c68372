"""Shipped weights: ``zonojax/weights/<net>/<holdout>.msgpack`` (flax msgpack of the
parameter pytree) and ``<holdout>.json`` (the card: config, seed, data file hashes,
metrics, training time). Loading needs no data.

Two weight sets (``WEIGHT_SETS``): ``"pretrained"``, the networks trained on their own
(``zonojax train ppn|esn``), under ``zonojax/weights/``; ``"finetuned"``, ESN (and PPN, if
it was trained too) fine-tuned through ESN-MPC by ``zonojax train esn-mpc``, under
``zonojax/weights/finetuned/`` (the ``--out`` root of that command: ``esn/<holdout>.*``,
``ppn/<holdout>.*``). A fine-tuned set without a PPN of its own uses the pretrained PPN."""

from __future__ import annotations

import json
from pathlib import Path

import jax
import jax.numpy as jnp
from flax import serialization

from zonojax.models._networks import init_esn, init_ppn

__all__ = ["FINETUNED_DIR", "WEIGHTS_DIR", "WEIGHT_SETS", "load_card", "load_networks",
           "load_pretrained", "save_weights", "weight_set_root", "weights_path",
           "weights_source"]

WEIGHTS_DIR = Path(__file__).resolve().parent.parent / "weights"
FINETUNED_DIR = WEIGHTS_DIR / "finetuned"
WEIGHT_SETS = ("pretrained", "finetuned")
NETS = ("ppn", "esn")
HOLDOUTS = ("eth", "hotel", "univ", "zara1", "zara2")


def _check_weights(weights) -> str:
    if weights not in WEIGHT_SETS:
        raise ValueError(f"unknown weights {weights!r}; expected one of {WEIGHT_SETS}")
    return weights


def weight_set_root(weights: str = "pretrained") -> Path:
    """The package's folder of the weight set ``weights`` (one of ``WEIGHT_SETS``):
    ``WEIGHTS_DIR`` for ``"pretrained"``, ``FINETUNED_DIR`` (``WEIGHTS_DIR / "finetuned"``)
    for ``"finetuned"``. ``ValueError`` for another name."""
    _check_weights(weights)
    return WEIGHTS_DIR if weights == "pretrained" else FINETUNED_DIR


def weights_path(name: str, holdout: str, root: str | Path | None = None,
                 weights: str = "pretrained") -> Path:
    """``<root>/<name>/<holdout>.msgpack``; ``root`` defaults to the package's folder of
    the weight set ``weights`` (:func:`weight_set_root`), and wins over it when given.
    The path is returned whether or not the file exists (no fallback: see
    :func:`weights_source`)."""
    if name not in NETS:
        raise ValueError(f"unknown network {name!r}; expected one of {NETS}")
    if holdout not in HOLDOUTS:
        raise ValueError(f"unknown holdout {holdout!r}; expected one of {HOLDOUTS}")
    base = weight_set_root(weights)  # checks weights even where root wins
    base = Path(root) if root else base
    return base / name / f"{holdout}.msgpack"


def weights_source(name: str, holdout: str = "univ", weights: str = "pretrained") -> str:
    """The weight set whose ``name`` network :func:`load_pretrained` reads for ``weights``:
    ``weights`` itself, except ``"pretrained"`` for the PPN of a fine-tuned set that has
    none of its own (``ppn/<holdout>.msgpack`` absent under :func:`weight_set_root`)."""
    path = weights_path(name, holdout, weights=weights)  # checks the three names
    if weights == "finetuned" and name == "ppn" and not path.is_file():
        return "pretrained"
    return weights


def _missing(name: str, holdout: str, path: Path, finetuned: bool,
             what: str = "weights") -> FileNotFoundError:
    """The error for an absent file: how to make it (``finetuned``: the package's fine-tuned
    set, whose only file that can be missing is ESN's, as PPN falls back)."""
    if finetuned:
        return FileNotFoundError(
            f"no fine-tuned {name.upper()} {what} at {path}; make them with `zonojax train "
            f"esn-mpc --holdout {holdout} --out {path.parent.parent}` (it writes "
            f"<out>/esn/{holdout}.msgpack + .json)")
    return FileNotFoundError(
        f"no {what} at {path}; train them with `zonojax train {name} --holdout {holdout}`")


def _resolve(name: str, holdout: str, root, weights: str) -> Path:
    """The msgpack :func:`load_pretrained` reads (``root`` wins over ``weights``)."""
    _check_weights(weights)
    if root:
        return weights_path(name, holdout, root)
    return weights_path(name, holdout, weights=weights_source(name, holdout, weights))


def _template(name: str):
    # shapes only: no parameters are computed (eager Flax init is slow on a cold start)
    return jax.eval_shape(init_ppn if name == "ppn" else init_esn, jax.random.PRNGKey(0))


def load_pretrained(name: str, holdout: str = "univ", root: str | Path | None = None,
                    weights: str = "pretrained"):
    """Parameters of the ``name`` network (``"ppn"`` or ``"esn"``) trained with
    ``holdout`` left out; use with ``ppn_predict`` / ``esn_predict``.

    ``weights``: which of the package's weight sets (``WEIGHT_SETS``): ``"pretrained"``
    (``zonojax/weights/<name>/<holdout>.msgpack``) or ``"finetuned"``
    (``zonojax/weights/finetuned/<name>/<holdout>.msgpack``, written by ``zonojax train
    esn-mpc --out zonojax/weights/finetuned``). The fine-tuned set fine-tunes ESN: its PPN
    is the pretrained one unless the set has a PPN of its own (``weights_source`` says
    which). A missing fine-tuned ESN is a ``FileNotFoundError`` naming the path and that
    command. ``root``: read ``<root>/<name>/<holdout>.msgpack`` instead; an explicit
    ``root`` wins over ``weights`` (no fallback there: a missing file is an error).
    ``ValueError`` for an unknown ``weights``, ``name`` or ``holdout``, or a file that is
    not this network's parameter tree.
    """
    path = _resolve(name, holdout, root, weights)
    if not path.is_file():
        raise _missing(name, holdout, path, not root and weights == "finetuned")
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


def load_card(name: str, holdout: str = "univ", root: str | Path | None = None,
              weights: str = "pretrained") -> dict:
    """The JSON card next to the weights :func:`load_pretrained` reads for the same
    arguments (``<holdout>.json`` beside ``<holdout>.msgpack``; a fine-tuned set without
    its own PPN gives the pretrained PPN's card)."""
    path = _resolve(name, holdout, root, weights).with_suffix(".json")
    if not path.is_file():
        if not root and weights == "finetuned":
            raise _missing(name, holdout, path, True, "weight card")
        raise FileNotFoundError(f"no weight card at {path}")
    return json.loads(path.read_text())


def load_networks(holdout: str = "univ", weights: str = "pretrained",
                  root: str | Path | None = None) -> dict:
    """``{"ppn": ..., "esn": ...}``: both networks of ``holdout`` from the weight set
    ``weights`` (or ``root``), as :func:`load_pretrained` reads them (ESN first, so that a
    fine-tuned set without an ESN is reported as such)."""
    esn = load_pretrained("esn", holdout, root, weights)
    return {"ppn": load_pretrained("ppn", holdout, root, weights), "esn": esn}


def save_weights(name: str, holdout: str, params, card: dict,
                 root: str | Path | None = None) -> Path:
    """Write ``params`` and ``card``; returns the msgpack path."""
    path = weights_path(name, holdout, root)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(serialization.to_bytes(jax.device_get(params)))
    path.with_suffix(".json").write_text(json.dumps(card, indent=2, sort_keys=True) + "\n")
    return path
