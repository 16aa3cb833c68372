"""The ESN-MPC NLP in CasADi, solved by IPOPT: the authors' toolchain, as a reference.

Optional: needs the ``[reference]`` extra (``pip install zonojax[reference]``, i.e.
``casadi``), imported when a :class:`ReferenceSolver` is built, not with ``zonojax.mpc``.

The NLP is the one :func:`zonojax.mpc.solve` solves (``_nlp.py``), built from the
same network parameters: the PPN and ESN are written as CasADi expressions (dense layers
and ``fmax(0, .)``) of the decision variables, the containment constraint as both signed
rows of every facet pair (the same set, smooth), the pedestrian constraint as the exact
``mmax`` of its facet rows. One :class:`ReferenceSolver` is built per crowd size and
reused for every scenario (scenario data, the cost weights included, are NLP parameters).
"""

from __future__ import annotations

import math
import time

import numpy as np

from zonojax import lip as lipmod
from zonojax.models import LATENT_DIM, N_GENERATORS, N_ZONOTOPES, OBS_LEN


def _casadi():
    try:
        import casadi
    except ImportError as err:  # pragma: no cover - the extra is installed in CI
        raise ImportError("the IPOPT reference needs casadi: pip install 'zonojax[reference]'"
                          ) from err
    return casadi


def _np_tree(tree):
    return {k: (_np_tree(v) if isinstance(v, dict) else np.asarray(v, np.float64))
            for k, v in dict(tree).items()}


def _mlp(ca, tree, x):
    """A flax MLP subtree applied to the column ``x``."""
    n = len(tree)
    for i in range(n):
        k, b = tree[f"dense_{i}"]["kernel"], tree[f"dense_{i}"]["bias"]
        x = ca.mtimes(ca.DM(k.T), x) + ca.DM(b)
        if i < n - 1:
            x = ca.fmax(x, 0)
    return x


def _decode(ca, raw, velocity):
    """70 outputs -> 7 (centre (2,), generator list of 4 (2,) columns), with the centres
    as ``zonojax.models`` reads them: residuals around constant ``velocity``, accumulated,
    ``c_i = (i + 1.5) v + sum_{j <= i} d_j``."""
    out = []
    offset = 0
    for z in range(N_ZONOTOPES):
        r = raw[z * 10:(z + 1) * 10]
        offset = offset + r[0:2]
        out.append(((z + 1.5) * velocity + offset,
                    [r[2 + 2 * j:4 + 2 * j] for j in range(N_GENERATORS)]))
    return out


def _ppn(ca, pp, past_flat, robot_next, z):
    """``past_flat``: the 8 positions relative to the current one, ``[x_0, y_0, x_1, ...]``."""
    velocity = past_flat[2 * OBS_LEN - 2:2 * OBS_LEN] - past_flat[2 * OBS_LEN - 4:2 * OBS_LEN - 2]
    cond = ca.vertcat(_mlp(ca, pp["E_ped"], past_flat), _mlp(ca, pp["E_nxt"], robot_next))
    end_hat = (N_ZONOTOPES + 1) * velocity + _mlp(ca, pp["D_latent"], ca.vertcat(cond, z))
    raw = _mlp(ca, pp["P_future"], ca.vertcat(cond, _mlp(ca, pp["E_end"], end_hat), end_hat))
    return _decode(ca, raw, velocity)


def _esn(ca, ep, goal, nb_flat, ego_next, z):
    cond = ca.vertcat(_mlp(ca, ep["E_goal"], goal), _mlp(ca, ep["E_future"], nb_flat),
                      _mlp(ca, ep["E_nxt"], ego_next))
    return _decode(ca, _mlp(ca, ep["D_latent"], ca.vertcat(cond, z)), ego_next)


def _signed_rows(ca, center, gens, p):
    """Both signed half-space rows of every facet pair: ``+-n_i.(p - c) - h_i``."""
    rows = []
    for g in gens:
        sq = g[0] ** 2 + g[1] ** 2
        nrm = ca.vertcat(-g[1], g[0]) / ca.sqrt(ca.fmax(sq, 1e-18))
        h = 0
        for gj in gens:
            h = h + ca.fabs(ca.dot(nrm, gj))
        d = ca.dot(nrm, p - center)
        ok = sq > 1e-18
        rows.append(ca.if_else(ok, d - h, -1.0))
        rows.append(ca.if_else(ok, -d - h, -1.0))
    return rows


