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

Output layout of the 70 numbers, per zonotope ``i``: ``[c_x, c_y, g_1x, g_1y, ..., g_4x,
g_4y]``. Centres are absolute (relative to the agent's current position), in metres.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import flax.linen as nn
import jax
import jax.numpy as jnp

from zonojax.zonotope import Zonotope

N_ZONOTOPES = 7
N_GENERATORS = 4
OBS_LEN = 8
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


def _to_zonotopes(raw: jax.Array) -> Zonotope:
    raw = raw.reshape(raw.shape[:-1] + (N_ZONOTOPES, 2 + 2 * N_GENERATORS))
    center = raw[..., :2]
    gens = raw[..., 2:].reshape(raw.shape[:-1] + (N_GENERATORS, 2))
    return Zonotope(center, jnp.swapaxes(gens, -1, -2))


def _reparameterize(mu, logvar, key):
    return mu + jnp.exp(0.5 * logvar) * jax.random.normal(key, mu.shape, mu.dtype)


@dataclasses.dataclass(frozen=True)
class PPNConfig:
    latent_dim: int = LATENT_DIM
    n_zonotopes: int = N_ZONOTOPES
    n_generators: int = N_GENERATORS
    obs_len: int = OBS_LEN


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
        flat = past.reshape(past.shape[:-2] + (-1,))
        return jnp.concatenate([self.E_ped(flat), self.E_nxt(robot_next)], axis=-1)

    def encode(self, cond, end):
        mu, logvar = jnp.split(self.E_latent(jnp.concatenate([cond, self.E_end(end)], -1)), 2, -1)
        return mu, logvar

    def decode_end(self, cond, z):
        return self.D_latent(jnp.concatenate([cond, z], axis=-1))

    def future(self, cond, end_hat):
        raw = self.P_future(jnp.concatenate([cond, self.E_end(end_hat), end_hat], axis=-1))
        return _to_zonotopes(raw)

    def __call__(self, past, robot_next, end, key):
        """Training pass: ``(zonotopes, end_hat, mu, logvar)``."""
        cond = self.condition(past, robot_next)
        mu, logvar = self.encode(cond, end)
        end_hat = self.decode_end(cond, _reparameterize(mu, logvar, key))
        return self.future(cond, end_hat), end_hat, mu, logvar

    def predict(self, past, robot_next, z):
        cond = self.condition(past, robot_next)
        end_hat = self.decode_end(cond, z)
        return self.future(cond, end_hat), end_hat


@dataclasses.dataclass(frozen=True)
class ESNConfig:
    latent_dim: int = LATENT_DIM
    n_zonotopes: int = N_ZONOTOPES
    n_generators: int = N_GENERATORS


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
        flat = neighbor_points.reshape(neighbor_points.shape[:-2] + (-1,))
        return jnp.concatenate(
            [self.E_goal(goal), self.E_future(flat), self.E_nxt(ego_next)], axis=-1
        )

    def encode(self, cond, future):
        flat = future.reshape(future.shape[:-2] + (-1,))
        mu, logvar = jnp.split(
            self.E_latent(jnp.concatenate([cond, self.E_traj(flat)], -1)), 2, -1
        )
        return mu, logvar

    def decode(self, cond, z):
        return _to_zonotopes(self.D_latent(jnp.concatenate([cond, z], axis=-1)))

    def __call__(self, goal, neighbor_points, ego_next, future, key):
        """Training pass: ``(zonotopes, mu, logvar)``."""
        cond = self.condition(goal, neighbor_points, ego_next)
        mu, logvar = self.encode(cond, future)
        return self.decode(cond, _reparameterize(mu, logvar, key)), mu, logvar

    def predict(self, goal, neighbor_points, ego_next, z):
        return self.decode(self.condition(goal, neighbor_points, ego_next), z)


def init_ppn(key: jax.Array):
    """Random PPN parameters (a pytree ``{'params': {...}}``)."""
    k1, k2 = jax.random.split(key)
    return PPN().init(k1, jnp.zeros((1, OBS_LEN, 2)), jnp.zeros((1, 2)), jnp.zeros((1, 2)), k2)


def init_esn(key: jax.Array):
    """Random ESN parameters (a pytree ``{'params': {...}}``)."""
    k1, k2 = jax.random.split(key)
    return ESN().init(
        k1, jnp.zeros((1, 2)), jnp.zeros((1, OBS_LEN, 2)), jnp.zeros((1, 2)),
        jnp.zeros((1, OBS_LEN, 2)), k2,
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
    """
    return PPN().apply(params, past, robot_next, z, method=PPN.predict)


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
    """
    return ESN().apply(params, goal, neighbor_points, ego_next, z, method=ESN.predict)
