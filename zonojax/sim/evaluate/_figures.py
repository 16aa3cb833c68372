"""Figures of the closed loop: the paper's results figure (``fig:results``), storyboard
frames (``fig:frames``) and a GIF of one trial. Matplotlib only (Agg backend)."""

from __future__ import annotations

import numpy as np

PLANNER_COLORS = {
    "esn_mpc": "tab:cyan",
    "esn_mpc_decoupled": "tab:purple",
    "esn_mpc+finetuned": "tab:blue",  # planner_label(name, "finetuned")
    "esn_mpc_decoupled+finetuned": "tab:pink",
    "lip_mpc_cv": "tab:orange",
    "social_force_robot": "tab:gray",
    "goal_tracker": "tab:brown",
}


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def results_figure(groups: list[dict], path, safety_distance: float = 0.5,
                   min_frequency: float = 2.5, title: str | None = None) -> None:
    """The paper's Fig. results: (a) velocity, (b) steps to goal, (c) success, (d) solve
    frequency with the 2.5 Hz Digit line, (e) minimum distance with the ``d`` line.

    ``groups``: one dict per (crowd size, planner) with keys ``pedestrians``, ``planner``,
    ``crowd`` and per-trial arrays ``mean_velocity``, ``steps_to_goal`` (successes only),
    ``success`` (bool), ``solve_hz``, ``min_distance``. Several crowd models are drawn in
    rows.
    """
    plt = _plt()
    crowds = sorted({g["crowd"] for g in groups})
    sizes = sorted({g["pedestrians"] for g in groups})
    planners = list(dict.fromkeys(g["planner"] for g in groups))
    fig, axes = plt.subplots(len(crowds), 5, figsize=(17, 3.4 * len(crowds)), squeeze=False)
    width = 0.8 / max(len(planners), 1)
    panels = [("mean_velocity", "(a) velocity [m/s]"), ("steps_to_goal", "(b) steps to goal"),
              ("success", "(c) success [%]"), ("solve_hz", "(d) frequency [Hz]"),
              ("min_distance", "(e) min. distance [m]")]
    for r, crowd in enumerate(crowds):
        for c, (key, label) in enumerate(panels):
            ax = axes[r, c]
            for j, pl in enumerate(planners):
                color = PLANNER_COLORS.get(pl, f"C{j}")
                for i, n in enumerate(sizes):
                    g = [x for x in groups if x["crowd"] == crowd and x["pedestrians"] == n
                         and x["planner"] == pl]
                    if not g:
                        continue
                    x = i + (j - (len(planners) - 1) / 2) * width
                    vals = np.asarray(g[0][key], float)
                    if key == "success":
                        ax.bar(x, 100.0 * vals.mean(), width=width * 0.9, color=color,
                               label=pl if i == 0 else None)
                        continue
                    vals = vals[np.isfinite(vals)]
                    if vals.size == 0:
                        continue
                    bp = ax.boxplot([vals], positions=[x], widths=width * 0.8,
                                    patch_artist=True, showfliers=True,
                                    flierprops={"markersize": 2})
                    for patch in bp["boxes"]:
                        patch.set_facecolor(color)
                        patch.set_alpha(0.7)
                    for med in bp["medians"]:
                        med.set_color("k")
            if key == "solve_hz":
                ax.axhline(min_frequency, color="red", linestyle="--", linewidth=1.2)
                ax.set_yscale("log")
            if key == "min_distance":
                ax.axhline(safety_distance, color="red", linestyle="--", linewidth=1.2)
            if key == "success":
                ax.set_ylim(0, 105)
            ax.set_xticks(range(len(sizes)))
            ax.set_xticklabels([str(n) for n in sizes])
            ax.set_xlabel("pedestrians")
            ax.set_title(label if len(crowds) == 1 else f"{label} - {crowd} crowd", fontsize=9)
            ax.grid(alpha=0.3)
        axes[r, 2].legend(fontsize=7, loc="lower left")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _draw_state(ax, env, traj, i, t, drawn=None):
    """One storyboard panel: trial ``i`` at step ``t``."""
    from matplotlib.patches import Rectangle

    from zonojax.viz import draw_goal, draw_sensing_radius, draw_zonotopes
    from zonojax.zonotope import Zonotope

    s = env.arena_size
    ax.add_patch(Rectangle((0, 0), s, s, fill=False, color="0.6", linewidth=0.8))
    robot = np.asarray(traj.robot[i])
    peds = np.asarray(traj.ped_positions[i])
    valid = np.asarray(traj.ped_valid[i])
    p = robot[t, :2]
    ax.plot(robot[:t + 1, 0], robot[:t + 1, 1], ".", color="tab:cyan", markersize=4,
            label="robot CoM")
    if t < traj.u.shape[1]:
        u = np.asarray(traj.u[i, t])
        th = robot[t, 3]
        foot = p + u[0] * np.array([np.cos(th), np.sin(th)])
        ax.plot(*foot, "kx", markersize=6, label="foot placement")
    draw_sensing_radius(ax, p, env.sensing_radius, color="k", linewidth=0.8)
    d = np.linalg.norm(peds[t] - p, axis=-1)
    obs = valid[t] & (d <= env.sensing_radius)
    far = valid[t] & ~obs
    ax.plot(peds[t, obs, 0], peds[t, obs, 1], "o", color="tab:green", markersize=6,
            label="observed")
    ax.plot(peds[t, far, 0], peds[t, far, 1], "o", color="yellowgreen", markersize=4,
            alpha=0.6, label="unobserved")
    if drawn is not None:
        ego, ped, mask = drawn
        draw_zonotopes(ax, Zonotope(np.asarray(ego.center), np.asarray(ego.generators)),
                       color="tab:cyan", alpha=0.25)
        pc, pg = np.asarray(ped.center), np.asarray(ped.generators)
        m = np.asarray(mask)
        if m.any():
            draw_zonotopes(ax, Zonotope(pc[m], pg[m]), color="tab:green", alpha=0.15)
    draw_goal(ax, np.asarray(traj.goal[i]))
    ax.set_xlim(-1.5, s + 1.5)
    ax.set_ylim(-1.5, s + 1.5)
    ax.set_aspect("equal")
    ax.set_title(f"step {t}", fontsize=9)


