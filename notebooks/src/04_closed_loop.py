# %% [markdown]
# # 04 — Closed-loop social navigation
#
# The paper's protocol (§V-B): a 14 × 14 m arena, the robot starts at `(0, U[0, 13])` and
# walks to `(10, 10)` with ESN-MPC re-planning every 0.4 s step, pedestrians farther than
# 4 m are not given to the planner. Here: a small batch of trials for each crowd model —
# our Social-GAN (it sees the robot as an agent), social force, constant velocity — all in
# one jitted `lax.scan` per batch, `vmap`-ed over trials; then the paper's results figure,
# a storyboard and an animation of one trial. `zonojax navigate --trials 10 --out figs/` is
# the full run.

# %%
import os
import tempfile

import jax
import numpy as np
from IPython.display import Image, display

from zonojax.sim import env as E
from zonojax.sim import evaluate as V

SMALL = bool(os.environ.get("ZONOJAX_SMALL"))
TRIALS, STEPS = (2, 30) if SMALL else (10, 100)
CROWDS = ["sgan"] if SMALL else ["sgan", "social_force", "constant_velocity"]
SIZES = [10] if SMALL else [5, 15, 30]
# as `zonojax navigate`: hard pedestrian rows that keep d = 0.5 m from the predicted zonotopes
planner = V.make_planner("esn_mpc", "univ")
out = tempfile.mkdtemp()

groups, runs = [], {}
for crowd_name in CROWDS:
    crowd = V.make_crowd(crowd_name)
    for n in SIZES:
        env = E.EnvConfig(n_pedestrians=n, max_pedestrians=max(SIZES), n_steps=STEPS)
        res = V.run_trials(env, crowd, planner, jax.random.PRNGKey(0), TRIALS,
                           record_observations=True, stop_when_done=True,
                           label=f"[{crowd_name} {n}] ")
        solve_s, _, _ = V.solve_times(planner, res, per_trial=2)  # seconds per solve
        s = res.summary(solve_s)
        print(f"{crowd_name:17s} {n:2d} peds: success {s['success_rate']:.0%}, collisions "
              f"{s['collision_rate']:.0%} (robot-caused {s['robot_caused_collision_rate']:.0%}),"
              f" min distance median {s['min_distance']['median']:.2f} m,"
              f" solve {s['solve_hz']['median']:.0f} Hz (compile {res.compile_s:.0f} s)")
        m = res.metrics
        groups.append({"pedestrians": n, "crowd": crowd_name, "planner": "esn_mpc",
                       "mean_velocity": np.asarray(m.mean_velocity),
                       "steps_to_goal": np.where(m.success, m.steps_to_goal, np.nan),
                       "success": np.asarray(m.success), "solve_hz": 1.0 / solve_s,
                       "min_distance": np.asarray(m.min_distance)})
        runs[(crowd_name, n)] = (env, res)

# %% [markdown]
# ## The results figure
# Per crowd model (rows): mean velocity before the goal, steps to goal, success, solve
# frequency (the dashed line is the 2.5 Hz Digit needs) and the minimum distance to any
# pedestrian (dashed: the safety distance d = 0.5 m).

# %%
V.results_figure(groups, f"{out}/results.png")
display(Image(f"{out}/results.png"))

# %% [markdown]
# ## One trial: storyboard and animation
# Robot (cyan) with its ESN zonotopes, observed pedestrians with their PPN zonotopes, the
# sensing radius, the goal.

# %%
env, res = runs[("sgan", max(SIZES))]
V.frames_figure(env, planner, res, 0, f"{out}/frames.png", n_frames=3 if SMALL else 4)
display(Image(f"{out}/frames.png"))
V.trial_gif(env, planner, res, 0, f"{out}/trial.gif")
display(Image(f"{out}/trial.gif"))
