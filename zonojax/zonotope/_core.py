"""2-D zonotopes ``Z = <c, G> = {c + G beta : ||beta||_inf <= 1}``.

Every function broadcasts over leading batch dimensions and is safe under ``jit``,
``vmap`` and ``grad``: degenerate (zero-length or parallel) generators give correct
answers and finite gradients.

Shapes: ``center: (..., 2)``, ``generators: (..., 2, n_g)``; units are whatever the
caller uses (metres everywhere in zonojax).
"""

from __future__ import annotations

import operator

import jax
import jax.numpy as jnp
from flax import struct

from zonojax._checks import shaped

# Generators shorter than this (metres) are treated as absent: their normal is undefined.
DEGENERATE_LENGTH = 1e-9


@struct.dataclass
class Zonotope:
    """A batch of 2-D zonotopes.

    Attributes:
      center: ``(..., 2)`` centres.
      generators: ``(..., 2, n_g)`` generator matrices, one generator per column.
    """

    center: jax.Array
    generators: jax.Array

    @property
    def n_generators(self) -> int:
        return self.generators.shape[-1]

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return jnp.broadcast_shapes(self.center.shape[:-1], self.generators.shape[:-2])

    def __getitem__(self, idx) -> Zonotope:
        return Zonotope(self.center[idx], self.generators[idx])


def _check(z: Zonotope) -> None:
    """Static-shape validation of ``z`` (called by every function, never on values)."""
    for name, leaf in (("center", z.center), ("generators", z.generators)):
        if not hasattr(leaf, "shape") or not hasattr(leaf, "ndim"):
            raise TypeError(
                f"Zonotope.{name} must be an array (jax or numpy), got "
                f"{type(leaf).__name__}; build it with jnp.asarray(...)"
            )
    if z.center.ndim < 1 or z.generators.ndim < 2:
        raise ValueError(
            "Zonotope needs center of shape (..., 2) and generators of shape "
            f"(..., 2, n_g) (one generator per column), got center {z.center.shape} and "
            f"generators {z.generators.shape}"
        )
    if z.center.shape[-1] != 2 or z.generators.shape[-2] != 2:
        raise ValueError(
            "zonojax.zonotope works in 2-D: expected center (..., 2) and generators "
            f"(..., 2, n_g), got {z.center.shape} and {z.generators.shape}"
        )


def _as_point(fn: str, name: str, p) -> jax.Array:
    """``p`` as an array of shape ``(..., 2)``; lists, tuples and numpy arrays are
    accepted like ``jnp`` functions accept them, and the shape is checked statically."""
    return shaped(fn, name, p, (2,))


def _at_least_one_generator(z: Zonotope) -> Zonotope:
    """``z``, or for a zonotope without generators (the point ``c``) the same set as
    ``<c, [0]>``, one zero-length generator, so its polygon and rows are defined."""
    if z.n_generators > 0:
        return z
    return Zonotope(z.center, jnp.zeros(z.generators.shape[:-1] + (1,), z.generators.dtype))


def _broadcast(z: Zonotope) -> Zonotope:
    shape = z.batch_shape
    n_g = z.generators.shape[-1]
    return Zonotope(
        jnp.broadcast_to(z.center, shape + (2,)),
        jnp.broadcast_to(z.generators, shape + (2, n_g)),
    )


def minkowski_sum(a: Zonotope, b: Zonotope) -> Zonotope:
    """``<c1, G1> (+) <c2, G2> = <c1 + c2, [G1 G2]>``; generators ``(..., 2, n1 + n2)``."""
    _check(a)
    _check(b)
    shape = jnp.broadcast_shapes(a.batch_shape, b.batch_shape)
    ga = jnp.broadcast_to(a.generators, shape + a.generators.shape[-2:])
    gb = jnp.broadcast_to(b.generators, shape + b.generators.shape[-2:])
    return Zonotope(a.center + b.center, jnp.concatenate([ga, gb], axis=-1))


def linear_map(matrix: jax.Array, z: Zonotope) -> Zonotope:
    """Image ``M Z = <M c, M G>`` under ``matrix: (..., 2, 2)``."""
    _check(z)
    matrix = shaped("linear_map", "matrix", matrix, (2, 2))
    return Zonotope(
        jnp.einsum("...ij,...j->...i", matrix, z.center),
        jnp.einsum("...ij,...jk->...ik", matrix, z.generators),
    )


def translate(z: Zonotope, offset: jax.Array) -> Zonotope:
    """``Z + t`` for ``offset: (..., 2)``."""
    _check(z)
    offset = _as_point("translate", "offset", offset)
    return Zonotope(z.center + offset, z.generators)


