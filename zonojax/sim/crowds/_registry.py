"""Crowd models by name, and one ``step`` that dispatches on the parameters' type."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

from zonojax.sim.crowds import _replay, _sgan, _simple


class CrowdModelType(NamedTuple):
    """A kind of crowd model in the registry: its ``step(params, state, robot_history (8, 2),
    key) -> state``, the type of its parameters and whether it reacts to the robot. (The
    closed loop takes a :class:`zonojax.sim.evaluate.CrowdModel`: one of these with its
    parameters.)"""

    name: str
    params_type: type
    step: Callable
    reactive: bool


_MODELS: dict[str, CrowdModelType] = {}


def register_model(model: CrowdModelType) -> None:
    """Add (or replace) ``model``, a :class:`CrowdModelType` ``(name, params_type, step,
    reactive)``, under ``model.name``."""
    owner = "crowds.register_model"
    if not isinstance(model, CrowdModelType):
        raise TypeError(f"{owner}: model must be a CrowdModelType(name, params_type, step, "
                        f"reactive), got {model!r}")
    if not isinstance(model.name, str) or not model.name:
        raise TypeError(f"{owner}: model.name must be a non-empty str, got {model.name!r}")
    if not isinstance(model.params_type, type):
        raise TypeError(f"{owner}: model.params_type must be a class, got "
                        f"{model.params_type!r}")
    if not callable(model.step):
        raise TypeError(f"{owner}: model.step must be callable, got {model.step!r}")
    _MODELS[model.name] = model


register_model(CrowdModelType("constant_velocity", _simple.ConstantVelocityParams,
                          _simple.constant_velocity_step, False))
register_model(CrowdModelType("social_force", _simple.SocialForceParams,
                          _simple.social_force_step, True))
register_model(CrowdModelType("replay", _replay.ReplayParams, _replay.replay_step, False))
register_model(CrowdModelType("sgan", _sgan.SGANParams, _sgan.sgan_step, True))


def model_names() -> tuple[str, ...]:
    return tuple(_MODELS)


def get_model(name: str) -> CrowdModelType:
    """The model called ``name`` (one of :func:`model_names`)."""
    try:
        return _MODELS[name]
    except KeyError:
        raise ValueError(f"unknown crowd model {name!r}; expected one of {model_names()}")


def default_params(name: str, **kwargs) -> Any:
    """Default parameters of ``name``: ``constant_velocity`` and ``social_force`` take their
    config fields as keyword arguments; ``sgan`` loads shipped weights
    (``holdout="univ"``); ``replay`` needs a scene: use :func:`init_replay`."""
    if name == "replay":
        raise ValueError("replay parameters come from a scene: use init_replay(scene, start, "
                         "horizon, max_agents)")
    if name == "sgan":
        return _sgan.load_sgan(**kwargs)
    params = get_model(name).params_type(**kwargs)
    check = getattr(params, "check_values", None)
    return params if check is None else check()


def step(params, state, robot_history, key):
    """One 0.4 s crowd step of whichever model ``params`` belong to (pure; jit/vmap it).

    Args:
      params: a model's parameters (e.g. ``default_params("social_force")``).
      state: :class:`CrowdState` of one scene (``N`` slots).
      robot_history: ``(8, 2)`` m, the robot's last 8 world positions, oldest first.
      key: a PRNG key (used by stochastic models).
    """
    for m in _MODELS.values():
        if isinstance(params, m.params_type):
            return m.step(params, state, robot_history, key)
    raise TypeError(f"no crowd model takes parameters of type {type(params).__name__}")
