"""Matplotlib drawing of zonotopes, trajectories and the sensing radius.

Arguments are checked before anything is drawn (``ValueError`` for a wrong shape, naming
the function and the argument); array-likes are accepted.
"""

from __future__ import annotations

import numpy as np

from zonojax._checks import finite_real
from zonojax.zonotope import Zonotope, vertices


def _points(owner: str, name: str, x, want: str, ok) -> np.ndarray:
    p = np.asarray(x)
    if not ok(p.shape) or not np.issubdtype(p.dtype, np.number):
        raise ValueError(f"viz.{owner}: {name} must be a numeric array of shape {want}, got "
                         f"{p.dtype} {p.shape}")
    return p


def _polygons(z: Zonotope) -> np.ndarray:
    v = np.asarray(vertices(z))
    return v.reshape((-1,) + v.shape[-2:])


def draw_zonotopes(ax, z: Zonotope, color="tab:cyan", alpha=0.3, edgecolor=None, label=None,
                   linewidth=1.0, zorder=2):
    """Fill every zonotope of a batch (any leading shape) on ``ax``; returns the patches.

    ``z`` must be a 2-D :class:`~zonojax.zonotope.Zonotope` (centre ``(..., 2)``).
    """
    from matplotlib.patches import Polygon

    if not isinstance(z, Zonotope):
        raise TypeError(f"viz.draw_zonotopes: z must be a zonojax.zonotope.Zonotope, "
                        f"got {type(z).__name__}")
    if np.ndim(z.center) < 1 or np.shape(z.center)[-1] != 2:
        raise ValueError(f"viz.draw_zonotopes: z must be 2-D zonotopes (centre (..., 2)), "
                         f"got centre {np.shape(z.center)}")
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
    """Draw ``points: (T, 2)`` (one row per point; slice states, e.g. ``xs[:, :2]``) as a
    line with markers."""
    p = _points("draw_trajectory", "points", points, "(T, 2)",
                lambda s: len(s) == 2 and s[1] == 2)
    return ax.plot(p[:, 0], p[:, 1], color=color, marker=marker, label=label, **kwargs)


def draw_sensing_radius(ax, center, radius=4.0, color="k", **kwargs):
    """Dashed circle of ``radius`` (m, finite > 0) around ``center: (2,)`` (a longer 1-D
    state, e.g. a LIP state ``(4,)``, is read as its first two entries)."""
    from matplotlib.patches import Circle

    c = _points("draw_sensing_radius", "center", center, "(2,) (or a state (n >= 2,))",
                lambda s: len(s) == 1 and s[0] >= 2)
    radius = finite_real("viz.draw_sensing_radius", "radius", radius, lo=0.0, strict=True)
    circle = Circle(tuple(c[:2]), radius, fill=False, linestyle="--",
                    color=color, **kwargs)
    ax.add_patch(circle)
    return circle


def draw_goal(ax, goal, color="gold", size=250, label="goal"):
    """A star at ``goal: (2,)``."""
    g = _points("draw_goal", "goal", goal, "(2,)", lambda s: s == (2,))
    return ax.scatter([g[0]], [g[1]], marker="*", s=size, color=color, edgecolor="k",
                      zorder=5, label=label)
