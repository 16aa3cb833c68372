"""Stand-in networks and random planning scenarios (tests, benchmarks, examples)."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from zonojax.data import DT
from zonojax.models import N_ZONOTOPES, init_esn, init_ppn
from zonojax.mpc._problem import MPCProblem, make_problem


def _passthrough(tree, in_index, sign, centre_scale, bias, gain, rng):
    """Rewrite an MLP parameter subtree so that its output is ``bias`` plus, for every
    zonotope ``i``, centre ``+= centre_scale[i] * sign * x[in_index]`` exactly (ReLU pairs
    ``relu(x) - relu(-x) = x`` carry the 2-vector through the hidden layers), plus
    ``gain`` times a random MLP of everything (so every input still matters a little).
    ``centre_scale`` may be ``None`` for a plain 2-vector output ``sign * x[in_index]``.
    """
    out = {}
    n = len(tree)
    for i in range(n):
        k = np.asarray(tree[f"dense_{i}"]["kernel"], np.float64) * (gain if i == n - 1 else 1.0)
        b = np.zeros_like(np.asarray(tree[f"dense_{i}"]["bias"], np.float64))
        if i == 0:
            k[:, :4] = 0.0
            k[in_index[0], 0], k[in_index[1], 1] = 1.0, 1.0
            k[in_index[0], 2], k[in_index[1], 3] = -1.0, -1.0
        elif i < n - 1:
            k[:4, :] = 0.0
            k[:, :4] = 0.0
            k[np.arange(4), np.arange(4)] = 1.0
        else:
            k[:4, :] = 0.0
            if centre_scale is None:
                k[:, :2] = 0.0
                k[0, 0], k[1, 1], k[2, 0], k[3, 1] = sign, sign, -sign, -sign
            else:
                for z, c in enumerate(centre_scale):
                    col = z * 10
                    k[0, col], k[2, col] = sign * c, -sign * c
                    k[1, col + 1], k[3, col + 1] = sign * c, -sign * c
                b = np.asarray(bias, np.float64)
        out[f"dense_{i}"] = {"kernel": jnp.asarray(k, jnp.float32), "bias": jnp.asarray(b, jnp.float32)}
    return out


def _bias(gens):
    """70-vector ``[c_x, c_y, g_1x, g_1y, ..., g_4x, g_4y] x 7`` with zero centres."""
    row = np.concatenate([[0.0, 0.0], np.asarray(gens).T.reshape(-1)])
    return np.tile(row, N_ZONOTOPES)


def demo_params(key=None, ego_gen=0.3, ped_gen=0.1, gain=0.02):
    """Untrained, hand-built stand-ins for PPN and ESN: constant-velocity zonotopes.

    Built from random ``init_ppn`` / ``init_esn`` parameters with the same tree. ESN's
    zonotope ``i`` is centred at ``(i + 1.5) dp`` (``dp`` = its ``E_nxt`` input, the
    robot's next displacement: the midpoint of waypoints ``i`` and ``i+1`` at constant
    velocity) with generators of length ``ego_gen``; PPN's at ``(i + 1.5) v`` with ``v``
    the pedestrian's last observed displacement and generators ``ped_gen``. ReLU pairs carry
    the inputs through Table I's layers exactly; ``gain`` times the random last layer adds a
    small dependence on every other input. For tests and benchmarks until trained weights
    are shipped; ``load_pretrained`` replaces them with no other change.
    Returns ``(ppn_params, esn_params)``.
    """
    key = jax.random.PRNGKey(0) if key is None else key
    k1, k2 = jax.random.split(key)
    ppn, esn = init_ppn(k1), init_esn(k2)
    box = np.array([[1.0, 0.0, 0.5, 0.5], [0.0, 1.0, 0.5, -0.5]])
    # zonojax.models already centres zonotope i at (i + 1.5) v (constant velocity) plus the
    # accumulated raw offsets, so the stand-ins output zero offsets (plus the small random part)
    mid = [0.0] * N_ZONOTOPES
    pp = jax.tree_util.tree_map(lambda a: a, ppn["params"])
    ep = jax.tree_util.tree_map(lambda a: a, esn["params"])
    # PPN: flat past (16) rows 12, 13 = past[-2] - current = -v
    pp["E_ped"] = _passthrough(ppn["params"]["E_ped"], (12, 13), 1.0, None, None, 1.0, None)
    pp["P_future"] = _passthrough(ppn["params"]["P_future"], (0, 1), -1.0, mid,
                                  _bias(ped_gen * box), gain, None)
    # ESN: E_nxt carries dp; the condition is [E_goal (2), E_future (16), E_nxt (2)]
    ep["E_nxt"] = _passthrough(esn["params"]["E_nxt"], (0, 1), 1.0, None, None, 1.0, None)
    ep["D_latent"] = _passthrough(esn["params"]["D_latent"], (18, 19), 1.0, mid,
                                  _bias(ego_gen * box), gain, None)
    return {"params": pp}, {"params": ep}


def random_problem(rng: np.random.Generator, ppn_params, esn_params, n_peds: int,
                   max_pedestrians: int, *, goal=(10.0, 10.0), edge_cases: bool = False,
                   dtype=None) -> MPCProblem:
    """A random scenario in the paper's setting (DESIGN §7) with ``n_peds`` pedestrians
    within 4 m of the robot, walking in straight lines at 0-1.5 m/s (histories of 8
    positions, 0.4 s apart).

    With ``edge_cases`` some draws are degenerate on purpose: a pedestrian on top of the
    robot, the goal behind the robot or on top of it, an unreachable goal 1 km away,
    the robot at its speed bounds, motionless pedestrians.
    """
    x0 = np.array([rng.uniform(0, 1), rng.uniform(0, 13), rng.uniform(0, 0.8),
                   rng.uniform(-0.6, 1.4)])
    goal = np.asarray(goal, float)
    r = rng.uniform(0.5, 4.0, n_peds)
    ang = rng.uniform(-np.pi, np.pi, n_peds)
    cur = x0[:2] + np.stack([r * np.cos(ang), r * np.sin(ang)], -1)
    speed = rng.uniform(0, 1.5, n_peds)
    hd = rng.uniform(-np.pi, np.pi, n_peds)
    vel = np.stack([speed * np.cos(hd), speed * np.sin(hd)], -1) * DT
    if edge_cases:
        kind = rng.integers(0, 8)
        if kind == 0 and n_peds:
            cur[0] = x0[:2]  # on top of the robot
        elif kind == 1:
            goal = x0[:2] - 3.0 * np.array([np.cos(x0[3]), np.sin(x0[3])])  # behind
        elif kind == 2:
            goal = x0[:2] + np.array([1000.0, -700.0])  # unreachable
        elif kind == 3:
            goal = x0[:2].copy()  # already there
        elif kind == 4:
            x0[2] = rng.choice([-0.1, 1.0])  # at the speed bounds
        elif kind == 5:
            vel[:] = 0.0  # motionless crowd
        elif kind == 6:
            x0[3] = rng.uniform(-20, 20)  # heading far outside (-pi, pi]
    hist = cur[:, None, :] + vel[:, None, :] * np.arange(-7, 1)[None, :, None]
    return make_problem(x0, goal, hist.reshape(n_peds, 8, 2), ppn_params, esn_params,
                        max_pedestrians=max_pedestrians, dtype=dtype)


def stack_problems(problems) -> MPCProblem:
    """Stack problems (same ``P``, shared network parameters) for ``solve_batch``."""
    problems = list(problems)
    if not problems:
        raise ValueError("stack_problems needs at least one problem")
    first = problems[0]
    for i, p in enumerate(problems):
        if jnp.ndim(p.x0) != 1:
            raise ValueError(f"stack_problems: problem {i} is already batched (x0 "
                             f"{jnp.shape(p.x0)}); pass single problems (make_problem)")
        if p.max_pedestrians != first.max_pedestrians:
            raise ValueError(f"stack_problems: problem {i} has max_pedestrians="
                             f"{p.max_pedestrians}, problem 0 has {first.max_pedestrians}; "
                             "build them with the same max_pedestrians")
    # each distinct problem once (a batch that repeats problems, as benchmarks do, is a
    # gather of the distinct ones), stacked on the host and sent in one transfer: a
    # jnp.stack over B operands compiles a B-operand concatenate, whose cost grows faster
    # than B (13 s for 1 024 problems)
    slot, distinct = {}, []
    for p in problems:
        if id(p) not in slot:
            slot[id(p)] = len(distinct)
            distinct.append(p)
    index = np.fromiter((slot[id(p)] for p in problems), np.int32, len(problems))
    repeated = len(distinct) < len(problems)

    def stk(name):
        leaves = [getattr(p, name) for p in distinct]
        if any(isinstance(x, jax.core.Tracer) for x in leaves):
            out = jnp.stack(leaves)
            return out[jnp.asarray(index)] if repeated else out
        out = np.stack([np.asarray(x) for x in jax.device_get(leaves)])
        return jnp.asarray(out[index] if repeated else out)

    return MPCProblem(stk("x0"), stk("goal"), stk("ped_history"), stk("ped_mask"),
                      first.ppn_params, first.esn_params, stk("ppn_latent"), stk("esn_latent"),
                      stk("w_pos"), stk("w_heading"), stk("v_terminal"))
