"""``zonojax demo``: the geometry and the LIP model, drawn and checked."""

from __future__ import annotations

import math
from pathlib import Path


def register(sub) -> None:
    p = sub.add_parser("demo", help="draw zonotopes, a Minkowski sum, an intersection test and "
                                    "an LIP rollout to a PNG")
    p.add_argument("--out", default="demo.png",
                   help="output PNG (default demo.png); an existing folder gets demo.png in "
                        "it, a name without a suffix gets .png")
    p.set_defaults(func=run)


def output_path(out) -> Path:
    """Where ``--out`` makes the picture go: ``out/demo.png`` for an existing folder,
    ``out.png`` for a name without a suffix (what matplotlib would write), else ``out``;
    checked to be writable-looking before any work is done."""
    path = Path(out).expanduser()
    if path.is_dir():
        path = path / "demo.png"
    elif not path.suffix:
        path = path.with_name(path.name + ".png")
    if not path.parent.is_dir():
        raise FileNotFoundError(f"--out: folder {str(path.parent)!r} does not exist")
    return path


def run(args) -> int:
    out = output_path(args.out)
    import jax.numpy as jnp
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from zonojax import lip
    from zonojax import zonotope as zt
    from zonojax.viz import draw_trajectory, draw_zonotopes

    a = zt.Zonotope(jnp.array([0.0, 0.0]), jnp.array([[1.0, 0.4, 0.2], [0.0, 0.6, -0.3]]))
    b = zt.Zonotope(jnp.array([1.9, 0.6]), jnp.array([[0.5, 0.1], [0.2, 0.7]]))
    c = zt.translate(b, jnp.array([1.5, 0.0]))
    s = zt.minkowski_sum(a, b)
    checks = []
    area_sum = float(zt.area(s))
    checks.append(("area(A (+) B) >= area(A) + area(B)",
                   area_sum >= float(zt.area(a)) + float(zt.area(b))))
    checks.append(("A intersects B", bool(zt.intersects(a, b))))
    checks.append(("A does not intersect B + (1.5, 0)", not bool(zt.intersects(a, c))))
    verts = np.asarray(zt.vertices(a))
    checks.append(("every vertex of A is on its boundary",
                   bool(np.all(np.abs(np.asarray(zt.margin(a, verts))) < 1e-5))))
    checks.append(("centre of A is inside A", bool(zt.contains(a, a.center))))

    params = lip.LIPParams()
    x0 = jnp.array([0.0, 0.0, 0.5, 0.0])
    # the foot placement that keeps 0.5 m/s from step to step (v+ = v); the LIP is unstable,
    # so float32 rounding grows ~3.5x a step: check loosely, over 8 steps
    u_f = lip.steady_foot(params, 0.5)
    us = jnp.tile(jnp.array([[u_f, math.radians(10.0)]]), (8, 1))
    xs = np.asarray(lip.rollout(params, x0, us))
    step_ok = np.allclose(xs[1], np.asarray(lip.step(params, x0, us[0])))
    checks.append(("LIP rollout starts with a step", bool(step_ok)))
    checks.append(("LIP keeps 0.5 m/s with the steady-state foot placement",
                   bool(np.allclose(xs[:, 2], 0.5, atol=1e-2))))

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    draw_zonotopes(ax1, a, color="tab:blue", label="A")
    draw_zonotopes(ax1, b, color="tab:green", label="B (intersects A)")
    draw_zonotopes(ax1, c, color="tab:red", label="B + (1.5, 0) (disjoint)")
    draw_zonotopes(ax1, s, color="tab:gray", alpha=0.15, label="A (+) B")
    ax1.set_aspect("equal")
    ax1.legend(loc="upper left", fontsize=8)
    ax1.set_title("Zonotopes, Minkowski sum, Guibas intersection test")
    draw_trajectory(ax2, xs[:, :2], color="tab:cyan", label="CoM at contact")
    ax2.quiver(xs[:, 0], xs[:, 1], np.cos(xs[:, 3]), np.sin(xs[:, 3]), scale=25, width=0.004)
    ax2.set_aspect("equal")
    ax2.set_title(f"LIP rollout: 0.5 m/s (u_f = {u_f:.3f} m), 10 deg per step")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    for name, ok in checks:
        print(f"[{'ok' if ok else 'FAIL'}] {name}")
    print(f"wrote {out}")
    return 0 if all(ok for _, ok in checks) else 1
