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
