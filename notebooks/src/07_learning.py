# %% [markdown]
# # 07 — Learning ESN through the planner
#
# ESN-MPC is one differentiable program, so its networks can be trained on what the *plan*
# does rather than on what the network predicts. A sample puts the robot in a real person's
# place in an ETH/UCY window (their state, their destination, their real neighbours); the
# loss is the distance of the plan's 4 CoM positions to the person's next 4 real positions
# (Definition 2) plus a hinge on clearances below d to the neighbours' real positions. Its
# gradient w.r.t. ESN's 42 652 weights comes from the implicit function theorem at the plan's
# KKT point (`mpc.solve_implicit`). The full job is `zonojax train esn-mpc --holdout H`; the
# shipped fine-tuned set (`--weights finetuned`) was made by it (docs/learning.md).

# %%
import os

import jax
import matplotlib.pyplot as plt
import numpy as np

from zonojax import learn
from zonojax.models import load_card, load_networks

SMALL = bool(os.environ.get("ZONOJAX_SMALL"))
learn.limit_openblas_threads(1)  # the KKT solves' LAPACK: one thread is many times faster
pre = load_networks("univ")  # trained without univ
ft = load_networks("univ", weights="finetuned")  # the same, then fine-tuned through ESN-MPC
val = learn.load_planner_samples(None, "univ", "val")  # $ZONOJAX_DATA
print(len(val.samples), "validation samples from", sorted(val.file_hashes))

# %% [markdown]
# ## The loss of a batch and its gradient
# One call gives the batch loss, per-sample diagnostics (status, ADE, hinge) and the gradient
# w.r.t. ESN. Samples whose solve ended in recovery or infeasible have no KKT point: they
# are masked (weight 0) and counted.

# %%
cfg = learn.planner_config("paper")  # the planner the shipped set was trained through
batch = learn.as_batch(val.samples.take(learn.val_subset(len(val.samples), 16)))
(loss, aux), grads = learn.planner_loss_and_grad(pre, batch, cfg, learn.LossConfig(), ("esn",))
gnorm = float(jax.tree_util.tree_reduce(lambda a, x: a + np.sum(np.square(x)), grads, 0.0)) ** 0.5
print(f"loss {float(loss):.4f} m, {int(aux.n_masked)}/16 masked, |grad| {gnorm:.3g}")
print("statuses:", learn.count_statuses(aux.status))

# %% [markdown]
# ## A few optimiser steps
# `train_planner` runs clipped Adam over epoch permutations (deterministic given the seed);
# here a handful of steps on training samples of the other scenes, validated on the batch
# above before and after.

# %%
train = learn.load_planner_samples(None, "univ", "train")
steps = 3 if SMALL else 30
res = learn.train_planner(train.samples, pre, cfg,
                          learn.PlannerTrainConfig(steps=steps, batch_size=16, seed=0),
                          val=val.samples.take(learn.val_subset(len(val.samples), 16)),
                          log=None)
print("training loss per step:", np.round(res.losses, 4))
print("validation before / after:", [round(v["loss"], 4) for v in res.validation])

# %% [markdown]
# ## The shipped fine-tuned ESN: learning curve and per-sample ADE
# Its card records the training run (command, seed, data hashes, loss per step, validation
# every 50 steps). Below, the learning curve and, for the 16 validation samples above, each
# plan's ADE to the person's next 4 positions with the pretrained and the fine-tuned ESN
# (the same compiled program: the networks are arguments).

# %%
card = load_card("esn", "univ", weights="finetuned")
print(card["command"])
(_, aux_ft), _ = learn.planner_loss_and_grad(ft, batch, cfg, learn.LossConfig(), ("esn",))
fig, ax = plt.subplots(1, 2, figsize=(11, 4))
k = 20
ax[0].plot(np.convolve(card["loss_curve"], np.ones(k) / k, mode="valid"))
ax[0].set(xlabel="step", ylabel="training loss (m), running mean of 20", title="univ card")
a0, a1 = np.asarray(aux.ade), np.asarray(aux_ft.ade)
both = np.asarray(aux.valid) & np.asarray(aux_ft.valid)
ax[1].scatter(a0[both], a1[both], label="both plans at a KKT point")
ax[1].scatter(a0[~both], a1[~both], marker="x", label="either masked")
lim = [0, max(a0.max(), a1.max()) * 1.05]
ax[1].plot(lim, lim, "k--", lw=0.8)
ax[1].set(xlabel="ADE, pretrained ESN (m)", ylabel="ADE, fine-tuned ESN (m)",
          title="16 validation samples", xlim=lim, ylim=lim)
ax[1].legend(fontsize=8)
fig.tight_layout()
print(f"mean ADE pretrained {a0.mean():.3f} m, fine-tuned {a1.mean():.3f} m")
