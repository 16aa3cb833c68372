# %% [markdown]
# # 03 — ESN-MPC: one plan, its constraints, and IPOPT side by side
#
# The planner chooses 4 LIP steps `u = (u_f, u_Δθ)` so that the robot ends near its goal, each
# planned position stays inside its **ESN zonotope** (green: where a socially acceptable walker
# would be), and every observed pedestrian's centre stays outside the Minkowski sum of the
# robot's zonotope and that pedestrian's **PPN zonotope** (red). ESN and PPN take the plan's own
# first step as input, so the zonotopes move with the decision variables. One solve is one
# `jit`; here we solve a small scenario with the shipped UNIV weights, draw it, check every
# constraint, and compare with CasADi/IPOPT on the same NLP.

# %%
import os
import time

import jax
import matplotlib.pyplot as plt
import numpy as np

from zonojax import mpc
from zonojax.models import load_pretrained
from zonojax.viz import draw_goal, draw_sensing_radius, draw_trajectory, draw_zonotopes

SMALL = bool(os.environ.get("ZONOJAX_SMALL"))
ppn, esn = load_pretrained("ppn", "univ"), load_pretrained("esn", "univ")
cur = np.array([[2.4, 5.4], [2.8, 3.7], [3.4, 6.8]])            # pedestrians now (m)
vel = np.array([[-0.5, 0.0], [0.0, 0.4], [-0.3, -0.3]]) * 0.4   # per 0.4 s step
hist = cur[:, None] + vel[:, None] * np.arange(-7, 1)[None, :, None]  # (3, 8, 2), oldest first
problem = mpc.make_problem([0.0, 5.0, 0.5, 0.0], [8.0, 7.0], hist, ppn, esn, max_pedestrians=4)
cfg = mpc.MPCConfig()

t0 = time.perf_counter()
sol = jax.block_until_ready(mpc.solve(problem, cfg))
t_compile = time.perf_counter() - t0
times = []
for _ in range(5 if SMALL else 30):
    t0 = time.perf_counter()
    jax.block_until_ready(mpc.solve(problem, cfg))
    times.append(time.perf_counter() - t0)
print(f"status {mpc.STATUS_NAMES[int(sol.status)]}, {int(sol.stats.iterations)} iterations, "
      f"max violation {float(sol.stats.max_violation):.1e} m, cost {float(sol.stats.cost):.3f}")
print(f"first call (compile) {t_compile:.1f} s; then median {1e3 * np.median(times):.1f} ms "
      f"= {1 / np.median(times):.0f} Hz")

# %% [markdown]
# ## The plan
# Cyan: the planned CoM positions; green: ESN's zonotopes for steps 1–4 (inflated by the robot
# body); red: each pedestrian's PPN zonotopes at the same steps.

# %%
fig, ax = plt.subplots(figsize=(7, 6))
draw_zonotopes(ax, sol.ego_zonotopes, color="tab:green", alpha=0.15, label="ESN (ego)")
for k in range(3):
    z = jax.tree_util.tree_map(lambda a, k=k: a[k], sol.ped_zonotopes)
    draw_zonotopes(ax, z, color="tab:red", alpha=0.12, label="PPN" if k == 0 else None)
    ax.plot(*hist[k].T, "r.-", lw=1)
draw_trajectory(ax, np.asarray(sol.x[:, :2]), color="tab:cyan", label="plan")
draw_sensing_radius(ax, np.asarray(sol.x[0, :2]))
draw_goal(ax, problem.goal)
ax.set_aspect("equal")
ax.set_xlim(-1.5, 8.5)
ax.set_ylim(1.5, 9)
ax.legend(loc="lower right")
plt.show()

# %% [markdown]
# ## Every constraint, re-evaluated
# `plan_margins` recomputes the constraint values of the returned inputs (≤ 0 = satisfied):
# sagittal velocity bounds, stay inside the ESN zonotope, pedestrian centre outside the
# Minkowski sum, input bounds.

# %%
m = mpc.plan_margins(problem, cfg, sol.u)
for name in ("velocity", "containment", "collision", "input"):
    v = np.asarray(getattr(m, name))
    v = v[np.isfinite(v)]
    print(f"{name:12s} max {v.max():+.4f}  ({v.size} values)")

# %% [markdown]
# ## IPOPT on the same NLP
# `ReferenceSolver` writes PPN and ESN as CasADi expressions from the same weights, with the
# same constraints, and hands the NLP to IPOPT (50 iterations, as the authors did).

# %%
from zonojax.mpc import ReferenceSolver

ref = ReferenceSolver(ppn, esn, 4, cfg)
r = ref.solve(problem)
ipopt_times = [ref.solve(problem)["solve_time_s"] for _ in range(2 if SMALL else 10)]
m_ref = mpc.plan_margins(problem, cfg, np.asarray(r["u"], np.float32))
viol = max(float(np.max(np.asarray(x)[np.isfinite(x)])) for x in m_ref)
print(f"IPOPT: {r['status']}, cost {r['cost']:.3f}, max violation {max(viol, 0):.1e} m, "
      f"median {1e3 * np.median(ipopt_times):.0f} ms")
print(f"ours:  cost {float(sol.stats.cost):.3f}, median {1e3 * np.median(times):.1f} ms "
      f"({np.median(ipopt_times) / np.median(times):.1f}x faster)")
print("u (ours)\n", np.round(np.asarray(sol.u), 4), "\nu (IPOPT)\n", np.round(r["u"], 4))
