"""Shared brute-force checks for the MPC tests."""

import jax
import jax.numpy as jnp

from zonojax import mpc


def cheapest_feasible_nearby(prob, cfg, u, radius=0.02, samples=4000):
    """Lowest cost among random feasible plans within ``radius`` (per input) of ``u``."""
    lo, hi = jnp.asarray(cfg.lip.u_lower), jnp.asarray(cfg.lip.u_upper)
    d = jax.random.uniform(jax.random.PRNGKey(0), (samples,) + u.shape, minval=-radius,
                           maxval=radius)
    cand = jnp.clip(u[None] + d, lo, hi)

    def cost_and_violation(c):
        m = mpc.plan_margins(prob, cfg, c)
        parts = [jnp.max(m.velocity), jnp.max(m.containment), jnp.max(m.input)]
        if m.collision.size:
            parts.append(jnp.max(m.collision))
        return mpc.plan_cost(prob, cfg, c), jnp.max(jnp.stack(parts))

    costs, viol = jax.jit(jax.vmap(cost_and_violation))(cand)
    return float(jnp.min(jnp.where(viol <= 0.0, costs, jnp.inf)))
