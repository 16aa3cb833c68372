"""Planners and crowd models by name: what ``zonojax navigate`` and the scripts build."""

from __future__ import annotations

PLANNERS = ("esn_mpc", "esn_mpc_decoupled", "lip_mpc_cv", "social_force_robot")
# the planners that run PPN / ESN, and so depend on the weight set (zonojax.models.WEIGHT_SETS)
NETWORK_PLANNERS = ("esn_mpc", "esn_mpc_decoupled")
BASELINES = ("lip_mpc_cv", "esn_mpc_decoupled", "social_force_robot")
CROWDS = ("sgan", "social_force", "constant_velocity")
# m per planned step added to d (MPCConfig.clearance_growth) in the closed loop: docs/loop.md
CLEARANCE_GROWTH = 0.05
# m added to every predicted pedestrian zonotope (MPCConfig.prediction_inflation): the 95th
# percentile of how far outside PPN's first zonotope the pedestrians stepped, docs/loop.md
PREDICTION_INFLATION = 0.1
# steps (0.4 s each) over which a recovery plan is scored (MPCConfig.recovery_horizon):
# docs/loop.md
RECOVERY_HORIZON = 10
# s: pedestrian k's rows need a further SPEED_INFLATION * (its observed speed)
# (MPCConfig.speed_inflation): docs/loop.md
SPEED_INFLATION = 0.0
# m: a recovery keeps following the previous plan while it is within this much of the best
# candidate (MPCConfig.recovery_hysteresis): docs/loop.md
RECOVERY_HYSTERESIS = 0.0
# a recovery is scored against the pedestrians' constant-velocity extrapolation as well as
# the predicted zonotopes (MPCConfig.recovery_observed): docs/loop.md
RECOVERY_OBSERVED = False


def make_planner(name: str, holdout: str = "univ", capacity: int = 30,
                 ped_penalty: float | None = None, safety_margin: float = 0.0,
                 lanes: int | None = None, safety_distance: float | None = 0.5,
                 clearance_growth: float = CLEARANCE_GROWTH,
                 prediction_inflation: float = PREDICTION_INFLATION,
                 recovery_horizon: int = RECOVERY_HORIZON,
                 speed_inflation: float = SPEED_INFLATION,
                 recovery_hysteresis: float = RECOVERY_HYSTERESIS,
                 weights: str = "pretrained",
                 recovery_observed: bool = RECOVERY_OBSERVED):
    """A planner by name. ``safety_distance`` / ``ped_penalty`` / ``safety_margin`` go to
    ESN-MPC's :class:`zonojax.mpc.MPCConfig`: by default the pedestrian rows keep
    Definition 1's ``d = 0.5`` m between the planned positions and the predicted zonotopes,
    hard (``ped_penalty=None``); ``safety_distance=None`` gives the paper's rows (the
    authors softened them with a penalty of 100). ``lanes``: the coupled ESN-MPC solves
    each step's trials as one work queue of that many lanes (``esn_mpc``'s ``lanes``); the
    other planners have no queue and ignore it. ``weights``: the weight set of the ESN-MPC
    planners' networks (``zonojax.models.load_networks(holdout, weights)``; one of
    ``zonojax.models.WEIGHT_SETS``); their planner is named :func:`planner_label`. The
    planners without networks (LIP-MPC-CV, the social-force robot) ignore it."""
    from zonojax.models import WEIGHT_SETS
    from zonojax.sim.evaluate._mpc import esn_mpc, lip_mpc_cv
    from zonojax.sim.evaluate._planners import social_force_robot

    if weights not in WEIGHT_SETS:
        raise ValueError(f"unknown weights {weights!r}; expected one of {WEIGHT_SETS}")

    if name == "social_force_robot":
        return social_force_robot(capacity=capacity)
    if name == "lip_mpc_cv":
        return lip_mpc_cv(capacity=capacity)
    if name in NETWORK_PLANNERS:
        from zonojax.models import load_networks

        nets = load_networks(holdout, weights)
        ppn, esn = nets["ppn"], nets["esn"]
        cfg = esn_mpc_config(ped_penalty, safety_margin, safety_distance, clearance_growth,
                             prediction_inflation, recovery_horizon, speed_inflation,
                             recovery_hysteresis, recovery_observed)
        coupled = name == "esn_mpc"
        return esn_mpc(ppn, esn, config=cfg, capacity=capacity, coupled=coupled,
                       lanes=lanes if coupled else None, name=planner_label(name, weights))
    raise ValueError(f"unknown planner {name!r}; expected one of {PLANNERS}")


def planner_label(name: str, weights: str | None = "pretrained") -> str:
    """How results name planner ``name`` run with the weight set ``weights``: ``name``
    itself for ``"pretrained"``, ``None`` (no networks) and the planners without networks;
    ``name + "+" + weights`` otherwise (``"esn_mpc+finetuned"``)."""
    if weights in (None, "pretrained") or name not in NETWORK_PLANNERS:
        return name
    return f"{name}+{weights}"


def esn_mpc_config(ped_penalty: float | None = None, safety_margin: float = 0.0,
                   safety_distance: float | None = 0.5,
                   clearance_growth: float = CLEARANCE_GROWTH,
                   prediction_inflation: float = PREDICTION_INFLATION,
                   recovery_horizon: int = RECOVERY_HORIZON,
                   speed_inflation: float = SPEED_INFLATION,
                   recovery_hysteresis: float = RECOVERY_HYSTERESIS,
                   recovery_observed: bool = RECOVERY_OBSERVED):
    """The :class:`zonojax.mpc.MPCConfig` of :func:`make_planner`'s ESN-MPC planners
    (``clearance_growth``, ``prediction_inflation``, ``recovery_horizon``,
    ``speed_inflation``, ``recovery_hysteresis`` and ``recovery_observed`` only with a
    ``safety_distance``)."""
    from zonojax import mpc

    keeps = safety_distance is not None
    return mpc.MPCConfig(ped_penalty=ped_penalty, safety_margin=safety_margin,
                         safety_distance=safety_distance,
                         clearance_growth=clearance_growth if keeps else 0.0,
                         prediction_inflation=prediction_inflation if keeps else 0.0,
                         recovery_horizon=recovery_horizon if keeps else 0,
                         speed_inflation=speed_inflation if keeps else 0.0,
                         recovery_hysteresis=recovery_hysteresis if keeps else 0.0,
                         recovery_observed=bool(recovery_observed) and keeps)


def make_crowd(name: str, holdout: str = "univ"):
    """A :class:`CrowdModel` by name (SGAN with the weights trained without ``holdout``)."""
    from zonojax.sim import crowds
    from zonojax.sim.evaluate._loop import CrowdModel

    if name == "sgan":
        params = crowds.default_params("sgan", holdout=holdout)
    elif name in ("social_force", "constant_velocity"):
        params = crowds.default_params(name)
    else:
        raise ValueError(f"unknown crowd {name!r}; expected one of {CROWDS}")
    return CrowdModel(name, params, crowds.get_model(name).step)
