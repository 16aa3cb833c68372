"""Losses of zonojax.models.losses on hand-made cases with known values."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from zonojax.models import losses as L
from zonojax.zonotope import Zonotope


def _boxes(centers, hx, hy):
    """Axis-aligned boxes of half-widths (hx, hy) as zonotopes with 4 generators (two of
    them zero: the degenerate case the half-space form must handle)."""
    centers = jnp.asarray(centers, jnp.float32)
    g = jnp.array([[hx, 0.0, 0.0, 0.0], [0.0, hy, 0.0, 0.0]], jnp.float32)
    return Zonotope(centers, jnp.broadcast_to(g, centers.shape[:-1] + (2, 4)))


def _straight(step=1.0, n=8):
    return jnp.stack([jnp.arange(1, n + 1, dtype=jnp.float32) * step,
                      jnp.zeros(n, jnp.float32)], -1)


def test_midpoints():
    t = _straight()
    np.testing.assert_allclose(L.midpoints(t)[:, 0], np.arange(1, 8) + 0.5)
    assert L.midpoints(jnp.zeros((3, 5, 8, 2))).shape == (3, 5, 7, 2)


def test_ade_fde_known_values():
    t = _straight()
    mid = L.midpoints(t)
    # every centre off by a (0.3, 0.4) vector -> 0.5 m; the last by (0, 2) -> 2 m
    off = jnp.tile(jnp.array([0.3, 0.4]), (7, 1)).at[-1].set(jnp.array([0.0, 2.0]))
    z = _boxes(mid + off, 0.1, 0.1)
    np.testing.assert_allclose(L.l_ade(z, mid), (6 * 0.5 + 2.0) / 7, rtol=1e-6)
    np.testing.assert_allclose(L.l_fde(z, mid), 2.0, rtol=1e-6)


def test_contain_zero_inside_and_distance_outside():
    mid = L.midpoints(_straight())
    z = _boxes(mid, 0.5, 0.5)
    assert float(L.l_contain(z, mid)) == 0.0
    # shift one midpoint 0.8 m along x: 0.3 m outside the 0.5 m box
    moved = mid.at[3, 0].add(0.8)
    np.testing.assert_allclose(L.l_contain(z, moved), 0.3, rtol=1e-5)
    # diagonal: outside by 0.2 in x and 0.1 in y -> farthest facet line 0.2 away
    moved = mid.at[0].add(jnp.array([0.7, 0.6]))
    np.testing.assert_allclose(L.l_contain(z, moved), 0.2, rtol=1e-5)


def test_prev_nxt_chain():
    # centres 1 m apart on the x axis; the chain midpoints are 0.5 m from each centre
    c = L.midpoints(_straight())  # 1.5, 2.5, ..., 7.5
    # big enough boxes: both losses vanish
    assert float(L.l_prev(_boxes(c, 0.8, 0.1))) == 0.0
    assert float(L.l_nxt(_boxes(c, 0.5, 0.1))) == 0.0
    # half-width 0.25: every next-midpoint is 0.25 m outside (6 of them, the last has none)
    np.testing.assert_allclose(L.l_nxt(_boxes(c, 0.25, 0.1)), 6 * 0.25, rtol=1e-5)
    # prev: c_{-1} = origin, midpoint 0.75 m back from c_0; others 0.5 m back
    np.testing.assert_allclose(L.l_prev(_boxes(c, 0.25, 0.1)), 0.5 + 6 * 0.25, rtol=1e-5)
    # an explicit origin at c_0 - 1 makes the first one like the others
    np.testing.assert_allclose(
        L.l_prev(_boxes(c, 0.25, 0.1), origin=jnp.array([0.5, 0.0])), 7 * 0.25, rtol=1e-5)


def test_generator_length_loss():
    g = jnp.zeros((7, 2, 4)).at[:, 0, 0].set(0.3).at[:, 1, 1].set(0.005).at[:, :, 2].set(
        jnp.array([0.03, 0.04]))
    z = Zonotope(jnp.zeros((7, 2)), g)
    # |0.3 - 0.1| + |0.005 - 0.005| + |0.05 - 0.005| + |0 - 0.005|
    np.testing.assert_allclose(L.l_g(z), 0.2 + 0.0 + 0.045 + 0.005, rtol=1e-5)
    np.testing.assert_allclose(L.l_g(z, d1=0.3, d2=0.0), 0.0 + 0.005 + 0.05 + 0.0, rtol=1e-5)


def test_kl_closed_form():
    rng = np.random.default_rng(0)
    mu = rng.normal(size=(5, 16))
    logvar = rng.normal(size=(5, 16)) * 0.5
    sigma = np.exp(0.5 * logvar)
    # per-dimension KL(N(mu, s^2) || N(0, 1)) = -log s + (s^2 + mu^2) / 2 - 1/2
    ref = np.sum(-np.log(sigma) + 0.5 * (sigma**2 + mu**2) - 0.5, axis=-1)
    np.testing.assert_allclose(L.l_kl(jnp.asarray(mu), jnp.asarray(logvar)), ref, rtol=1e-5)
    assert float(jnp.max(jnp.abs(L.l_kl(jnp.zeros(16), jnp.zeros(16))))) == 0.0


def test_end_loss():
    np.testing.assert_allclose(L.l_end(jnp.array([3.0, 4.0]), jnp.zeros(2)), 5.0)


def test_total_loss_weights_and_mask():
    t = jnp.stack([_straight(), _straight(0.5)])
    mid = L.midpoints(t)
    z = _boxes(mid + 0.2, 0.3, 0.2)
    mu, logvar = jnp.ones((2, 16)) * 0.1, jnp.zeros((2, 16))
    w = L.LossWeights(kl=0.5, ade=2.0, fde=0.0, prev=1.0, nxt=1.0, g=0.1, contain=3.0)
    total = jax.jit(L.total_loss, static_argnums=(4,))
    loss, terms = total(z, t, mu, logvar, w, end_hat=t[:, -1] + 1.0)
    # reference from the terms' closed forms: box half-widths (0.3, 0.2) around centres
    # shifted (0.2, 0.2) from the midpoints; steps 1 m (sample 0) and 0.5 m (sample 1)
    kl = 16 * 0.5 * 0.01  # per sample: sum of mu^2 / 2
    ade = np.hypot(0.2, 0.2)
    # c_{-1} = origin: the first chain midpoint is c_0 / 2, (0.85, 0.1) back from c_0 = (1.7,
    # 0.2) in sample 0 and (0.475, 0.1) back from (0.95, 0.2) in sample 1
    prev = np.array([(0.85 - 0.3) + 6 * (0.5 - 0.3), (0.475 - 0.3) + 0.0])
    nxt = np.array([6 * (0.5 - 0.3), 0.0])
    g = (0.3 - 0.1) + (0.2 - 0.005) + 2 * 0.005
    ref = (0.5 * kl + 2.0 * ade + prev.mean() + nxt.mean() + 0.1 * g + 3.0 * 0.0
           + 1.0 * np.sqrt(2.0))
    np.testing.assert_allclose(loss, ref, rtol=1e-5)
    assert set(terms) == {"kl", "ade", "fde", "prev", "nxt", "g", "contain", "end"}
    # a mask picks samples
    _, t0 = total(z, t, mu, logvar, w, mask=jnp.array([1.0, 0.0]))
    np.testing.assert_allclose(t0["prev"], prev[0], rtol=1e-5)


def test_gradients_finite_at_degenerate_points():
    """Zero distances and zero generators must not give NaN gradients."""
    t = _straight()
    mid = L.midpoints(t)

    def f(center, gens):
        z = Zonotope(center, gens)
        loss, _ = L.total_loss(z[None], t[None], jnp.zeros((1, 16)), jnp.zeros((1, 16)),
                               L.LossWeights(contain=1.0))
        return loss

    grad = jax.jit(jax.grad(f, argnums=(0, 1)))
    for gens in (jnp.zeros((7, 2, 4)), _boxes(mid, 0.3, 0.2).generators):
        gc, gg = grad(mid, gens)
        assert np.all(np.isfinite(gc)) and np.all(np.isfinite(gg))
    # off the minimum, the centre gradient is non-zero
    gc, _ = grad(mid + 0.3, _boxes(mid, 0.3, 0.2).generators)
    assert float(jnp.abs(gc).sum()) > 0


def test_losses_vmap_and_jit_match():
    rng = np.random.default_rng(1)
    c = jnp.asarray(rng.normal(size=(4, 7, 2)), jnp.float32)
    g = jnp.asarray(rng.normal(size=(4, 7, 2, 4)) * 0.2, jnp.float32)
    t = jnp.asarray(rng.normal(size=(4, 8, 2)), jnp.float32)
    mid = L.midpoints(t)

    def both(fn, *extra):
        batched = jax.jit(lambda cc, gg, *e: fn(Zonotope(cc, gg), *e))(c, g, *extra)
        mapped = jax.jit(jax.vmap(lambda cc, gg, *e: fn(Zonotope(cc, gg), *e)))(c, g, *extra)
        np.testing.assert_allclose(batched, mapped, rtol=1e-5, atol=1e-6)

    for fn in (L.l_ade, L.l_fde, L.l_contain):
        both(fn, mid)
    for fn in (L.l_prev, L.l_nxt, L.l_g):
        both(fn)


@pytest.mark.parametrize("n_gen", [4])
def test_contain_matches_brute_force(n_gen):
    """l_contain > 0 exactly for points outside the zonotope polygon (brute force: a point
    is inside iff it is a convex combination of the vertices' LP -- here, via the support
    function over many directions)."""
    rng = np.random.default_rng(2)
    c = rng.normal(size=(200, 2))
    g = rng.normal(size=(200, 2, n_gen)) * 0.5
    p = rng.normal(size=(200, 2)) * 1.5
    val = np.asarray(jax.jit(L.l_contain)(
        Zonotope(jnp.asarray(c)[:, None], jnp.asarray(g)[:, None]), jnp.asarray(p)[:, None]))
    ang = np.linspace(0, 2 * np.pi, 3600, endpoint=False)
    d = np.stack([np.cos(ang), np.sin(ang)], -1)  # (D, 2)
    # outside iff some direction separates: d.(p - c) > sum_j |d.g_j|
    sep = np.einsum("dk,nk->nd", d, p - c) - np.abs(np.einsum("dk,nkj->ndj", d, g)).sum(-1)
    outside = sep.max(-1)
    clear = np.abs(outside) > 1e-3
    assert clear.sum() > 150
    np.testing.assert_array_equal((val > 0)[clear], (outside > 0)[clear])
    # outside, the value (largest facet-line distance) is at most the Euclidean distance
    # (the largest separation over all directions)
    out = clear & (outside > 0)
    assert np.all(val[out] <= outside[out] + 1e-3)


_Z7 = _boxes(jnp.zeros((7, 2)), 0.1, 0.1)


@pytest.mark.parametrize("call, match", [
    (lambda: L.l_ade(_Z7, jnp.ones((3, 1, 2))), r"l_ade: t_mid must have shape \(\.\.\., 7, 2\)"),
    (lambda: L.l_fde(_Z7, jnp.ones((6, 2))), r"l_fde: t_mid must have shape \(\.\.\., 7, 2\)"),
    (lambda: L.l_contain(_Z7, jnp.ones((7, 3))), r"l_contain: t_mid must have shape"),
    (lambda: L.l_ade(_boxes(jnp.zeros((4, 7, 2)), 0.1, 0.1), jnp.ones((3, 7, 2))),
     r"l_ade: t_mid batch shape \(3,\) does not broadcast"),
    (lambda: L.total_loss(_Z7[None], jnp.ones((1, 7, 2)), jnp.zeros((1, 16)),
                          jnp.zeros((1, 16))),
     r"total_loss: future must have shape \(\.\.\., 8, 2\)"),
    (lambda: L.total_loss(_Z7[None], jnp.ones((1, 8, 2)), jnp.zeros((1, 16)),
                          jnp.zeros((1, 15))), r"total_loss: mu and logvar must have the same"),
    (lambda: L.total_loss(_Z7[None], jnp.ones((1, 8, 2)), jnp.zeros((1, 16)),
                          jnp.zeros((1, 16)), end_hat=jnp.zeros((1, 3))), r"total_loss: end_hat"),
    (lambda: L.midpoints(jnp.zeros(8)), r"midpoints: waypoints must have shape \(\.\.\., n, 2\)"),
])
def test_loss_shapes_checked(call, match):
    with pytest.raises(ValueError, match=match):
        call()


def test_loss_weights_checked():
    assert L.LossWeights(contain=2) == L.LossWeights(contain=2.0)
    with pytest.raises(ValueError, match="LossWeights: kl must be a finite number >= 0"):
        L.LossWeights(kl=-1.0)
    with pytest.raises(ValueError, match="LossWeights: ade"):
        L.LossWeights(ade=float("nan"))
    with pytest.raises(TypeError, match="LossWeights: g"):
        L.LossWeights(g="1")
    with pytest.raises(TypeError, match="total_loss: weights must be a LossWeights"):
        L.total_loss(_Z7[None], jnp.ones((1, 8, 2)), jnp.zeros((1, 16)), jnp.zeros((1, 16)),
                     {"kl": 1.0})


def test_loss_weights_may_be_traced():
    # an annealed / swept weight under jit or vmap is an array leaf: not range-checked
    w = jax.jit(lambda beta: L.LossWeights(kl=beta).kl * 2.0)(0.5)
    assert float(w) == 1.0
    assert L.LossWeights(kl=jnp.float32(0.25)).kl == 0.25  # a concrete 0-d array is a number
    with pytest.raises(ValueError, match="kl"):
        L.LossWeights(kl=jnp.float32(-1.0))
