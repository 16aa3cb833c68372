# %% [markdown]
# # 05 — Gradient sensitivity of ESN-MPC
#
# Because the whole planner — PPN, ESN, the zonotope constraints and the augmented-Lagrangian
# solver — is JAX, a plan can be differentiated with respect to anything that went into it.
# Here: how the **first planned step** `u0 = (u_f, u_Δθ)` and the **predicted clearance** (how far
# the nearest predicted pedestrian centre lies outside the robot's Minkowski-summed zonotope)
# respond to (a) moving a pedestrian, (b) the goal, (c) each network module. Derivatives are
# forward-mode through the solver's iterations, checked against finite differences (re-solving
# with perturbed inputs). The full study, with the cost weights W1/W2 through the KKT system, is
# `python experiments/sensitivity.py`.

# %%
import os

import jax.numpy as jnp
import matplotlib.pyplot as plt
import numpy as np

from zonojax import mpc
from zonojax import sensitivity as sens
from zonojax.models import load_pretrained
from zonojax.viz import draw_goal, draw_zonotopes

SMALL = bool(os.environ.get("ZONOJAX_SMALL"))
cfg = mpc.MPCConfig()
problem = sens.example_problem(load_pretrained("ppn", "univ"), load_pretrained("esn", "univ"))
sol = mpc.solve(problem, cfg)
print("status:", mpc.STATUS_NAMES[int(sol.status)], " u0 =", np.round(np.asarray(sol.u[0]), 4))

# %% [markdown]
# ## (b) The goal: Jacobian vs finite differences

# %%
jac = np.asarray(sens.goal_sensitivity(problem, cfg))


def flat(p):
    o = sens.outputs(p, cfg)
    return np.concatenate([np.asarray(o.u0), [float(o.clearance)]])


fd = sens.finite_difference(lambda g: flat(problem.replace(goal=jnp.asarray(g, jnp.float32))),
                            np.asarray(problem.goal), 1e-2)
for name, a, b in zip(["u_f", "u_dtheta", "clearance"], jac, fd):
    print(f"d {name:9s}/d goal  forward mode {np.round(a, 5)}   finite diff. {np.round(b, 5)}")

# %% [markdown]
# ## (a) Moving a pedestrian over a grid
# Pedestrian 1 (walking towards the robot) is placed at every grid point; the map shows the
# first heading change the planner picks and how strongly it reacts to a small move of that
# pedestrian, `|∂u0/∂p|`.

# %%
n = 5 if SMALL else 13
xs, ys = np.linspace(0.8, 4.5, n), np.linspace(3.0, 7.0, n)
hm = sens.heatmap(problem, cfg, 0, xs, ys, velocity=(-0.5, 0.0))
fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
for ax, key, title in [(axes[0], "u_dtheta", "first heading change [rad]"),
                       (axes[1], "grad_norm", "|d u0 / d p_ped|")]:
    im = ax.pcolormesh(xs, ys, hm[key], shading="auto")
    fig.colorbar(im, ax=ax)
    ax.plot(0.0, 5.0, "c^", ms=10, label="robot")
    draw_zonotopes(ax, sol.ego_zonotopes, color="tab:cyan", alpha=0.1)
    ax.set_title(title)
    ax.set_aspect("equal")
draw_goal(axes[0], problem.goal)
plt.show()

# %% [markdown]
# ## (c) Which network modules matter
# The derivative with respect to scaling each module's weights by `(1 + ε)`. ESN's `E_traj` and
# both `E_latent`s (training-time encoders) are exactly zero: a built-in sanity check.

# %%
layers = {f"{k[0]}.{k[1]}": np.asarray(v) for k, v in sens.layer_sensitivity(problem, cfg).items()}
fig, ax = plt.subplots(figsize=(9, 3.5))
x = np.arange(len(layers))
vals = np.array(list(layers.values()))
for j, lab in enumerate(["u_f", "u_dtheta", "clearance"]):
    ax.bar(x + (j - 1) * 0.27, np.abs(vals[:, j]), 0.27, label=lab)
ax.set_xticks(x, list(layers), rotation=45, ha="right")
ax.set_yscale("symlog", linthresh=1e-4)
ax.legend()
plt.show()
assert np.all(layers["esn.E_traj"] == 0) and np.all(layers["esn.E_latent"] == 0)