def _drawn(planner, result, i, t):
    """Re-run the planner's ``draw`` on the recorded observation of trial ``i``, step ``t``."""
    import jax

    if planner.draw is None or result.observations is None or t >= result.trajectory.u.shape[1]:
        return None
    pick = lambda tree: jax.tree.map(lambda x: x[i, t], tree)
    obs = pick(result.observations)
    ego, ped, _ = _jit_draw(planner)(pick(result.carries), obs, jax.random.PRNGKey(0))
    return ego, ped, np.asarray(obs.ped_mask)


_DRAW_CACHE: dict = {}


def _jit_draw(planner):
    import jax

    if planner not in _DRAW_CACHE:
        _DRAW_CACHE[planner] = jax.jit(planner.draw)
    return _DRAW_CACHE[planner]


def frames_figure(env, planner, result, trial: int, path, n_frames: int = 4) -> None:
    """Storyboard of one trial (paper's Fig. frames): robot (cyan) with its ESN zonotopes,
    observed pedestrians (green) with their PPN zonotopes, unobserved ones (light green),
    the sensing radius (dashed), the goal (star) and the planned foot placement (x)."""
    plt = _plt()
    m = result.metrics
    k = int(m.steps_to_goal[trial]) if bool(m.success[trial]) else result.trajectory.u.shape[1]
    steps = np.unique(np.linspace(0, max(k - 1, 0), n_frames).round().astype(int))
    fig, axes = plt.subplots(1, len(steps), figsize=(4.2 * len(steps), 4.4), squeeze=False)
    for ax, t in zip(axes[0], steps):
        _draw_state(ax, env, result.trajectory, trial, int(t), _drawn(planner, result, trial, t))
    axes[0, 0].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"{planner.name}: trial {trial}", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def trial_gif(env, planner, result, trial: int, path, fps: int = 5) -> None:
    """Animated GIF of one trial (matplotlib's PillowWriter), one frame per step."""
    plt = _plt()
    from matplotlib.animation import FuncAnimation, PillowWriter

    m = result.metrics
    k = int(m.steps_to_goal[trial]) if bool(m.success[trial]) else result.trajectory.u.shape[1]
    fig, ax = plt.subplots(figsize=(5, 5))

    def update(t):
        ax.clear()
        _draw_state(ax, env, result.trajectory, trial, t, _drawn(planner, result, trial, t))
        return []

    anim = FuncAnimation(fig, update, frames=range(k + 1), blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps), dpi=70)
    plt.close(fig)
