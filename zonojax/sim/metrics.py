"""Closed-loop trial metrics and aggregates; see :mod:`zonojax.sim._metrics`."""

from zonojax.sim._metrics import (
    N_STATUS,
    Trajectory,
    TrialMetrics,
    batch_metrics,
    summarize,
    trial_metrics,
)

__all__ = [
    "N_STATUS",
    "Trajectory",
    "TrialMetrics",
    "batch_metrics",
    "summarize",
    "trial_metrics",
]
