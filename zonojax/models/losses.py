"""Zonotope-shaping losses of the paper (§IV-B, DESIGN §5) and the CVAE's KL term.

Notation, per sample: ``Z_i = <c_i, G_i>``, ``i = 0 .. 6``, the 7 predicted zonotopes
(centres ``c: (..., 7, 2)``, generators ``G: (..., 7, 2, 4)``); the ground-truth future
waypoints ``T: (..., 8, 2)`` and their midpoints ``T_mid,i = (T_i + T_{i+1}) / 2``
(:func:`midpoints`). ``A_i x <= b_i`` is the half-space form of ``Z_i``
(:func:`zonojax.zonotope.halfspaces`, unit-normal rows, so violations are in metres);
``max(A_i p - b_i)`` is :func:`zonojax.zonotope.margin`.

Every per-sample loss returns shape ``(...)`` (the batch); :func:`total_loss` averages over
the batch. All are jit/vmap/grad-safe. Shapes are checked (statically): ``t_mid`` must end
in the centres' ``(n, 2)`` (``n = 7`` for the networks' outputs) and ``future`` in ``(n + 1,
2)``, with batch shapes that broadcast against the zonotopes'; ``ValueError`` otherwise.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from zonojax._checks import broadcastable, finite_real
from zonojax.zonotope import Zonotope, margin

D1 = 0.1  # desired length of the first generator (m)
D2 = 0.005  # desired length of the other generators (m)

__all__ = [
    "D1",
    "D2",
    "LossWeights",
    "l_ade",
    "l_contain",
    "l_end",
    "l_fde",
    "l_g",
    "l_kl",
    "l_nxt",
    "l_prev",
    "midpoints",
    "total_loss",
]


def midpoints(waypoints: jax.Array) -> jax.Array:
    """``T_mid,i = (T_i + T_{i+1}) / 2``: ``(..., n, 2) -> (..., n - 1, 2)``, ``n >= 1``
    (numpy in, numpy out)."""
    shape = tuple(jnp.shape(waypoints)) if hasattr(waypoints, "shape") else None
    if shape is None:
        waypoints = jnp.asarray(waypoints)
        shape = waypoints.shape
    if len(shape) < 2 or shape[-1] != 2 or shape[-2] < 1:
        raise ValueError(f"losses.midpoints: waypoints must have shape (..., n, 2) with "
                         f"n >= 1, got {shape}")
    return 0.5 * (waypoints[..., 1:, :] + waypoints[..., :-1, :])


def _zonotope(owner: str, z) -> Zonotope:
    if not isinstance(z, Zonotope):
        raise TypeError(f"losses.{owner}: z must be a zonojax.zonotope.Zonotope, "
                        f"got {type(z).__name__}")
    return z


def _broadcast(owner: str, name: str, shape: tuple, z: Zonotope, k: int) -> None:
    """Raise unless the batch ``shape[:-k]`` broadcasts against ``z``'s batch."""
    broadcastable(f"losses.{owner}", f"{name} batch", shape[:len(shape) - k],
                  z.center.shape[:-2], "the zonotopes' batch")


def _targets(owner: str, z, t_mid, name: str = "t_mid", extra: int = 0):
    """``(z, t_mid)`` checked: ``t_mid (..., n + extra, 2)`` for ``n`` zonotopes per sample."""
    z, t = _zonotope(owner, z), jnp.asarray(t_mid)
    n = z.center.shape[-2]
    want = (n + extra, 2)
    if t.ndim < 2 or tuple(t.shape[-2:]) != want:
        raise ValueError(f"losses.{owner}: {name} must have shape (..., {want[0]}, 2) for "
                         f"zonotopes of centre shape {tuple(z.center.shape)}, got {t.shape}")
    _broadcast(owner, name, t.shape, z, 2)
    return z, jnp.asarray(t)


def _dist(a, b):
    # Euclidean norm with a finite gradient at zero distance.
    sq = jnp.sum((a - b) ** 2, axis=-1)
    ok = sq > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)


def l_ade(z: Zonotope, t_mid: jax.Array) -> jax.Array:
    """``L_ADE = (1/7) sum_i ||T_mid,i - c_i||`` (m); ``t_mid: (..., 7, 2)``."""
    z, t_mid = _targets("l_ade", z, t_mid)
    return jnp.mean(_dist(z.center, t_mid), axis=-1)


