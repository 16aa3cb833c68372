"""Drawing helpers used by every zonojax figure."""

from zonojax.viz._draw import draw_goal, draw_sensing_radius, draw_trajectory, draw_zonotopes

__all__ = ["draw_goal", "draw_sensing_radius", "draw_trajectory", "draw_zonotopes"]