def _safe_unit(v: jax.Array, fallback: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Unit vectors along ``v: (..., 2, k)`` columns; ``fallback`` where a column is ~0.

    The double ``where`` keeps the gradient finite for zero columns.
    """
    sq = jnp.sum(v * v, axis=-2, keepdims=True)
    ok = sq > DEGENERATE_LENGTH**2
    norm = jnp.sqrt(jnp.where(ok, sq, 1.0))
    return jnp.where(ok, v / norm, fallback), ok


def halfspaces(z: Zonotope) -> tuple[jax.Array, jax.Array]:
    """Half-space form ``Z = {x : A x <= b}`` (Althoff 2010, Thm 2.1), normalised rows.

    Row ``i`` (``i < n_g``) is the unit normal ``(-G[1, i], G[0, i]) / ||G[:, i]||`` of
    generator ``i``; rows ``n_g .. 2 n_g - 1`` are their negatives. Two more rows (and their
    negatives, kept last) are the direction of the longest generator: for a full-dimensional
    zonotope they are redundant supporting lines, and for a flat one (all generators
    parallel: a segment) they are its end caps, without which the set would be an infinite
    strip. A zero-length generator has no normal; its rows are replaced by the normal of the
    longest generator (also redundant). ``b = A c + |A G| 1`` is the support function in each
    row's direction, so every row is a valid supporting line whatever its direction.

    A zonotope with no generators (``n_g = 0``) is the point ``c``; it is handled as
    ``<c, [0]>`` (one zero-length generator), so its rows are ``+-x`` and ``+-y``.

    Returns:
      ``A: (..., 2 m + 2, 2)`` and ``b: (..., 2 m + 2)`` with ``m = max(n_g, 1)``.
    """
    _check(z)
    z = _at_least_one_generator(_broadcast(z))
    g = z.generators
    sq = jnp.sum(g * g, axis=-2)  # (..., n_g)
    longest = jnp.take_along_axis(g, jnp.argmax(sq, axis=-1)[..., None, None], axis=-1)
    x_axis = jnp.broadcast_to(jnp.array([[1.0], [0.0]], g.dtype), longest.shape)
    cap, _ = _safe_unit(longest, x_axis)  # (..., 2, 1); x-axis if every generator is zero
    cap_normal = jnp.concatenate([-cap[..., 1:2, :], cap[..., 0:1, :]], axis=-2)
    normals = jnp.concatenate([-g[..., 1:2, :], g[..., 0:1, :]], axis=-2)  # (..., 2, n_g)
    normals, _ = _safe_unit(normals, cap_normal)
    dirs = jnp.concatenate([normals, cap], axis=-1)  # (..., 2, n_g + 1)
    dirs = jnp.concatenate([dirs, -dirs], axis=-1)
    a = jnp.swapaxes(dirs, -1, -2)  # (..., 2 n_g + 2, 2)
    b = jnp.einsum("...ij,...j->...i", a, z.center) + jnp.sum(
        jnp.abs(jnp.einsum("...ij,...jk->...ik", a, g)), axis=-1
    )
    return a, b


def margin(z: Zonotope, p: jax.Array) -> jax.Array:
    """``max(A p - b)`` over the normalised half-spaces of :func:`halfspaces`.

    Geometrically: for ``p`` inside ``Z`` this is minus the Euclidean distance from ``p``
    to the boundary of ``Z`` (the facets' lines are at unit-normal distance); it is zero on
    the boundary and positive outside, where it is a lower bound on the distance to ``Z``
    (the largest distance to a facet's supporting line), equal to it where the closest
    point of ``Z`` lies inside a facet rather than at a vertex. For a zonotope without
    generators (the point ``c``) it is ``||p - c||_inf``: 0 at ``c``, positive elsewhere.

    Args:
      z: zonotopes with batch shape ``B1``.
      p: points ``(..., 2)``, broadcast against ``B1``.
    Returns:
      ``(...)`` margins in the units of ``p``.
    """
    _check(z)
    p = _as_point("margin", "p", p)
    a, b = halfspaces(z)
    return jnp.max(jnp.einsum("...ij,...j->...i", a, p) - b, axis=-1)


def contains(z: Zonotope, p: jax.Array, tol: float = 1e-9) -> jax.Array:
    """Whether ``p: (..., 2)`` lies in ``Z`` (within ``tol``); boolean ``(...)``."""
    _check(z)
    p = _as_point("contains", "p", p)
    return margin(z, p) <= tol


def intersects(a: Zonotope, b: Zonotope, tol: float = 1e-9) -> jax.Array:
    """Whether ``a`` and ``b`` intersect (Guibas et al. 2003, Lemma 5.1).

    ``a ∩ b != ∅  <=>  c_a ∈ <c_b, [G_a G_b]>``.
    """
    return contains(minkowski_sum(b, Zonotope(jnp.zeros_like(a.center), a.generators)),
                    a.center, tol)


def vertices(z: Zonotope) -> jax.Array:
    """Counter-clockwise polygon of ``Z``: ``(..., 2 m, 2)`` with ``m = max(n_g, 1)``.

    Generators are flipped into the upper half-plane and sorted by angle; walking
    ``+2 g`` in that order from the lowest corner and then ``-2 g`` traces the boundary.
    Zero-length or parallel generators give repeated vertices (the polygon is the same).
    A zonotope with no generators is the point ``c`` and is handled as ``<c, [0]>``
    (one zero-length generator, as in :func:`halfspaces`): two vertices, both ``c``.
    """
    _check(z)
    z = _at_least_one_generator(_broadcast(z))
    g = z.generators
    flip = (g[..., 1, :] < 0) | ((g[..., 1, :] == 0) & (g[..., 0, :] < 0))
    g = jnp.where(flip[..., None, :], -g, g)
    angle = jnp.arctan2(g[..., 1, :], g[..., 0, :])  # in [0, pi]
    order = jnp.argsort(angle, axis=-1)
    g = jnp.take_along_axis(g, order[..., None, :], axis=-1)
    start = z.center - jnp.sum(g, axis=-1)  # lowest-leftmost corner
    steps = jnp.concatenate([2 * g, -2 * g], axis=-1)  # (..., 2, 2 n_g)
    path = start[..., :, None] + jnp.cumsum(steps, axis=-1)
    path = jnp.concatenate([start[..., :, None], path[..., :-1]], axis=-1)
    return jnp.swapaxes(path, -1, -2)


def area(z: Zonotope) -> jax.Array:
    """Area of ``Z``: ``4 sum_{i<j} |det(g_i, g_j)|`` (closed form); ``(...)``."""
    _check(z)
    g = z.generators
    det = g[..., 0, :, None] * g[..., 1, None, :] - g[..., 1, :, None] * g[..., 0, None, :]
    return 2.0 * jnp.sum(jnp.abs(det), axis=(-1, -2))


def interval_hull(z: Zonotope) -> Zonotope:
    """Smallest axis-aligned box containing ``Z``, as a zonotope with 2 generators."""
    _check(z)
    radius = jnp.sum(jnp.abs(z.generators), axis=-1)  # (..., 2)
    return Zonotope(z.center, radius[..., :, None] * jnp.eye(2, dtype=radius.dtype))


def reduce_order(z: Zonotope, n_keep: int) -> Zonotope:
    """Girard's order reduction to ``n_keep`` generators (an enclosing zonotope).

    The ``n_keep - 2`` generators with the largest ``||g||_1 - ||g||_inf`` are kept; the
    rest are replaced by their interval hull (2 axis-aligned generators).
    ``n_keep`` is static and at least 2; if ``Z`` already has ``<= n_keep`` generators it
    is returned padded with zero generators to exactly ``n_keep``.
    """
    _check(z)
    if isinstance(n_keep, bool):
        raise TypeError(f"reduce_order: n_keep must be a static int >= 2, got {n_keep!r}")
    try:
        n_keep = operator.index(n_keep)
    except TypeError:
        raise TypeError(
            f"reduce_order: n_keep must be a static int >= 2, got {n_keep!r} "
            f"({type(n_keep).__name__})"
        ) from None
    if n_keep < 2:
        raise ValueError(f"reduce_order needs n_keep >= 2, got {n_keep}")
    g = z.generators
    n_g = g.shape[-1]
    if n_g <= n_keep:
        pad = jnp.zeros(g.shape[:-1] + (n_keep - n_g,), g.dtype)
        return Zonotope(z.center, jnp.concatenate([g, pad], axis=-1))
    score = jnp.sum(jnp.abs(g), axis=-2) - jnp.max(jnp.abs(g), axis=-2)
    order = jnp.argsort(-score, axis=-1)
    g = jnp.take_along_axis(g, order[..., None, :], axis=-1)
    kept, rest = g[..., : n_keep - 2], g[..., n_keep - 2 :]
    box = jnp.sum(jnp.abs(rest), axis=-1)[..., :, None] * jnp.eye(2, dtype=g.dtype)
    return Zonotope(z.center, jnp.concatenate([kept, box], axis=-1))
