"""Learning through the planner: ESN (and PPN) fine-tuned end to end through ESN-MPC.

Samples put the robot in a real person's place in ETH/UCY windows
(:func:`planner_samples`, :func:`load_planner_samples`); :func:`planner_loss` compares the
ESN-MPC plan with the person's real next steps (Definition 2) plus a clearance hinge, and
is differentiated (w.r.t. ESN, PPN and the cost weights, :func:`cost_params`) through
:func:`zonojax.mpc.solve_implicit`; :func:`train_planner` runs Adam on it. See
docs/learning.md.
"""

from zonojax.learn._loss import (
    TRAINABLE,
    LossAux,
    LossConfig,
    PlannerBatch,
    as_batch,
    cost_params,
    count_statuses,
    planner_loss,
    planner_loss_and_grad,
    sample_loss,
    sample_problems,
)
from zonojax.learn._samples import (
    PlannerSamples,
    SampleSet,
    load_planner_samples,
    planner_samples,
)
from zonojax.learn._threads import limit_openblas_threads, openblas_threads
from zonojax.learn._train import (
    PlannerTrainConfig,
    PlannerTrainResult,
    evaluate_planner,
    train_planner,
)
from zonojax.learn._workflow import (
    DEFAULT_OUT,
    PLANNERS,
    check_holdout_excluded,
    planner_config,
    train_esn_mpc,
    val_subset,
)

__all__ = [
    "DEFAULT_OUT",
    "PLANNERS",
    "TRAINABLE",
    "LossAux",
    "LossConfig",
    "PlannerBatch",
    "PlannerSamples",
    "PlannerTrainConfig",
    "PlannerTrainResult",
    "SampleSet",
    "as_batch",
    "check_holdout_excluded",
    "cost_params",
    "count_statuses",
    "evaluate_planner",
    "limit_openblas_threads",
    "load_planner_samples",
    "openblas_threads",
    "planner_config",
    "planner_loss",
    "planner_loss_and_grad",
    "planner_samples",
    "sample_loss",
    "sample_problems",
    "train_esn_mpc",
    "train_planner",
    "val_subset",
]
