"""PPN and ESN zonotope networks (DESIGN §4): models, losses (``zonojax.models.losses``),
samples, training, evaluation and the shipped weights."""

from zonojax.models import losses
from zonojax.models._eval import (
    baseline_cv,
    baseline_straight_to_goal,
    evaluate_esn,
    evaluate_ppn,
    trajectory_metrics,
    zonotope_metrics,
)
from zonojax.models._networks import (
    ESN,
    FUTURE_LEN,
    LATENT_DIM,
    MLP,
    N_GENERATORS,
    N_ZONOTOPES,
    OBS_LEN,
    PPN,
    esn_predict,
    init_esn,
    init_ppn,
    observed_velocity,
    ppn_predict,
    sample_latent,
)
from zonojax.models._pretrained import (
    WEIGHTS_DIR,
    load_card,
    load_pretrained,
    save_weights,
    weights_path,
)
from zonojax.models._samples import (
    esn_arrays,
    neighbor_points_ground_truth,
    ppn_arrays,
    predict_neighbors,
)
from zonojax.models._train import TrainConfig, TrainResult, default_config, loss_fn, train
from zonojax.models._workflow import check_subset, evaluate_holdout, train_holdout

__all__ = [
    "ESN",
    "FUTURE_LEN",
    "LATENT_DIM",
    "MLP",
    "N_GENERATORS",
    "N_ZONOTOPES",
    "OBS_LEN",
    "PPN",
    "WEIGHTS_DIR",
    "TrainConfig",
    "TrainResult",
    "baseline_cv",
    "baseline_straight_to_goal",
    "check_subset",
    "default_config",
    "esn_arrays",
    "esn_predict",
    "evaluate_esn",
    "evaluate_holdout",
    "evaluate_ppn",
    "init_esn",
    "init_ppn",
    "load_card",
    "load_pretrained",
    "loss_fn",
    "losses",
    "neighbor_points_ground_truth",
    "observed_velocity",
    "ppn_arrays",
    "ppn_predict",
    "predict_neighbors",
    "sample_latent",
    "save_weights",
    "train",
    "train_holdout",
    "trajectory_metrics",
    "weights_path",
    "zonotope_metrics",
]
