# %% [markdown]
# # 01 — Zonotopes
#
# A zonotope `Z = <c, G> = {c + G β : ‖β‖∞ ≤ 1}` is the one set representation in zonojax.
# This notebook draws the operations the planner relies on: the Minkowski sum, the half-space
# form (Althoff), the Guibas intersection test and the gradient of `margin` — the quantity the
# MPC constrains.

# %%
import os

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from zonojax import zonotope as zt
from zonojax.viz import draw_zonotopes

SMALL = bool(os.environ.get("ZONOJAX_SMALL"))
a = zt.Zonotope(jnp.array([0.0, 0.0]), jnp.array([[1.0, 0.4, 0.2], [0.0, 0.6, -0.3]]))
b = zt.Zonotope(jnp.array([2.2, 0.8]), jnp.array([[0.5, 0.1], [0.2, 0.7]]))

# %% [markdown]
# ## Minkowski sum and the Guibas test
# `A ∩ B ≠ ∅` exactly when `c_A ∈ <c_B, [G_A G_B]>`: the grey set below is `B ⊕ (−A)`'s
# generators around `c_B`; sliding `B` to the right takes `c_A` out of it.

# %%
fig, axes = plt.subplots(1, 3, figsize=(13, 4))
for ax, dx in zip(axes, [0.0, 0.8, 1.6]):
    bb = zt.translate(b, jnp.array([dx - 0.6, -0.4]))
    grown = zt.minkowski_sum(bb, zt.Zonotope(jnp.zeros(2), a.generators))
    draw_zonotopes(ax, grown, color="tab:gray", alpha=0.15, label="<c_B, [G_A G_B]>")
    draw_zonotopes(ax, a, color="tab:blue", label="A")
    draw_zonotopes(ax, bb, color="tab:green", label="B")
    ax.plot(*a.center, "k+", ms=12)
    ax.set_title(f"intersects: {bool(zt.intersects(a, bb))}")
    ax.set_aspect("equal")
axes[0].legend(fontsize=8)
plt.show()

# %% [markdown]
# ## Half-space form and `margin`
# `halfspaces` returns unit-normal rows, so inside the set `margin(z, p) = max(A p − b)` is minus
# the distance to the boundary. Its gradient (arrows) points to the nearest facet: this is what the
# planner follows to stay inside the ego zonotope and outside the pedestrians'.

# %%
n = 25 if SMALL else 60
xs = np.linspace(-2.2, 2.2, n)
grid = jnp.asarray(np.stack(np.meshgrid(xs, xs), -1))
m = jax.jit(lambda p: zt.margin(a, p))(grid)
grad = jax.vmap(jax.vmap(jax.grad(lambda p: zt.margin(a, p))))(grid)
fig, ax = plt.subplots(figsize=(6, 5))
cs = ax.contourf(xs, xs, np.asarray(m), levels=20, cmap="RdBu_r")
ax.contour(xs, xs, np.asarray(m), levels=[0.0], colors="k")
s = slice(None, None, 3)
ax.quiver(xs[s], xs[s], np.asarray(grad[s, s, 0]), np.asarray(grad[s, s, 1]), scale=30)
fig.colorbar(cs, label="margin [m]")
ax.set_aspect("equal")
ax.set_title("margin(A, p) and its gradient")
plt.show()

# %% [markdown]
# ## Vertices, area and order reduction
# `vertices` gives the counter-clockwise polygon; `reduce_order` (Girard) encloses a zonotope of
# many generators with fewer.

# %%
rng = np.random.default_rng(0)
big = zt.Zonotope(jnp.zeros(2), jnp.asarray(rng.normal(scale=0.3, size=(2, 10)), jnp.float32))
fig, ax = plt.subplots(figsize=(5, 5))
for k, color in [(2, "tab:red"), (4, "tab:orange"), (6, "tab:olive")]:
    draw_zonotopes(ax, zt.reduce_order(big, k), color=color, alpha=0.12, label=f"order {k}")
draw_zonotopes(ax, big, color="tab:blue", alpha=0.5, label="10 generators")
ax.set_aspect("equal")
ax.legend()
plt.show()
print("area: original", float(zt.area(big)),
      {k: round(float(zt.area(zt.reduce_order(big, k))), 3) for k in (2, 4, 6)})
