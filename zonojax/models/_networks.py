"""PPN and ESN: the paper's zonotope CVAEs (§IV, Table I), MLPs with ReLU.

Reading of Table I (some widths do not add up as printed; this is the consistent choice,
with every hidden width as in the table):

PPN, per pedestrian, coordinates relative to that pedestrian's current position:
  * ``E_ped 16->32->16``: the flattened 8 observed positions.
  * ``E_nxt 2->32->16``: the robot's next displacement (its first planned step).
  * ``F_cond = [E_ped, E_nxt]`` (32).
  * ``E_end 2->8->16``: endpoint (ground truth in training, predicted at test time).
  * ``E_latent 48->8->16->32``: ``[F_cond, E_end(end)]`` -> ``(mu, log sigma^2)`` of a
    16-d latent.
  * ``D_latent 48->32->16->32->2``: ``[F_cond, z]`` -> predicted endpoint.
  * ``P_future 50->32->16->32->70``: ``[F_cond, E_end(end_hat), end_hat]`` (32 + 16 + 2 =
    50) -> 7 zonotopes x (2 centre + 4 x 2 generators).

ESN, the ego agent (robot), coordinates relative to its current position:
  * ``E_goal 2->8->16->2``: goal (destination).
  * ``E_future 16->64->32->16``: the neighbours' 8 points (current position and 7 predicted
    zonotope centres, ego-relative), summed over the neighbours: ``(8, 2)`` -> 16.
  * ``E_nxt 2->64->32->2``: the ego's next displacement.
  * ``F_cond = [E_goal, E_future, E_nxt]`` (2 + 16 + 2 = 20).
  * ``E_traj 16->64->32->16`` (training only): the ego's 8 future positions.
  * ``E_latent 36->8->50->16``: ``[F_cond, E_traj]`` (36) -> ``(mu, log sigma^2)``. The
    table's final 16 is read as the latent size (so ``D_latent``'s 36 = 20 + 16 adds up);
    the last layer therefore has 2 x 16 outputs.
  * ``D_latent 36->128->64->128->70``: ``[F_cond, z]`` -> 7 zonotopes.

Output layout of the 70 numbers, per zonotope ``i``: ``[d_x, d_y, g_1x, g_1y, ..., g_4x,
g_4y]``. The generators are used as they come (metres). The centres are *residuals around
constant velocity, accumulated*: with ``v`` the agent's per-step velocity (PPN: its last
observed displacement ``past[-1] - past[-2]``; ESN: its given next displacement
``ego_next``),

    c_i = (i + 1.5) v + sum_{j <= i} d_j,      i = 0 .. 6,

which is where the midpoint of waypoints ``i`` and ``i + 1`` lies when walking at constant
velocity (waypoint ``k`` at ``(k + 1) v``). PPN's endpoint is likewise ``end_hat = 8 v +
D_latent(...)``. This keeps Table I's layers unchanged; it only fixes what their raw outputs
mean (a better-conditioned target than absolute positions). Centres are relative to the
agent's current position, in metres.

Latent at test time: ``z = 0`` is the prior mean; :func:`sample_latent` draws ``z ~ N(0,
scale^2 I)`` (the authors sampled PPN with ``scale = 1.3``).
"""

from __future__ import annotations

import numbers
from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp
import numpy as np

from zonojax._checks import shaped, static_int
from zonojax.data import OBS_LEN
from zonojax.zonotope import Zonotope

N_ZONOTOPES = 7
N_GENERATORS = 4
# the future a CVAE is trained on: the current position and the next 7, whose 7 step
# midpoints the 7 zonotopes cover; ESN's neighbour points have the same length
FUTURE_LEN = N_ZONOTOPES + 1
LATENT_DIM = 16


class MLP(nn.Module):
    """Dense layers with ReLU between them (none after the last)."""

    features: Sequence[int]

    @nn.compact
    def __call__(self, x):
        for i, f in enumerate(self.features):
            x = nn.Dense(f, name=f"dense_{i}")(x)
            if i < len(self.features) - 1:
                x = nn.relu(x)
        return x


# (i + 1.5) for i = 0..6: constant-velocity midpoint of waypoints i and i + 1, in steps.
_CV_MID_STEPS = jnp.arange(N_ZONOTOPES, dtype=jnp.float32) + 1.5


def _to_zonotopes(raw: jax.Array, velocity: jax.Array) -> Zonotope:
    """``raw (..., 70)``, ``velocity (..., 2)`` -> 7 zonotopes (see the module docstring)."""
    raw = raw.reshape(raw.shape[:-1] + (N_ZONOTOPES, 2 + 2 * N_GENERATORS))
    offsets = jnp.cumsum(raw[..., :2], axis=-2)
    center = _CV_MID_STEPS.astype(raw.dtype)[:, None] * velocity[..., None, :] + offsets
    gens = raw[..., 2:].reshape(raw.shape[:-1] + (N_GENERATORS, 2))
    return Zonotope(center, jnp.swapaxes(gens, -1, -2))


