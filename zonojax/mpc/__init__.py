"""ESN-MPC: the paper's zonotope-constrained footstep planner, solved in JAX (DESIGN §6)."""

from zonojax.mpc._batch import solve_batch
from zonojax.mpc._derivatives import plan_jacobian, plan_jvp
from zonojax.mpc._implicit import solve_implicit
from zonojax.mpc._nlp import (
    Geometry,
    Margins,
    clearance,
    first_displacement,
    plan_cost,
    plan_geometry,
    plan_margins,
    rollout,
)
from zonojax.mpc._passes import solve
from zonojax.mpc._problem import (
    BRAKE,
    COST_WEIGHTS,
    FEASIBLE,
    INFEASIBLE,
    RECOVERY,
    SOLVED,
    STALLED,
    STATUS_NAMES,
    MPCConfig,
    MPCProblem,
    Multipliers,
    Solution,
    Stats,
    WarmStart,
    cost_weights,
    make_problem,
    problem_batch_axes,
    shift_warm_start,
    zero_multipliers,
)
from zonojax.mpc._reference import ReferenceSolver
from zonojax.mpc._scenarios import demo_params, random_problem, stack_problems

__all__ = [
    "BRAKE",
    "COST_WEIGHTS",
    "FEASIBLE",
    "INFEASIBLE",
    "RECOVERY",
    "SOLVED",
    "STALLED",
    "STATUS_NAMES",
    "Geometry",
    "MPCConfig",
    "MPCProblem",
    "Margins",
    "Multipliers",
    "ReferenceSolver",
    "Solution",
    "Stats",
    "WarmStart",
    "clearance",
    "cost_weights",
    "demo_params",
    "first_displacement",
    "make_problem",
    "plan_cost",
    "plan_geometry",
    "plan_jacobian",
    "plan_jvp",
    "plan_margins",
    "problem_batch_axes",
    "random_problem",
    "rollout",
    "shift_warm_start",
    "solve",
    "solve_batch",
    "solve_implicit",
    "stack_problems",
    "zero_multipliers",
]
