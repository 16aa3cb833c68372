"""Social-GAN training and evaluation on ETH/UCY (what ``zonojax train sgan`` and
``zonojax eval sgan`` run): scenes cut into sequences and padded into buckets, the training
loop, best-of-``k`` ADE/FDE, and the weights with their JSON cards. The crowd model itself
(:class:`SGANConfig`, :func:`load_sgan`, :func:`sgan_step`, ...) is also in
:mod:`zonojax.sim.crowds`; see :mod:`zonojax.sim.crowds._sgan` for the architecture.
"""

from zonojax.sim.crowds._sgan import (
    BUCKETS,
    WEIGHTS_DIR,
    SceneBatches,
    SGANConfig,
    SGANParams,
    evaluate,
    load_card,
    load_sequences,
    load_sgan,
    make_losses,
    make_train_step,
    pad_sequences,
    save_sgan,
    scene_sequences,
    sgan_step,
    train,
)

__all__ = [
    "BUCKETS",
    "WEIGHTS_DIR",
    "SGANConfig",
    "SGANParams",
    "SceneBatches",
    "evaluate",
    "load_card",
    "load_sequences",
    "load_sgan",
    "make_losses",
    "make_train_step",
    "pad_sequences",
    "save_sgan",
    "scene_sequences",
    "sgan_step",
    "train",
]
