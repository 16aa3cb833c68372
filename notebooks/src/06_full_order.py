# %% [markdown]
# # 06 — Full-order Digit v3 tracking an ESN-MPC plan
#
# The planner's model is a point-mass LIP. Here its plan is handed to the full-order Digit v3
# (61 qpos / 54 qvel MuJoCo model with its closed chains and springs, loaded from
# `$ZONOJAX_DIGIT_MODEL`): ESN-MPC first navigates a simulated SGAN crowd for a few steps
# (the robot's executed LIP states are the plan), then our ALIP foot-placement + leg-IK/joint-PD
# walking controller tracks it in C MuJoCo (on a GPU, `backend="mjx"` runs the same batched).
# The figure compares the plan (desired) with the full-order robot's CoM position, heading and
# sagittal velocity.

# %%
import os
import tempfile

import jax
import numpy as np
from IPython.display import Image, display

from zonojax.fullorder import esn_mpc_plans, make_sim, plot_tracking, run_trials, tracking_metrics

SMALL = bool(os.environ.get("ZONOJAX_SMALL"))
TRIALS, STEPS = (1, 10) if SMALL else (4, 25)
plans, nav = esn_mpc_plans(TRIALS, STEPS, pedestrians=15, crowd="sgan", v_max=0.6)
print("plan (start frame): x, y, v, heading at the last step:", np.round(plans[0, -1], 3))

# %%
sim = make_sim()  # reads $ZONOJAX_DIGIT_MODEL
res = run_trials(sim, plans, jax.random.PRNGKey(1), backend="c", progress=False)
m = tracking_metrics(res)
print({k: (round(v, 3) if isinstance(v, float) else v) for k, v in m.items()})

# %% [markdown]
# ## Desired vs actual
# Position (top), heading (middle) and sagittal velocity (bottom) at every foot contact.

# %%
path = os.path.join(tempfile.mkdtemp(), "fig_full_body.png")
plot_tracking(res, path)
display(Image(path))
