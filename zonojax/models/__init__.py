"""PPN and ESN zonotope networks (DESIGN §4)."""

from zonojax.models._networks import (
    ESN,
    LATENT_DIM,
    MLP,
    N_GENERATORS,
    N_ZONOTOPES,
    OBS_LEN,
    PPN,
    ESNConfig,
    PPNConfig,
    esn_predict,
    init_esn,
    init_ppn,
    ppn_predict,
)

__all__ = [
    "ESN",
    "LATENT_DIM",
    "MLP",
    "N_GENERATORS",
    "N_ZONOTOPES",
    "OBS_LEN",
    "PPN",
    "ESNConfig",
    "PPNConfig",
    "esn_predict",
    "init_esn",
    "init_ppn",
    "ppn_predict",
]