def check_batch(owner: str, arrays: dict, trailing: dict) -> dict:
    """The arrays of ``arrays`` (name -> array-like) as jax arrays, each with the trailing
    shape ``trailing[name]`` (see :func:`zonojax._checks.shaped`) and all with the same
    leading (batch) shape; ``ValueError`` naming ``owner`` and the argument otherwise."""
    out = {k: shaped(owner, k, v, trailing[k]) for k, v in arrays.items()}
    batches = {k: v.shape[:v.ndim - len(trailing[k])] for k, v in out.items()}
    if len(set(batches.values())) > 1:
        got = ", ".join(f"{k} {v.shape}" for k, v in out.items())
        raise ValueError(f"{owner}: the arguments must share their leading (batch) shape, "
                         f"got {got} (batch shapes {list(batches.values())})")
    return out


def observed_velocity(past: jax.Array) -> jax.Array:
    """``(..., 8, 2)`` past -> ``(..., 2)`` last observed displacement (m per 0.4 s step)."""
    past = shaped("models.observed_velocity", "past", past, (OBS_LEN, 2))
    return past[..., -1, :] - past[..., -2, :]


def sample_latent(key: jax.Array, shape: int | tuple[int, ...] = (), scale: float = 1.0,
                  dtype=jnp.float32) -> jax.Array:
    """``z ~ N(0, scale^2 I)`` of shape ``shape + (16,)`` (an int ``n`` means ``(n,)``);
    ``scale = 0`` gives the prior mean."""
    if hasattr(shape, "ndim") and shape.ndim <= 1 and not isinstance(shape, jax.core.Tracer):
        shape = tuple(np.atleast_1d(np.asarray(shape)).tolist())  # concrete array of ints
    if isinstance(shape, numbers.Integral) and not isinstance(shape, bool):
        shape = (shape,)
    if isinstance(shape, (str, bytes)) or not isinstance(shape, Sequence):
        raise TypeError(f"models.sample_latent: shape must be an int or a tuple of ints, "
                        f"got {shape!r}")
    shape = tuple(static_int("models.sample_latent", f"shape[{i}]", s, lo=0)
                  for i, s in enumerate(shape))
    if isinstance(scale, (str, bytes)) or (not isinstance(scale, numbers.Real)
                                           and not hasattr(scale, "dtype")):
        raise TypeError(f"models.sample_latent: scale must be a number, got {scale!r}")
    return scale * jax.random.normal(key, shape + (LATENT_DIM,), dtype)


def _reparameterize(mu, logvar, key):
    return mu + jnp.exp(0.5 * logvar) * jax.random.normal(key, mu.shape, mu.dtype)


class PPN(nn.Module):
    """Pedestrian Prediction Network. Use the pure functions below rather than ``apply``."""

    def setup(self):
        self.E_ped = MLP((32, 16))
        self.E_end = MLP((8, 16))
        self.E_nxt = MLP((32, 16))
        self.E_latent = MLP((8, 16, 2 * LATENT_DIM))
        self.D_latent = MLP((32, 16, 32, 2))
        self.P_future = MLP((32, 16, 32, N_ZONOTOPES * (2 + 2 * N_GENERATORS)))

    def condition(self, past, robot_next):
        flat = past.reshape(past.shape[:-2] + (OBS_LEN * 2,))  # explicit: empty batches too
        return jnp.concatenate([self.E_ped(flat), self.E_nxt(robot_next)], axis=-1)

    def encode(self, cond, end):
        mu, logvar = jnp.split(self.E_latent(jnp.concatenate([cond, self.E_end(end)], -1)), 2, -1)
        return mu, logvar

    def decode_end(self, cond, z, velocity):
        return (N_ZONOTOPES + 1) * velocity + self.D_latent(jnp.concatenate([cond, z], axis=-1))

    def future(self, cond, end_hat, velocity):
        raw = self.P_future(jnp.concatenate([cond, self.E_end(end_hat), end_hat], axis=-1))
        return _to_zonotopes(raw, velocity)

    def __call__(self, past, robot_next, end, key):
        """Training pass: ``(zonotopes, end_hat, mu, logvar)``."""
        cond = self.condition(past, robot_next)
        vel = observed_velocity(past)
        mu, logvar = self.encode(cond, end)
        end_hat = self.decode_end(cond, _reparameterize(mu, logvar, key), vel)
        return self.future(cond, end_hat, vel), end_hat, mu, logvar

    def predict(self, past, robot_next, z):
        cond = self.condition(past, robot_next)
        vel = observed_velocity(past)
        end_hat = self.decode_end(cond, z, vel)
        return self.future(cond, end_hat, vel), end_hat