def l_fde(z: Zonotope, t_mid: jax.Array) -> jax.Array:
    """``L_FDE = ||T_mid,7 - c_7||`` (m), the last zonotope; ``t_mid: (..., 7, 2)``."""
    z, t_mid = _targets("l_fde", z, t_mid)
    return _dist(z.center[..., -1, :], t_mid[..., -1, :])


def _violation(z: Zonotope, p: jax.Array) -> jax.Array:
    """``ReLU(max_rows(A p - b))`` per zonotope: ``(..., n)``.

    The most violated half-space rather than the sum over rows: the half-space form has
    repeated rows for degenerate generators, which a sum would count twice. With unit
    normals this is the distance outside the farthest facet line (0 inside).
    """
    return jax.nn.relu(margin(z, p))


def l_prev(z: Zonotope, origin: jax.Array | None = None) -> jax.Array:
    """``L_prev = sum_i ReLU(max(A_i c^p_mid,i - b_i))``, ``c^p_mid,i = (c_i + c_{i-1}) / 2``.

    ``c_{-1}`` is the agent's current position (``origin``, default the coordinate origin,
    which is where every zonotope in zonojax is expressed from), so the chain of zonotopes
    starts where the agent stands.
    """
    c = z.center
    if origin is None:
        origin = jnp.zeros(c.shape[:-2] + (2,), c.dtype)
    prev = jnp.concatenate([jnp.broadcast_to(origin[..., None, :], c[..., :1, :].shape),
                            c[..., :-1, :]], axis=-2)
    return jnp.sum(_violation(z, 0.5 * (c + prev)), axis=-1)


def l_nxt(z: Zonotope) -> jax.Array:
    """``L_nxt = sum_{i<6} ReLU(max(A_i c^n_mid,i - b_i))``, ``c^n_mid,i = (c_i + c_{i+1}) / 2``.

    The last zonotope has no next centre and contributes nothing.
    """
    c = z.center
    mid = 0.5 * (c[..., 1:, :] + c[..., :-1, :])
    head = Zonotope(c[..., :-1, :], z.generators[..., :-1, :, :])
    return jnp.sum(_violation(head, mid), axis=-1)


def _lengths(g: jax.Array) -> jax.Array:
    sq = jnp.sum(g * g, axis=-2)
    ok = sq > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, sq, 1.0)), 0.0)


def l_g(z: Zonotope, d1: float = D1, d2: float = D2) -> jax.Array:
    """``L_G = (1/7) sum_i ( | l_i1 - d1 | + sum_{j >= 2} | l_ij - d2 | )`` (m).

    ``l_ij = ||G_i[:, j]||`` is the length of generator ``j`` of zonotope ``i`` (generators
    in the network's output order; the first is the one asked to be ``d1`` long).
    """
    lengths = _lengths(z.generators)  # (..., 7, 4)
    per = jnp.abs(lengths[..., 0] - d1) + jnp.sum(jnp.abs(lengths[..., 1:] - d2), axis=-1)
    return jnp.mean(per, axis=-1)


def l_kl(mu: jax.Array, logvar: jax.Array) -> jax.Array:
    """``L_KL = KL(N(mu, diag sigma^2) || N(0, I)) = -1/2 sum (1 + log sigma^2 - mu^2 - sigma^2)``."""
    return -0.5 * jnp.sum(1.0 + logvar - mu**2 - jnp.exp(logvar), axis=-1)


def l_end(end_hat: jax.Array, end: jax.Array) -> jax.Array:
    """PPN's endpoint loss (PECNet's): ``||end_hat - T_8||`` (m)."""
    return _dist(end_hat, end)


def l_contain(z: Zonotope, t_mid: jax.Array, detach_center: bool = True) -> jax.Array:
    """Ground-truth containment: ``sum_i ReLU(margin(Z_i, T_mid,i))`` (m).

    Not one of the paper's terms (its ``L_prev``/``L_nxt`` concern the predicted centres
    only); zero exactly when every ground-truth midpoint lies in its zonotope. Its weight
    trades zonotope size against coverage (see :class:`LossWeights`). With
    ``detach_center`` (default) its gradient reaches the generators only: covering the
    ground truth is the generators' job, and the centres stay the ADE/FDE fit (a hinge
    pulling the centres towards outliers costs accuracy). ``t_mid: (..., 7, 2)``.
    """
    z, t_mid = _targets("l_contain", z, t_mid)
    if detach_center:
        z = Zonotope(jax.lax.stop_gradient(z.center), z.generators)
    return jnp.sum(jax.nn.relu(margin(z, t_mid)), axis=-1)