class ReferenceSolver:
    """IPOPT on the ESN-MPC NLP for ``n_peds`` pedestrians (built once, reused).

    Args:
      ppn_params, esn_params: the same parameter trees :class:`MPCProblem` holds.
      n_peds: number of pedestrian slots (masked slots are inactive).
      config: :class:`zonojax.mpc.MPCConfig` (horizon, bounds, body, margin); the cost
        weights are NLP parameters, read from each problem (``MPCProblem.w_pos``,
        ``w_heading``, ``v_terminal``), so one built solver serves any weights.
      max_iter: IPOPT iteration cap (the authors used 50).
      ipopt_options: extra IPOPT options.
    """

    def __init__(self, ppn_params, esn_params, n_peds: int, config=None, max_iter: int = 50,
                 ipopt_options: dict | None = None):
        from zonojax.mpc._problem import MPCConfig

        cfg = config or MPCConfig()
        if cfg.safety_distance is not None:
            raise ValueError("ReferenceSolver builds the paper's pedestrian rows only; got "
                             f"MPCConfig(safety_distance={cfg.safety_distance!r}): compare "
                             "with safety_distance=None")
        ca = _casadi()
        self.ca = ca
        self.config = cfg
        self.n_peds = n_peds
        pp = _np_tree(ppn_params["params"])
        ep = _np_tree(esn_params["params"])
        n, lip, i0 = cfg.horizon, cfg.lip, cfg.zonotope_index
        w = ca.SX.sym("u", 2 * n)
        x0 = ca.SX.sym("x0", 4)
        goal = ca.SX.sym("goal", 2)
        th_goal = ca.SX.sym("theta_goal")
        hist = ca.SX.sym("hist", n_peds * OBS_LEN * 2)
        mask = ca.SX.sym("mask", n_peds)
        zp = ca.SX.sym("zp", n_peds * LATENT_DIM)
        ze = ca.SX.sym("ze", LATENT_DIM)
        w_pos, w_heading, v_terminal = (ca.SX.sym(k) for k in ("w_pos", "w_heading",
                                                               "v_terminal"))
        params = ca.vertcat(x0, goal, th_goal, hist, mask, zp, ze, w_pos, w_heading, v_terminal)
        # LIP rollout
        co = lipmod.step_coefficients(lip)
        a, b = co.a, co.b
        px, py, v, th = x0[0], x0[1], x0[2], x0[3]
        pos, vel = [], []
        for q in range(n):
            uf, ud = w[2 * q], w[2 * q + 1]
            dx = a * v + b * uf
            if q == 0:
                dp = ca.vertcat(dx * ca.cos(th), dx * ca.sin(th))
            px, py = px + dx * ca.cos(th), py + dx * ca.sin(th)
            v = co.c * v - co.k * uf
            th = th + ud
            pos.append(ca.vertcat(px, py))
            vel.append(v)
        cost = (w_pos * ((px - goal[0]) ** 2 + (py - goal[1]) ** 2 + (v - v_terminal) ** 2)
                + w_heading * (th - th_goal) ** 2)
        p0 = x0[0:2]
        # pedestrians (PPN on the MPC's first displacement)
        peds, nb = [], ca.SX.zeros(OBS_LEN * 2)
        for k in range(n_peds):
            hk = ca.reshape(hist[k * 16:(k + 1) * 16], 2, OBS_LEN)  # columns = positions
            cur = hk[:, OBS_LEN - 1]
            past = ca.reshape(hk - ca.repmat(cur, 1, OBS_LEN), 16, 1)
            zk = _ppn(ca, pp, past, dp, zp[k * LATENT_DIM:(k + 1) * LATENT_DIM])
            zk = [(c + cur, g) for c, g in zk]
            peds.append(zk)
            pts = [cur - p0] + [c - p0 for c, _ in zk]
            nb = nb + mask[k] * ca.vertcat(*[ca.vertcat(p[0], p[1]) for p in pts])
        ego = _esn(ca, ep, goal - p0, nb, dp, ze)
        body = [ca.DM([cfg.body_half_width, 0.0]), ca.DM([0.0, cfg.body_half_width])]
        g_rows, lbg, ubg = [], [], []
        for q in range(n):  # velocity
            g_rows += [vel[q]]
            lbg += [lip.v_bounds[0]]
            ubg += [lip.v_bounds[1]]
        for q in range(n):  # containment
            c, gens = ego[i0 + q]
            c = c + p0
            rows = _signed_rows(ca, c, gens + body, pos[q])
            g_rows += rows
            lbg += [-ca.inf] * len(rows)
            ubg += [0.0] * len(rows)
        for k in range(n_peds):  # collision
            for q in range(n):
                c, gens = ego[i0 + q]
                ck, gk = peds[k][i0 + q]
                rows = _signed_rows(ca, c + p0, gens + body + gk, ck)
                marg = ca.mmax(ca.vertcat(*rows))
                g_rows += [mask[k] * (cfg.safety_margin - marg)]
                lbg += [-ca.inf]
                ubg += [0.0]
        self._n_rows = (n, len(g_rows))
        n_cont_rows = 2 * 6
        self._g_fun = ca.Function("g", [w, params], [ca.vertcat(*g_rows)])
        self._layout = (n, n_cont_rows)
        if cfg.ped_penalty is not None:
            raise ValueError("the reference solves the hard-constrained NLP (ped_penalty=None)")
        opts = {"ipopt.max_iter": max_iter, "ipopt.print_level": 0, "print_time": False,
                "ipopt.sb": "yes"}
        opts.update({f"ipopt.{k}": v for k, v in (ipopt_options or {}).items()})
        nlp = {"x": w, "p": params, "f": cost, "g": ca.vertcat(*g_rows)}
        self.solver = ca.nlpsol("esn_mpc", "ipopt", nlp, opts)
        self.lbg, self.ubg = np.array(lbg, float), np.array(ubg, float)
        self.lbx = np.tile(np.asarray(lip.u_lower, float), n)
        self.ubx = np.tile(np.asarray(lip.u_upper, float), n)

    def parameters(self, problem) -> np.ndarray:
        """The NLP parameter vector of an :class:`MPCProblem` (same sensing-radius rule)."""
        cfg = self.config
        x0 = np.asarray(problem.x0, float)
        goal = np.asarray(problem.goal, float)
        hist = np.asarray(problem.ped_history, float)
        if hist.shape[0] != self.n_peds:
            raise ValueError(f"problem has {hist.shape[0]} pedestrian slots, solver {self.n_peds}")
        mask = np.array(problem.ped_mask, bool)
        if cfg.sensing_radius is not None:
            mask &= np.linalg.norm(hist[:, -1] - x0[:2], axis=-1) <= cfg.sensing_radius
        d = goal - x0[:2]
        bearing = math.atan2(d[1], d[0])
        th_goal = x0[3] + math.atan2(math.sin(bearing - x0[3]), math.cos(bearing - x0[3]))
        # hist[k] as a 2 x 8 column-major block: x0, y0, x1, y1, ...
        weights = [float(np.asarray(getattr(problem, k), float))
                   for k in ("w_pos", "w_heading", "v_terminal")]
        return np.concatenate([x0, goal, [th_goal], hist.reshape(-1), mask.astype(float),
                               np.asarray(problem.ppn_latent, float).reshape(-1),
                               np.asarray(problem.esn_latent, float), weights])

    def constraint_values(self, problem, u) -> dict:
        """Constraint values of the plan ``u (N, 2)`` from the CasADi expressions, in the
        layout of :class:`zonojax.mpc.Margins`: ``containment (N,)`` (max over the facet
        rows), ``collision (P, N)``."""
        n, rows = self._layout
        g = np.asarray(self._g_fun(np.asarray(u, float).reshape(-1),
                                   self.parameters(problem))).reshape(-1)
        cont = g[n:n + n * rows].reshape(n, rows).max(axis=1)
        coll = g[n + n * rows:].reshape(self.n_peds, n)
        return {"velocity": g[:n], "containment": cont, "collision": coll}

    def solve(self, problem, u0=None) -> dict:
        """Solve; returns ``{u (N, 2), cost, success, status, iterations, solve_time_s}``.

        ``u0``: initial guess ``(N, 2)`` (default: the same cold start as ``solve``).
        """
        from zonojax.mpc._nlp import cold_start, make_context

        n = self.config.horizon
        if u0 is None:
            u0 = np.asarray(cold_start(make_context(problem, self.config), self.config))
        x_init = np.clip(np.asarray(u0, float).reshape(-1), self.lbx, self.ubx)
        p = self.parameters(problem)
        t0 = time.perf_counter()
        res = self.solver(x0=x_init, p=p, lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        dt = time.perf_counter() - t0
        st = self.solver.stats()
        return {"u": np.asarray(res["x"]).reshape(n, 2), "cost": float(res["f"]),
                "success": bool(st.get("success", False)),
                "status": str(st.get("return_status", "")),
                "iterations": int(st.get("iter_count", -1)), "solve_time_s": dt,
                "g": np.asarray(res["g"]).reshape(-1)}
