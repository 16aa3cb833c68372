"""Env-steps/s of the adapted Digit v3: C MuJoCo (single thread, ``mujoco.rollout`` threads)
vs MJX (``vmap`` over worlds), side by side in one run; MJX compile time reported separately.

    python experiments/bench_fullorder.py --worlds 1024 4096 --json bench.json   # GPU machine
    python experiments/bench_fullorder.py --worlds 4 --mjx-steps 5 --json bench_cpu.json  # CPU

An env-step is one 1 ms physics step of one world (adapted model: foot-floor contacts only,
Newton, 4 iterations).  Open-loop: every world holds the standing pose's gravity-compensating
controls, starting from the standing pose (so contacts stay active).  ``--closed-loop`` also
times MJX with the JAX walking controller in the loop (controller + physics per step).
Each timing is the median of ``--repeats`` runs after one warm-up.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
from _timing import first_and_median, timed


def median_time(fn, repeats):
    """Warm median (s) of ``fn()`` after one untimed call."""
    return first_and_median(fn, (), repeats)[2]


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--worlds", type=int, nargs="+", default=[1024])
    ap.add_argument("--c-steps", type=int, default=2000)
    ap.add_argument("--rollout-worlds", type=int, default=64)
    ap.add_argument("--rollout-steps", type=int, default=200)
    ap.add_argument("--mjx-steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--closed-loop", action="store_true")
    ap.add_argument("--skip-c", action="store_true")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)

    import jax
    import jax.numpy as jnp
    import mujoco
    from mujoco import mjx

    from zonojax.fullorder import Command, control, init_ctrl_state, make_sim

    sim = make_sim()
    m = sim.model
    q0 = sim.qpos_stand
    cs0 = init_ctrl_state(sim.setup, jnp.asarray(q0, jnp.float32), walking=False)
    u0, _ = control(
        sim.setup,
        sim.cfg,
        cs0,
        jnp.asarray(q0, jnp.float32),
        jnp.zeros(m.nv, jnp.float32),
        Command(jnp.float32(0), jnp.float32(0)),
        m.opt.timestep,
    )
    u0 = np.asarray(u0, np.float64)
    out = {
        "machine": {
            "device": str(jax.devices()[0]),
            "backend": jax.default_backend(),
            "cpus": os.cpu_count(),
            "mujoco": mujoco.__version__,
        },
        "timestep": m.opt.timestep,
        "results": [],
    }
    print(json.dumps(out["machine"]))

    if not args.skip_c:
        d = mujoco.MjData(m)

        def c_single():
            d.qpos[:] = q0
            d.qvel[:] = 0
            d.ctrl[:] = u0
            for _ in range(args.c_steps):
                mujoco.mj_step(m, d)

        t = median_time(c_single, args.repeats)
        r = {
            "name": "C MuJoCo, 1 thread",
            "worlds": 1,
            "steps": args.c_steps,
            "run_s": t,
            "env_steps_per_s": args.c_steps / t,
        }
        out["results"].append(r)
        print(r, flush=True)

        from mujoco import rollout

        nthread = os.cpu_count() or 1
        datas = [mujoco.MjData(m) for _ in range(nthread)]
        dd = mujoco.MjData(m)
        dd.qpos[:] = q0
        state0 = np.zeros(mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_FULLPHYSICS))
        mujoco.mj_getState(m, dd, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)
        B = args.rollout_worlds
        init = np.repeat(state0[None], B, 0)
        ctrl = np.broadcast_to(u0, (B, args.rollout_steps, m.nu)).copy()

        def c_roll():
            rollout.rollout([m] * B, datas, init, ctrl, persistent_pool=True)

        t = median_time(c_roll, args.repeats)
        steps = B * args.rollout_steps
        r = {
            "name": f"C MuJoCo, mujoco.rollout {nthread} threads",
            "worlds": B,
            "steps": args.rollout_steps,
            "run_s": t,
            "env_steps_per_s": steps / t,
        }
        out["results"].append(r)
        print(r, flush=True)

    mx = mjx.put_model(m)
    d0 = mjx.make_data(mx)
    dtype = d0.qpos.dtype
    for B in args.worlds:
        data = jax.vmap(
            lambda _: d0.replace(qpos=jnp.asarray(q0, dtype), ctrl=jnp.asarray(u0, dtype))
        )(jnp.arange(B))
        K = args.mjx_steps

        @jax.jit
        def run(d):
            return jax.lax.fori_loop(0, K, lambda i, dd: jax.vmap(lambda x: mjx.step(mx, x))(dd), d)  # noqa: B023

        comp, t_comp = timed(lambda: run.lower(data).compile())  # noqa: B023
        t = median_time(lambda: jax.block_until_ready(comp(data)), args.repeats)  # noqa: B023
        r = {
            "name": "MJX open loop",
            "worlds": B,
            "steps": K,
            "compile_s": t_comp,
            "run_s": t,
            "env_steps_per_s": B * K / t,
        }
        out["results"].append(r)
        print(r, flush=True)
        if args.closed_loop:
            setup, cfg = sim.setup, sim.cfg
            cs = jax.vmap(lambda _: cs0)(jnp.arange(B))
            cmd = Command(*(jnp.zeros(B, jnp.float32) for _ in range(3)))
            ctl = jax.vmap(lambda c, qp, qv, cm: control(setup, cfg, c, qp, qv, cm, m.opt.timestep))  # noqa: B023

            @jax.jit
            def run_cl(d, c):
                def body(i, x):
                    dd, cc = x
                    u, cc = ctl(cc, dd.qpos, dd.qvel, cmd)  # noqa: B023
                    dd = dd.replace(ctrl=u.astype(dtype))
                    return jax.vmap(lambda y: mjx.step(mx, y))(dd), cc

                return jax.lax.fori_loop(0, K, body, (d, c))  # noqa: B023

            comp, t_comp = timed(lambda: run_cl.lower(data, cs).compile())  # noqa: B023
            t = median_time(lambda: jax.block_until_ready(comp(data, cs)), args.repeats)  # noqa: B023
            r = {
                "name": "MJX closed loop (JAX controller + physics)",
                "worlds": B,
                "steps": K,
                "compile_s": t_comp,
                "run_s": t,
                "env_steps_per_s": B * K / t,
            }
            out["results"].append(r)
            print(r, flush=True)
    base = out["results"][0]["env_steps_per_s"] if out["results"] else None
    if base:
        for r in out["results"]:
            r["ratio_vs_c_single"] = r["env_steps_per_s"] / base
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)
    for r in out["results"]:
        print(
            f"{r['name']:48s} worlds {r['worlds']:5d}  {r['env_steps_per_s']:12.0f} env-steps/s"
            f"  x{r.get('ratio_vs_c_single', float('nan')):.2f}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