@dataclasses.dataclass(frozen=True)
class LossWeights:
    """Weights of ``L = w_kl L_KL + w_ade L_ADE + w_fde L_FDE + w_prev L_prev + w_nxt L_nxt
    + w_g L_G + w_end L_end + w_contain L_contain`` (DESIGN §5: the paper's six are 1).

    ``end`` only applies to PPN (its endpoint head); ``contain`` is zonojax's addition.
    Every field given as a Python/numpy number must be finite and >= 0 (stored as a float);
    array or traced fields (a KL weight annealed or swept under ``jit``/``vmap``) are not
    checked.
    """

    kl: float = 1.0
    ade: float = 1.0
    fde: float = 1.0
    prev: float = 1.0
    nxt: float = 1.0
    g: float = 1.0
    end: float = 1.0
    contain: float = 0.0
    d1: float = D1
    d2: float = D2

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if hasattr(value, "shape") and (value.shape != ()
                                            or isinstance(value, jax.core.Tracer)):
                continue  # traced or batched weights
            value = finite_real("LossWeights", f.name, value, lo=0.0)
            object.__setattr__(self, f.name, value)


def total_loss(z: Zonotope, future: jax.Array, mu: jax.Array, logvar: jax.Array,
               weights: LossWeights = LossWeights(), end_hat: jax.Array | None = None,
               mask: jax.Array | None = None) -> tuple[jax.Array, dict]:
    """Batch-mean weighted loss and its terms.

    Args:
      z: predicted zonotopes, batch ``(B, 7)``.
      future: ``(B, 8, 2)`` ground-truth future waypoints (same frame as ``z``).
      mu, logvar: ``(B, latent)`` posterior parameters.
      weights: :class:`LossWeights`.
      end_hat: ``(B, 2)`` PPN's predicted endpoint, or ``None`` (ESN: no ``L_end``).
      mask: optional ``(B,)`` sample weights (1 = use), e.g. for padded batches.
    Returns:
      ``(loss, terms)`` with ``terms`` a dict of batch means of each (unweighted) term.

    ``ValueError`` for other shapes (e.g. 7 midpoints given for the 8 waypoints), and
    ``TypeError`` unless ``weights`` is a :class:`LossWeights`.
    """
    z, future = _targets("total_loss", z, future, "future", extra=1)
    if not isinstance(weights, LossWeights):
        raise TypeError(f"losses.total_loss: weights must be a LossWeights, "
                        f"got {type(weights).__name__}")
    mu, logvar = jnp.asarray(mu), jnp.asarray(logvar)
    if mu.ndim < 1 or mu.shape != logvar.shape:
        raise ValueError(f"losses.total_loss: mu and logvar must have the same shape (..., "
                         f"latent), got {mu.shape} and {logvar.shape}")
    _broadcast("total_loss", "mu", mu.shape, z, 1)
    if end_hat is not None:
        end_hat = jnp.asarray(end_hat)
        if end_hat.ndim < 1 or end_hat.shape[-1] != 2:
            raise ValueError(f"losses.total_loss: end_hat must have shape (..., 2), "
                             f"got {end_hat.shape}")
        _broadcast("total_loss", "end_hat", end_hat.shape, z, 1)
    if mask is not None:
        mask = jnp.asarray(mask)
        _broadcast("total_loss", "mask", mask.shape, z, 0)
    t_mid = midpoints(future)
    terms = {
        "kl": l_kl(mu, logvar),
        "ade": l_ade(z, t_mid),
        "fde": l_fde(z, t_mid),
        "prev": l_prev(z),
        "nxt": l_nxt(z),
        "g": l_g(z, weights.d1, weights.d2),
        "contain": l_contain(z, t_mid),
    }
    if end_hat is not None:
        terms["end"] = l_end(end_hat, future[..., -1, :])
    if mask is None:
        mask = jnp.ones(t_mid.shape[:-2], t_mid.dtype)
    denom = jnp.maximum(jnp.sum(mask), 1.0)
    means = {k: jnp.sum(v * mask) / denom for k, v in terms.items()}
    loss = sum(getattr(weights, k) * v for k, v in means.items())
    return loss, means
