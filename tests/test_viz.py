"""zonojax.viz draws what it is given: polygons equal the zonotopes' vertices."""

import jax.numpy as jnp
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from zonojax import viz
from zonojax import zonotope as zt


def test_draw_functions_add_the_right_artists():
    z = zt.Zonotope(jnp.zeros((2, 3, 2)), jnp.ones((2, 3, 2, 4)) * jnp.arange(1.0, 5.0))
    fig, ax = plt.subplots()
    patches = viz.draw_zonotopes(ax, z, label="z")
    assert len(patches) == 6
    np.testing.assert_allclose(patches[0].get_xy()[:8], np.asarray(zt.vertices(z[0, 0])),
                               atol=1e-6)
    circle = viz.draw_sensing_radius(ax, [1.0, 2.0], radius=4.0)
    assert circle.radius == 4.0 and tuple(circle.center) == (1.0, 2.0)
    (line,) = viz.draw_trajectory(ax, np.array([[0.0, 0.0], [1.0, 1.0]]))
    np.testing.assert_allclose(line.get_xydata(), [[0, 0], [1, 1]])
    sc = viz.draw_goal(ax, [10.0, 10.0])
    np.testing.assert_allclose(sc.get_offsets(), [[10.0, 10.0]])
    plt.close(fig)


def test_draw_functions_check_shapes():
    import pytest

    fig, ax = plt.subplots()
    for bad in (np.zeros((2, 5)), np.zeros((5, 4)), np.zeros(4)):
        with pytest.raises(ValueError, match=r"draw_trajectory: points must be .* \(T, 2\)"):
            viz.draw_trajectory(ax, bad)
    for bad in (np.ones((3, 2)), np.ones(3), 1.0):
        with pytest.raises(ValueError, match=r"draw_goal: goal must be .* \(2,\)"):
            viz.draw_goal(ax, bad)
    with pytest.raises(ValueError, match="draw_sensing_radius: center"):
        viz.draw_sensing_radius(ax, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="draw_sensing_radius: radius"):
        viz.draw_sensing_radius(ax, [0.0, 0.0], radius=-1.0)
    with pytest.raises(TypeError, match="draw_zonotopes: z must be a zonojax.zonotope.Zonotope"):
        viz.draw_zonotopes(ax, np.zeros((7, 2)))
    # a LIP state centres the circle on its position, as before
    assert tuple(viz.draw_sensing_radius(ax, [1.0, 2.0, 0.5, 0.0]).center) == (1.0, 2.0)
    assert len(ax.lines) == 0 and len(ax.collections) == 0  # nothing was drawn by the errors
    plt.close(fig)
