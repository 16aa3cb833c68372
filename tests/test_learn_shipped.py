"""The shipped fine-tuned ESN weights (``zonojax/weights/finetuned``, ``--weights
finetuned``): every holdout's card keeps its held-out scene out of training (on the real
files' hashes), and the univ weights reproduce their card's validation loss."""

import hashlib
import shlex

import jax
import numpy as np
import pytest

from zonojax import data, learn
from zonojax.models import FINETUNED_DIR, load_card, load_networks, load_pretrained

HOLDOUTS = ("eth", "hotel", "univ", "zara1", "zara2")
DATA = data.resolve_data_dir(None)


def _sha(path):
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.mark.parametrize("holdout", HOLDOUTS)
def test_card_keeps_the_heldout_scene_out_of_training(holdout):
    card = load_card("esn", holdout, weights="finetuned")
    assert card["holdout"] == holdout and card["net"] == "esn-mpc"
    # the card's hashes are the files on disk
    test_files = {f.name: _sha(f) for f in data.split_files(DATA, holdout, "test")}
    assert card["heldout_test_files"] == test_files
    for part in ("train", "val"):
        files = {f.name: _sha(f) for f in data.split_files(DATA, holdout, part)}
        assert card["data_files"][part] == files
        assert not set(files.values()) & set(test_files.values())
        stems = [t.removesuffix(".txt") for t in test_files]
        assert not any(name.startswith(s) for name in files for s in stems)
    # the command that made the weights, and that it wrote this set
    argv = shlex.split(card["command"])
    assert argv[:3] == ["zonojax", "train", "esn-mpc"]
    assert argv[argv.index("--holdout") + 1] == holdout
    assert argv[argv.index("--out") + 1] == "zonojax/weights/finetuned"
    assert card["planner"] == "paper" and card["seed"] == 0
    assert card["val_loss"] < card["val_loss_start"]
    assert (FINETUNED_DIR / "esn" / f"{holdout}.msgpack").is_file()


def test_finetuned_set_uses_the_pretrained_ppn_and_a_changed_esn():
    ft = load_networks("univ", weights="finetuned")
    pre = load_networks("univ")
    def leaves(t):
        return [np.asarray(x) for x in jax.tree_util.tree_leaves(t)]
    assert all(np.array_equal(a, b) for a, b in zip(leaves(ft["ppn"]), leaves(pre["ppn"])))
    assert not all(np.array_equal(a, b) for a, b in zip(leaves(ft["esn"]), leaves(pre["esn"])))


@pytest.mark.slow
@pytest.mark.xdist_group("learn_shipped")  # notebook 07 compiles the same program
def test_shipped_univ_weights_reproduce_their_card_validation_loss():
    """The card's validation (``val_subset`` of univ's validation split, the planner and
    loss of the card) evaluated from the shipped files: the fine-tuned ESN gives the card's
    final loss, the shipped pretrained ESN its starting loss. The two differ by ~0.05 m,
    the tolerance is for another CPU's floating-point sums."""
    card = load_card("esn", "univ", weights="finetuned")
    val = learn.load_planner_samples(DATA, "univ", "val")
    assert len(val.samples) == int(card["val_indices"].split("(")[1].split(",")[0])
    sub = val.samples.take(learn.val_subset(len(val.samples), card["n_val"]))
    cfg = learn.planner_config(card["planner"])
    loss_cfg = learn.LossConfig(**card["config"]["loss"])
    assert abs(card["val_loss_start"] - card["val_loss"]) > 0.02
    with learn.openblas_threads(1):
        ft = learn.evaluate_planner(load_networks("univ", weights="finetuned"), sub, cfg,
                                    loss_cfg, card["config"]["batch_size"])
        pre = learn.evaluate_planner({"ppn": load_pretrained("ppn", "univ"),
                                      "esn": load_pretrained("esn", "univ")}, sub, cfg,
                                     loss_cfg, card["config"]["batch_size"])
    assert abs(ft["loss"] - card["val_loss"]) < 2e-3
    assert abs(pre["loss"] - card["val_loss_start"]) < 2e-3
    last = card["validation"][-1]
    assert abs(ft["n_valid"] - last["n_valid"]) <= 1
