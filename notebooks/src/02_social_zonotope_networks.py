# %% [markdown]
# # 02 — Social zonotope networks (PPN and ESN)
#
# PPN predicts each sensed pedestrian's next 3.2 s as 7 zonotopes, conditioned on the robot's
# next step; ESN predicts the robot's own "social" zonotopes from its goal, the summed
# neighbour predictions and its next step. Here we load the shipped UNIV-held-out weights
# (trained without the UNIV scene), predict on UNIV test windows and compare with the ground
# truth the way the paper does: zonotope centres against the midpoints of consecutive
# ground-truth waypoints.

# %%
import os

import jax
import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from zonojax import zonotope as zt
from zonojax.data import load_split
from zonojax.models import esn_predict, load_card, load_pretrained, predict_neighbors
from zonojax.viz import draw_goal, draw_zonotopes

SMALL = bool(os.environ.get("ZONOJAX_SMALL"))
ppn = load_pretrained("ppn", "univ")
esn = load_pretrained("esn", "univ")
windows = load_split(None, "univ", "test").windows.with_neighbors()  # $ZONOJAX_DATA
n = 512 if SMALL else len(windows)
w = windows.take(np.random.default_rng(0).permutation(len(windows))[:n])
print(f"{len(windows)} UNIV test windows with >= 1 neighbour; using {n}")

# %% [markdown]
# ## Predict: PPN for the neighbours, then ESN for the ego (prior-mean latent)

# %%
@jax.jit
def predict(nb_past, nb_mask, goal, ego_next):
    nb_z, nb_points = predict_neighbors(ppn, nb_past, nb_mask, ego_next)
    ego_z = esn_predict(esn, goal, nb_points, ego_next, jnp.zeros(goal.shape[:-1] + (16,)))
    return nb_z, ego_z

nb_z, ego_z = predict(w.neighbors_past, w.neighbors_mask, w.goal, w.next_disp)
mid = 0.5 * (w.future[:, 1:] + w.future[:, :-1])  # T_mid: 7 midpoints
err = np.linalg.norm(np.asarray(ego_z.center) - mid, axis=-1)  # (n, 7)
inside = np.asarray(zt.contains(ego_z, jnp.asarray(mid)))
print(f"ESN ADE {err.mean():.3f} m, FDE {err[:, -1].mean():.3f} m, "
      f"midpoints inside their zonotope {inside.mean():.1%}")
print("shipped card (full test set):", {k: round(v, 3) for k, v in load_card("esn", "univ")["test_metrics"].items()
                                         if isinstance(v, float)})

# %% [markdown]
# ## Error per horizon step (the paper's fig:ADE (a))

# %%
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.boxplot([err[:, i] for i in range(7)], showfliers=False)
ax.plot(range(1, 8), err.mean(0), "o-", label="mean")
ax.set_xlabel("horizon step")
ax.set_ylabel("displacement error [m]")
ax.legend()
plt.show()

# %% [markdown]
# ## Snapshots: ESN zonotopes (cyan), ground truth (red), goal (star), neighbours' PPN zonotopes (green)

# %%
fig, axes = plt.subplots(1, 3, figsize=(14, 4.5))
moving = np.flatnonzero(np.linalg.norm(w.future[:, -1], axis=1) > 2.0)  # walking egos
for ax, i in zip(axes, moving[[0, 10, 20]]):
    draw_zonotopes(ax, ego_z[i], color="tab:cyan", alpha=0.25)
    for k in np.flatnonzero(w.neighbors_mask[i]):
        draw_zonotopes(ax, nb_z[i, k], color="tab:green", alpha=0.08)
        ax.plot(*w.neighbors_past[i, k].T, color="tab:green", lw=1)
    ax.plot(*w.past[i].T, "k.-", label="observed")
    ax.plot(*w.future[i].T, "r.-", label="ground truth")
    g = w.goal[i] if np.linalg.norm(w.goal[i]) < 6 else 6 * w.goal[i] / np.linalg.norm(w.goal[i])
    draw_goal(ax, g)
    ax.set_aspect("equal")
    ax.set_xlim(-5, 5)
    ax.set_ylim(-5, 5)
axes[0].legend(fontsize=8)
plt.show()
