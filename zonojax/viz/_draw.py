"""Matplotlib drawing of zonotopes, trajectories and the sensing radius."""

from __future__ import annotations

import numpy as np

from zonojax.zonotope import Zonotope, vertices


def _polygons(z: Zonotope) -> np.ndarray:
    v = np.asarray(vertices(z))
    return v.reshape((-1,) + v.shape[-2:])


def draw_zonotopes(ax, z: Zonotope, color="tab:cyan", alpha=0.3, edgecolor=None, label=None,
                   linewidth=1.0, zorder=2):
    """Fill every zonotope of a batch (any leading shape) on ``ax``; returns the patches."""
    from matplotlib.patches import Polygon

    patches = []
    for i, poly in enumerate(_polygons(z)):
        patch = Polygon(poly, closed=True, facecolor=color, alpha=alpha,
                        edgecolor=edgecolor or color, linewidth=linewidth, zorder=zorder,
                        label=label if i == 0 else None)
        ax.add_patch(patch)
        patches.append(patch)
    ax.autoscale_view()
    return patches


def draw_trajectory(ax, points, color="k", marker="o", label=None, **kwargs):
    """Draw ``points: (T, 2)`` as a line with markers."""
    p = np.asarray(points)
    return ax.plot(p[:, 0], p[:, 1], color=color, marker=marker, label=label, **kwargs)


def draw_sensing_radius(ax, center, radius=4.0, color="k", **kwargs):
    """Dashed circle of ``radius`` (m) around ``center: (2,)``."""
    from matplotlib.patches import Circle

    circle = Circle(tuple(np.asarray(center)[:2]), radius, fill=False, linestyle="--",
                    color=color, **kwargs)
    ax.add_patch(circle)
    return circle


def draw_goal(ax, goal, color="gold", size=250, label="goal"):
    g = np.asarray(goal)
    return ax.scatter([g[0]], [g[1]], marker="*", s=size, color=color, edgecolor="k",
                      zorder=5, label=label)
