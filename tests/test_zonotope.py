"""zonojax.zonotope against independent references: LP feasibility, convex hulls,
the shoelace formula, finite differences."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.optimize import linprog
from scipy.spatial import ConvexHull

from zonojax import zonotope as zt

RNG = np.random.default_rng(0)

_contains = jax.jit(lambda c, g, p: zt.contains(zt.Zonotope(c, g), p, tol=1e-6))
_intersects = jax.jit(lambda c1, g1, c2, g2: zt.intersects(zt.Zonotope(c1, g1),
                                                          zt.Zonotope(c2, g2), tol=1e-6))


def _lp_scale(gens: np.ndarray, d: np.ndarray) -> float:
    """min ||beta||_inf s.t. gens @ beta = d (inf if infeasible): d in <0, gens> iff <= 1."""
    m = gens.shape[1]
    # variables (beta, t); minimise t; -t <= beta_i <= t
    c = np.zeros(m + 1)
    c[-1] = 1.0
    a_ub = np.zeros((2 * m, m + 1))
    a_ub[:m, :m] = np.eye(m)
    a_ub[m:, :m] = -np.eye(m)
    a_ub[:, -1] = -1.0
    a_eq = np.concatenate([gens, np.zeros((2, 1))], axis=1)
    res = linprog(c, A_ub=a_ub, b_ub=np.zeros(2 * m), A_eq=a_eq, b_eq=d,
                  bounds=[(None, None)] * m + [(0, None)], method="highs")
    return res.fun if res.status == 0 else np.inf


def _random_generators(kind: str, m: int) -> np.ndarray:
    g = RNG.normal(size=(2, m))
    if kind == "zero":  # some zero-length generators
        g[:, RNG.random(m) < 0.5] = 0.0
        g[:, 0] = RNG.normal(size=2)
    elif kind == "parallel":  # every generator along one direction: a segment
        d = RNG.normal(size=2)
        g = d[:, None] * RNG.normal(size=(1, m))
    elif kind == "some_parallel" and m > 1:
        g[:, 1] = 0.5 * g[:, 0]
    elif kind == "point":
        g[:] = 0.0
    return g


def _cases(n: int):
    kinds = ["generic"] * 5 + ["zero", "parallel", "some_parallel", "point"]
    for i in range(n):
        kind = kinds[i % len(kinds)]
        m = int(RNG.integers(1, 7))
        g = _random_generators(kind, m)
        c = RNG.normal(size=2)
        if i % 3 == 0:  # a point built from beta: inside for |beta| <= 1, else maybe outside
            beta = RNG.uniform(-1.3, 1.3, size=m)
            p = c + g @ beta
        else:
            p = c + RNG.normal(scale=2.0, size=2)
        yield kind, c, g, p


def test_contains_agrees_with_lp():
    n_checked = 0
    by_kind = {}
    for kind, c, g, p in _cases(1200):
        t = _lp_scale(g, p - c)
        if np.isfinite(t) and abs(t - 1.0) < 1e-6:
            continue  # on the boundary: either answer is right
        ours = bool(_contains(c, g, p))
        assert ours == (t <= 1.0), (kind, c, g, p, t)
        n_checked += 1
        by_kind[kind] = by_kind.get(kind, 0) + 1
    assert n_checked >= 1000
    assert by_kind["parallel"] > 50 and by_kind["point"] > 50 and by_kind["zero"] > 50


def test_intersects_agrees_with_lp():
    n_checked = 0
    kinds = ["generic", "generic", "zero", "parallel", "some_parallel", "point"]
    for i in range(1100):
        g1 = _random_generators(kinds[i % 6], int(RNG.integers(1, 5)))
        g2 = _random_generators(kinds[(i // 6) % 6], int(RNG.integers(1, 5)))
        c1 = RNG.normal(size=2)
        c2 = c1 + RNG.normal(scale=2.0, size=2)
        if i % 4 == 0:  # force an intersection through a common point
            c2 = c1 + g1 @ RNG.uniform(-1, 1, g1.shape[1]) - g2 @ RNG.uniform(-1, 1, g2.shape[1])
        t = _lp_scale(np.concatenate([g1, g2], axis=1), c1 - c2)
        if np.isfinite(t) and abs(t - 1.0) < 1e-6:
            continue
        assert bool(_intersects(c1, g1, c2, g2)) == (t <= 1.0)
        assert bool(_intersects(c2, g2, c1, g1)) == (t <= 1.0)
        n_checked += 1
    assert n_checked >= 1000


def _corner_hull(c, g):
    corners = np.array([c + g @ np.array(s) for s in itertools.product([-1, 1], repeat=g.shape[1])])
    return corners, ConvexHull(corners)


def _shoelace(poly):
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


@pytest.mark.parametrize("m", [2, 3, 4, 6])
def test_vertices_match_convex_hull_of_corners(m):
    for _ in range(30):
        c, g = RNG.normal(size=2), RNG.normal(size=(2, m))
        v = np.asarray(zt.vertices(zt.Zonotope(jnp.asarray(c), jnp.asarray(g))), np.float64)
        corners, hull = _corner_hull(c, g)
        hull_pts = corners[hull.vertices]
        # same vertex set (generic generators: 2m distinct vertices)
        assert v.shape == (2 * m, 2)
        d = np.linalg.norm(v[:, None] - hull_pts[None], axis=-1)
        assert np.all(d.min(axis=1) < 1e-5) and np.all(d.min(axis=0) < 1e-5)
        # counter-clockwise: positive signed area equal to the hull's
        assert _shoelace(v) == pytest.approx(hull.volume, rel=1e-4, abs=1e-5)


def test_area_matches_shoelace_and_degenerate_cases():
    for m in [1, 2, 3, 5]:
        for _ in range(20):
            c, g = RNG.normal(size=2), RNG.normal(size=(2, m))
            z = zt.Zonotope(jnp.asarray(c), jnp.asarray(g))
            if m == 1:
                assert float(zt.area(z)) == 0.0
                continue
            _, hull = _corner_hull(c, g)
            assert float(zt.area(z)) == pytest.approx(hull.volume, rel=1e-4, abs=1e-5)
            assert float(zt.area(z)) == pytest.approx(_shoelace(np.asarray(zt.vertices(z))),
                                                      rel=1e-4, abs=1e-5)
    seg = zt.Zonotope(jnp.zeros(2), jnp.array([[1.0, 2.0], [1.0, 2.0]]))
    assert float(zt.area(seg)) == 0.0


def test_reduce_order_encloses():
    @jax.jit
    def reduced(c, g, corners):
        z = zt.Zonotope(c, g)
        out = []
        for k in (2, 3, 4):
            r = zt.reduce_order(z, k)
            out.append((r.generators.shape[-1], jnp.max(zt.margin(r, corners)), zt.area(r)))
        return out, zt.area(z)

    for _ in range(40):
        m = 7
        c, g = RNG.normal(size=2), RNG.normal(size=(2, m))
        corners, _ = _corner_hull(c, g)
        out, area0 = reduced(c, g, corners)  # all 2^m corners: the hull's vertices among them
        for k, (n, worst, area_r) in zip((2, 3, 4), out):
            assert n == k
            assert float(worst) < 1e-5
            assert float(area_r) >= float(area0) - 1e-5
    small = zt.Zonotope(jnp.zeros(2), jnp.eye(2))
    assert zt.reduce_order(small, 4).generators.shape == (2, 4)
    with pytest.raises(ValueError):
        zt.reduce_order(small, 1)


def test_interval_hull_is_tight_box():
    c, g = RNG.normal(size=2), RNG.normal(size=(2, 5))
    z = zt.Zonotope(jnp.asarray(c), jnp.asarray(g))
    box = zt.interval_hull(z)
    corners, _ = _corner_hull(c, g)
    lo, hi = corners.min(0), corners.max(0)
    bv = np.asarray(zt.vertices(box))
    np.testing.assert_allclose(bv.min(0), lo, atol=1e-5)
    np.testing.assert_allclose(bv.max(0), hi, atol=1e-5)


def test_minkowski_sum_linear_map_translate():
    a = zt.Zonotope(jnp.array([1.0, 2.0]), jnp.array([[1.0, 0.0], [0.0, 2.0]]))
    b = zt.Zonotope(jnp.array([[0.5, 0.5]] * 3), jnp.ones((3, 2, 1)))
    s = zt.minkowski_sum(a, b)
    assert s.center.shape == (3, 2) and s.generators.shape == (3, 2, 3)
    np.testing.assert_allclose(s.center[0], [1.5, 2.5])
    # every sum of corners lies in the Minkowski sum
    for sa in itertools.product([-1, 1], repeat=2):
        for sb in [-1, 1]:
            p = a.center + a.generators @ jnp.array(sa, float) + b.center[0] + sb * b.generators[0, :, 0]
            assert bool(zt.contains(s[0], p, tol=1e-5))
    rot = jnp.array([[0.0, -1.0], [1.0, 0.0]])
    r = zt.linear_map(rot, a)
    np.testing.assert_allclose(r.center, [-2.0, 1.0])
    assert float(zt.area(r)) == pytest.approx(float(zt.area(a)))
    t = zt.translate(a, jnp.array([1.0, -1.0]))
    np.testing.assert_allclose(t.center, [2.0, 1.0])


def test_margin_is_minus_distance_to_boundary_inside():
    # axis-aligned box [-2, 2] x [-1, 1]
    box = zt.Zonotope(jnp.zeros(2), jnp.array([[2.0, 0.0], [0.0, 1.0]]))
    pts = jnp.array([[0.0, 0.0], [1.5, 0.2], [0.0, -0.9], [2.0, 0.5], [3.0, 0.0]])
    np.testing.assert_allclose(zt.margin(box, pts), [-1.0, -0.5, -0.1, 0.0, 1.0], atol=1e-6)
    # a rotated parallelogram: distance to a facet line via its unit normal
    g = jnp.array([[1.0, 1.0], [0.0, 1.0]])
    z = zt.Zonotope(jnp.zeros(2), g)
    v = np.asarray(zt.vertices(z))
    assert np.all(np.abs(np.asarray(zt.margin(z, jnp.asarray(v)))) < 1e-6)


def test_halfspace_shapes_and_known_bug_direction():
    g = jnp.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5]])
    a, b = zt.halfspaces(zt.Zonotope(jnp.zeros(2), g))
    assert a.shape == (8, 2) and b.shape == (8,)
    # the first row is the normal (-g_y, g_x)/|g| of the first generator, not (-g_y, g_y)
    np.testing.assert_allclose(a[0], [0.0, 1.0], atol=1e-7)
    np.testing.assert_allclose(a[2], [-np.sqrt(0.5), np.sqrt(0.5)], atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(np.asarray(a), axis=1), 1.0, atol=1e-6)


def test_margin_gradients_match_finite_differences():
    with jax.enable_x64(True):
        rng = np.random.default_rng(3)
        f = jax.jit(lambda c, g, p: zt.margin(zt.Zonotope(c, g), p))
        grad = jax.jit(jax.grad(lambda c, g, p: zt.margin(zt.Zonotope(c, g), p), argnums=(0, 1, 2)))
        for _ in range(25):
            c = jnp.asarray(rng.normal(size=2))
            g = jnp.asarray(rng.normal(size=(2, 4)))
            p = jnp.asarray(rng.normal(scale=2.0, size=2))
            grads = grad(c, g, p)
            for arg, gr in zip(range(3), grads):
                args = [c, g, p]
                x = np.asarray(args[arg])
                fd = np.zeros_like(x)
                h = 1e-6
                for idx in np.ndindex(x.shape):
                    xp, xm = x.copy(), x.copy()
                    xp[idx] += h
                    xm[idx] -= h
                    ap, am = list(args), list(args)
                    ap[arg], am[arg] = jnp.asarray(xp), jnp.asarray(xm)
                    fd[idx] = (f(*ap) - f(*am)) / (2 * h)
                np.testing.assert_allclose(np.asarray(gr), fd, atol=1e-5, rtol=1e-4)


def test_degenerate_generators_give_finite_gradients():
    def f(c, g, p):
        return zt.margin(zt.Zonotope(c, g), p) + zt.area(zt.Zonotope(c, g)) + jnp.sum(
            zt.vertices(zt.Zonotope(c, g)))

    c, p = jnp.zeros(2), jnp.array([0.3, 0.1])
    for g in [jnp.zeros((2, 3)), jnp.array([[1.0, 2.0, 0.0], [1.0, 2.0, 0.0]]),
              jnp.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])]:
        grads = jax.jit(jax.grad(f, argnums=(0, 1, 2)))(c, g, p)
        for gr in grads:
            assert np.all(np.isfinite(np.asarray(gr)))
        assert np.isfinite(float(jax.jit(f)(c, g, p)))


def test_batched_broadcasting_jit_vmap_and_no_recompile():
    z = zt.Zonotope(jnp.asarray(RNG.normal(size=(5, 7, 2)), jnp.float32),
                    jnp.asarray(RNG.normal(size=(5, 7, 2, 4)), jnp.float32))
    p = jnp.asarray(RNG.normal(size=(5, 7, 2)), jnp.float32)
    traces = []

    def counted(z, p):
        traces.append(1)
        return zt.margin(z, p)

    jm = jax.jit(counted)
    m1 = jm(z, p)
    m2 = jm(z, p + 1.0)
    assert len(traces) == 1  # the second call reuses the compiled function
    assert m1.shape == (5, 7) and np.all(np.isfinite(np.asarray(m2)))
    vm = jax.vmap(jax.vmap(zt.margin))(z, p)
    np.testing.assert_allclose(vm, m1, rtol=1e-6, atol=1e-6)
    # one zonotope against many points broadcasts
    many = zt.margin(z[0, 0], p)
    assert many.shape == (5, 7)
    # every public function under jit
    fns = {
        "halfspaces": lambda z: zt.halfspaces(z),
        "contains": lambda z: zt.contains(z, z.center + 0.5),
        "intersects": lambda z: zt.intersects(z, zt.translate(z, jnp.ones(2))),
        "vertices": zt.vertices,
        "area": zt.area,
        "interval_hull": zt.interval_hull,
        "reduce_order": lambda z: zt.reduce_order(z, 3),
        "minkowski_sum": lambda z: zt.minkowski_sum(z, z),
        "linear_map": lambda z: zt.linear_map(jnp.eye(2) * 2.0, z),
        "translate": lambda z: zt.translate(z, jnp.ones(2)),
    }
    for name, fn in fns.items():
        out = jax.jit(fn)(z)
        for leaf in jax.tree_util.tree_leaves(out):
            assert np.all(np.isfinite(np.asarray(leaf, dtype=np.float64))), name
        vout = jax.vmap(fn)(z)
        for a, b in zip(jax.tree_util.tree_leaves(out), jax.tree_util.tree_leaves(vout)):
            np.testing.assert_allclose(np.asarray(a, np.float64), np.asarray(b, np.float64),
                                       rtol=1e-5, atol=1e-5, err_msg=name)


def test_wrong_dimension_is_rejected():
    with pytest.raises(ValueError, match="2-D"):
        zt.margin(zt.Zonotope(jnp.zeros(3), jnp.zeros((3, 2))), jnp.zeros(3))


_BOX = zt.Zonotope(jnp.zeros(2), jnp.eye(2))


@pytest.mark.parametrize("shape", [(1,), (3,), (4, 3), ()])
def test_points_must_be_2d(shape):
    pt = jnp.zeros(shape)
    with pytest.raises(ValueError, match=r"p must have shape \(\.\.\., 2\)"):
        zt.margin(_BOX, pt)
    with pytest.raises(ValueError, match=r"p must have shape \(\.\.\., 2\)"):
        zt.contains(_BOX, pt)
    with pytest.raises(ValueError, match=r"offset must have shape \(\.\.\., 2\)"):
        zt.translate(_BOX, pt)


@pytest.mark.parametrize("shape", [(1, 1), (3, 3), (2,), (2, 3)])
def test_linear_map_matrix_must_be_2x2(shape):
    with pytest.raises(ValueError, match=r"matrix must have shape \(\.\.\., 2, 2\)"):
        zt.linear_map(jnp.ones(shape), _BOX)


def test_list_fields_give_clear_type_error():
    z = zt.Zonotope(center=[0.0, 0.0], generators=[[1.0, 0.0], [0.0, 1.0]])
    with pytest.raises(TypeError, match=r"Zonotope.center must be an array.*jnp.asarray"):
        zt.margin(z, jnp.zeros(2))
    # numpy fields are arrays and keep working
    z = zt.Zonotope(np.zeros(2), np.eye(2))
    assert float(zt.margin(z, jnp.zeros(2))) == pytest.approx(-1.0)


@pytest.mark.parametrize("c_shape,g_shape", [((2,), (2,)), ((), (2, 1)), ((2,), ())])
def test_missing_axes_give_clear_value_error(c_shape, g_shape):
    z = zt.Zonotope(jnp.zeros(c_shape), jnp.zeros(g_shape))
    with pytest.raises(ValueError, match=r"generators of shape \(\.\.\., 2, n_g\)"):
        zt.area(z)


def test_zonotope_pytree_accepts_placeholder_leaves():
    # tree_unflatten with non-array leaves, tree.map to shapes, eval_shape and scan
    tdef = jax.tree_util.tree_structure(_BOX)
    assert jax.tree_util.tree_unflatten(tdef, [object(), None]).generators is None
    assert jax.tree.map(jnp.shape, _BOX).center == (2,)
    out = jax.eval_shape(lambda z: zt.margin(z, jnp.zeros(2)), _BOX)
    assert out.shape == ()
    _, ms = jax.lax.scan(lambda z, _: (zt.translate(z, jnp.ones(2)), zt.margin(z, jnp.zeros(2))),
                         _BOX, None, length=3)
    np.testing.assert_allclose(ms, [-1.0, 0.0, 1.0], atol=1e-6)


def test_zero_generators_is_a_point():
    c = jnp.array([1.0, 2.0])
    pt = zt.Zonotope(c, jnp.zeros((2, 0)))
    same = zt.Zonotope(c, jnp.zeros((2, 1)))  # the same set, one zero-length generator
    ps = jnp.array([[1.0, 2.0], [4.0, -2.0], [1.5, 2.0]])
    m = jax.jit(zt.margin)(pt, ps)
    np.testing.assert_allclose(m, [0.0, 4.0, 0.5], atol=1e-6)  # ||p - c||_inf
    np.testing.assert_allclose(m, zt.margin(same, ps), atol=1e-7)
    assert [bool(x) for x in zt.contains(pt, ps)] == [True, False, False]
    a, b = zt.halfspaces(pt)
    assert a.shape == (4, 2) and b.shape == (4,)
    v = zt.vertices(pt)
    assert v.shape == (2, 2)  # documented (2 max(n_g, 1), 2)
    np.testing.assert_allclose(v, [c, c])
    gr = jax.grad(lambda c, p: zt.margin(zt.Zonotope(c, jnp.zeros((2, 0))), p),
                  argnums=(0, 1))(c, ps[1])
    for x in gr:
        assert np.all(np.isfinite(np.asarray(x)))
    batch = zt.Zonotope(jnp.zeros((3, 2)), jnp.zeros((3, 2, 0)))
    assert jax.vmap(zt.margin)(batch, ps).shape == (3,)
    assert zt.vertices(batch).shape == (3, 2, 2)


@pytest.mark.parametrize("bad", [2.5, 3.0, "3", None, True])
def test_reduce_order_rejects_non_int_order(bad):
    with pytest.raises(TypeError, match="n_keep must be a static int >= 2"):
        zt.reduce_order(_BOX, bad)


def test_reduce_order_accepts_numpy_int():
    assert zt.reduce_order(_BOX, np.int64(3)).generators.shape == (2, 3)


def test_points_and_matrices_accept_array_likes():
    # lists, tuples and numpy arrays are accepted as jnp functions accept them
    ref = zt.margin(_BOX, jnp.array([3.0, 0.0]))
    assert float(zt.margin(_BOX, [3.0, 0.0])) == pytest.approx(float(ref)) == pytest.approx(2.0)
    assert float(zt.margin(_BOX, (3.0, 0.0))) == pytest.approx(2.0)
    assert [bool(x) for x in zt.contains(_BOX, [[0.5, 0.5], [2.0, 0.0]])] == [True, False]
    np.testing.assert_allclose(zt.translate(_BOX, [1.0, -1.0]).center, [1.0, -1.0])
    np.testing.assert_allclose(zt.linear_map([[2.0, 0.0], [0.0, 3.0]], _BOX).generators,
                               [[2.0, 0.0], [0.0, 3.0]])
    np.testing.assert_allclose(zt.linear_map(np.eye(2), _BOX).generators, np.eye(2))


def test_point_lists_of_tracers_accepted_under_jit():
    out = jax.jit(lambda a, b: zt.translate(_BOX, [a, b]).center)(1.0, 2.0)
    np.testing.assert_allclose(out, [1.0, 2.0])
    m = jax.jit(lambda a: zt.margin(_BOX, [a, 0.0]))(3.0)
    assert float(m) == pytest.approx(2.0)