class ESN(nn.Module):
    """Ego-agent Social Network. Use the pure functions below rather than ``apply``."""

    def setup(self):
        self.E_goal = MLP((8, 16, 2))
        self.E_future = MLP((64, 32, 16))
        self.E_nxt = MLP((64, 32, 2))
        self.E_traj = MLP((64, 32, 16))
        self.E_latent = MLP((8, 50, 2 * LATENT_DIM))
        self.D_latent = MLP((128, 64, 128, N_ZONOTOPES * (2 + 2 * N_GENERATORS)))

    def condition(self, goal, neighbor_points, ego_next):
        flat = neighbor_points.reshape(neighbor_points.shape[:-2] + (FUTURE_LEN * 2,))
        return jnp.concatenate(
            [self.E_goal(goal), self.E_future(flat), self.E_nxt(ego_next)], axis=-1
        )

    def encode(self, cond, future):
        flat = future.reshape(future.shape[:-2] + (FUTURE_LEN * 2,))
        mu, logvar = jnp.split(
            self.E_latent(jnp.concatenate([cond, self.E_traj(flat)], -1)), 2, -1
        )
        return mu, logvar

    def decode(self, cond, z, ego_next):
        return _to_zonotopes(self.D_latent(jnp.concatenate([cond, z], axis=-1)), ego_next)

    def __call__(self, goal, neighbor_points, ego_next, future, key):
        """Training pass: ``(zonotopes, mu, logvar)``."""
        cond = self.condition(goal, neighbor_points, ego_next)
        mu, logvar = self.encode(cond, future)
        return self.decode(cond, _reparameterize(mu, logvar, key), ego_next), mu, logvar

    def predict(self, goal, neighbor_points, ego_next, z):
        return self.decode(self.condition(goal, neighbor_points, ego_next), z, ego_next)


def init_ppn(key: jax.Array):
    """Random PPN parameters (a pytree ``{'params': {...}}``)."""
    k1, k2 = jax.random.split(key)
    return PPN().init(k1, jnp.zeros((1, OBS_LEN, 2)), jnp.zeros((1, 2)), jnp.zeros((1, 2)), k2)


def init_esn(key: jax.Array):
    """Random ESN parameters (a pytree ``{'params': {...}}``)."""
    k1, k2 = jax.random.split(key)
    return ESN().init(
        k1, jnp.zeros((1, 2)), jnp.zeros((1, FUTURE_LEN, 2)), jnp.zeros((1, 2)),
        jnp.zeros((1, FUTURE_LEN, 2)), k2,
    )


def ppn_predict(params, past: jax.Array, robot_next: jax.Array, z: jax.Array):
    """PPN at test time.

    Args:
      params: PPN parameters.
      past: ``(..., 8, 2)`` pedestrian's observed positions relative to its current one (m).
      robot_next: ``(..., 2)`` the robot's next displacement (m).
      z: ``(..., 16)`` latent (zeros = prior mean).
    Returns:
      ``(Zonotope with center (..., 7, 2), generators (..., 7, 2, 4), end_hat (..., 2))``,
      relative to the pedestrian's current position.

    Array-likes are accepted; ``ValueError`` when a trailing shape differs from the above or
    the batch shapes ``...`` differ (an empty batch gives empty outputs).
    """
    a = check_batch("models.ppn_predict", {"past": past, "robot_next": robot_next, "z": z},
                    {"past": (OBS_LEN, 2), "robot_next": (2,), "z": (LATENT_DIM,)})
    return PPN().apply(params, a["past"], a["robot_next"], a["z"], method=PPN.predict)


def esn_predict(params, goal: jax.Array, neighbor_points: jax.Array, ego_next: jax.Array,
                z: jax.Array) -> Zonotope:
    """ESN at test time.

    Args:
      params: ESN parameters.
      goal: ``(..., 2)`` ego goal relative to its current position (m).
      neighbor_points: ``(..., 8, 2)`` sum over neighbours of their current position and 7
        predicted centres, ego-relative (m).
      ego_next: ``(..., 2)`` the ego's next displacement (m).
      z: ``(..., 16)`` latent (zeros = prior mean).
    Returns:
      Zonotope with center ``(..., 7, 2)``, generators ``(..., 7, 2, 4)``, ego-relative.

    Array-likes are accepted; ``ValueError`` when a trailing shape differs from the above or
    the batch shapes ``...`` differ.
    """
    a = check_batch("models.esn_predict", {"goal": goal, "neighbor_points": neighbor_points,
                                    "ego_next": ego_next, "z": z},
                    {"goal": (2,), "neighbor_points": (FUTURE_LEN, 2), "ego_next": (2,),
                     "z": (LATENT_DIM,)})
    return ESN().apply(params, a["goal"], a["neighbor_points"], a["ego_next"], a["z"],
                       method=ESN.predict)
