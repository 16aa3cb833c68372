"""``zonojax plan``: one ESN-MPC solve from a JSON scenario.

Scenario schema (metres, radians, global frame)::

    {
      "robot": {"x": 0.0, "y": 6.0, "v": 0.4, "theta": 0.0},
      "goal": [10.0, 10.0],
      "pedestrians": [[[x, y], ... 8 observed positions, oldest first], ...],
      "options": {                       # all optional
        "max_pedestrians": 32,           # padded crowd size (fixed -> no recompilation)
        "networks": "pretrained" | "demo",   # default: pretrained if shipped, else demo
        "holdout": "univ",
        "ped_penalty": null, "safety_margin": 0.0, "sensing_radius": 4.0, "max_iter": 50,
        "safety_distance": null,         # d (m): keep it from the predicted zonotopes
        "prediction_inflation": 0.0, "clearance_growth": 0.0,   # with safety_distance
        "speed_inflation": 0.0, "recovery_horizon": 0,          # with safety_distance
        "w_pos": 3.0, "w_heading": 1.0, "v_terminal": 0.0,      # the cost (make_problem)
        "polish": true                   # MPCConfig.polish; on here (one solve: ~2 s more
      }                                  # compile), off in the library's default
    }

Every field is checked before anything is solved (``ValueError`` naming the field): unknown
keys at the top level, in ``robot`` or in ``options`` are errors (no silently ignored
typo); ``max_pedestrians`` is an integer >= the number of pedestrians; the numeric
options get ``MPCConfig``'s checks (``ped_penalty`` null or > 0, ``sensing_radius`` null or
> 0, ``safety_margin`` finite, ``max_iter`` an integer >= 1); the cost weights ``w_pos`` and
``w_heading`` are finite numbers >= 0 and ``v_terminal`` finite (problem data, not
``MPCConfig``: :func:`zonojax.mpc.make_problem`).

``--weights pretrained|finetuned`` picks the weight set of the networks (``zonojax.models``'s
``WEIGHT_SETS``; default pretrained): ``finetuned`` reads ESN (and PPN, if the set has its
own) from ``zonojax/weights/finetuned/``, is an error with ``"networks": "demo"``, and never
falls back to the demo networks.

Output JSON: ``networks`` (``"pretrained"``, ``"finetuned"`` or ``"demo"``), ``status``
(string), ``u`` (N x 2), ``x`` ((N+1) x 4), ``ego_zonotopes`` and ``ped_zonotopes`` as
``{centers, generators}`` (generators 2 x n_g per zonotope; pedestrians indexed like the
scenario), ``margins`` (every constraint value, <= 0 when satisfied), ``solve_time_s``
(after compilation), ``compile_time_s``, ``stats``.
"""

from __future__ import annotations

import json
import math
from importlib import resources

from zonojax.cli._common import add_weights_argument

_OPTION_KEYS = {"max_pedestrians", "networks", "holdout", "ped_penalty", "safety_margin",
                "sensing_radius", "max_iter", "polish", "safety_distance",
                "prediction_inflation", "clearance_growth", "speed_inflation",
                "recovery_horizon", "w_pos", "w_heading", "v_terminal"}
_CONFIG_KEYS = ("ped_penalty", "safety_margin", "sensing_radius", "max_iter", "polish",
                "safety_distance", "prediction_inflation", "clearance_growth",
                "speed_inflation", "recovery_horizon")
_NULLABLE = ("ped_penalty", "sensing_radius", "safety_distance")
_COST_KEYS = ("w_pos", "w_heading", "v_terminal")  # make_problem's, not MPCConfig's
_TOP_KEYS = ("robot", "goal", "pedestrians", "options")
_ROBOT_KEYS = ("x", "y", "v", "theta")


def register(sub) -> None:
    p = sub.add_parser("plan", help="solve one ESN-MPC problem from a JSON scenario")
    p.add_argument("--scenario", default=None,
                   help="scenario JSON (default: the built-in zonojax/scenarios/example.json)")
    p.add_argument("--json", default=None, help="write the plan here")
    add_weights_argument(p, "the networks (with the scenario's networks 'pretrained' or "
                            "unset; 'finetuned' never falls back to the demo networks)")
    p.set_defaults(func=run)


def _num(value, field):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"scenario field {field!r} must be a number, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"scenario field {field!r} must be finite, got {value!r}")
    return float(value)


def _point(value, field):
    if not isinstance(value, (list, tuple)) or len(value) != 2:
        raise ValueError(f"scenario field {field!r} must be [x, y], got {value!r}")
    return [_num(v, f"{field}[{i}]") for i, v in enumerate(value)]


def _int(value, field, lo, what=""):
    if isinstance(value, float) and math.isfinite(value) and value.is_integer():
        value = int(value)  # 32.0 is read as 32
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ValueError(f"scenario field {field!r} must be an integer >= {lo}{what}, got "
                         f"{value!r}")
    return value


def _check_keys(obj, allowed, where):
    unknown = set(obj) - set(allowed)
    if unknown:
        raise ValueError(f"unknown {where} field(s) {sorted(unknown)}; allowed: "
                         f"{sorted(allowed)}")


def _options(options, n) -> dict:
    """Validated ``options`` (numbers as numbers); errors name ``options.<field>``."""
    from zonojax.mpc import MPCConfig

    if not isinstance(options, dict):
        raise ValueError("scenario field 'options' must be an object")
    _check_keys(options, _OPTION_KEYS, "scenario 'options'")
    out = dict(options)
    if "max_pedestrians" in options:
        out["max_pedestrians"] = _int(options["max_pedestrians"], "options.max_pedestrians",
                                      n, f" (the number of pedestrians, {n})")
    if options.get("networks") not in (None, "pretrained", "demo"):
        raise ValueError("scenario field 'options.networks' must be 'pretrained' or 'demo', "
                         f"got {options['networks']!r}")
    if not isinstance(options.get("holdout", "univ"), str):
        raise ValueError("scenario field 'options.holdout' must be a string (a dataset "
                         f"name), got {options['holdout']!r}")
    if not isinstance(options.get("polish", True), bool):
        raise ValueError("scenario field 'options.polish' must be true or false, got "
                         f"{options['polish']!r}")
    for key in ("ped_penalty", "safety_margin", "sensing_radius", "safety_distance",
                "prediction_inflation", "clearance_growth", "speed_inflation"):
        if key in options:
            if options[key] is None and key in _NULLABLE:
                continue
            out[key] = _num(options[key], f"options.{key}")
    if "max_iter" in options:
        out["max_iter"] = _int(options["max_iter"], "options.max_iter", 1)
    if "recovery_horizon" in options:
        out["recovery_horizon"] = _int(options["recovery_horizon"], "options.recovery_horizon",
                                       0)
    for key in _COST_KEYS:
        if key in options:
            out[key] = _num(options[key], f"options.{key}")
            if key != "v_terminal" and out[key] < 0:
                raise ValueError(f"scenario field 'options.{key}' must be >= 0, got "
                                 f"{options[key]!r}")
    for key in _CONFIG_KEYS:  # MPCConfig's own checks (ranges), named like the scenario's
        if key in out:
            try:
                MPCConfig(**{key: out[key]})
            except (TypeError, ValueError) as err:
                raise ValueError(f"scenario field 'options.{key}': {err}") from None
    return out


def parse_scenario(data) -> dict:
    """Validate a scenario dict; returns ``{x0, goal, pedestrians, options}`` (plain lists).

    Raises ``ValueError`` naming the offending field; unknown fields (at the top level, in
    ``robot`` and in ``options``) are errors too, so a typo is never silently ignored.
    """
    if not isinstance(data, dict):
        raise ValueError("scenario must be a JSON object")
    _check_keys(data, _TOP_KEYS, "scenario")
    for key in ("robot", "goal", "pedestrians"):
        if key not in data:
            raise ValueError(f"scenario is missing the field {key!r}")
    robot = data["robot"]
    if not isinstance(robot, dict):
        raise ValueError("scenario field 'robot' must be an object {x, y, v, theta}")
    _check_keys(robot, _ROBOT_KEYS, "scenario 'robot'")
    x0 = []
    for k in _ROBOT_KEYS:
        if k not in robot:
            raise ValueError(f"scenario is missing the field 'robot.{k}'")
        x0.append(_num(robot[k], f"robot.{k}"))
    goal = _point(data["goal"], "goal")
    peds = data["pedestrians"]
    if not isinstance(peds, list):
        raise ValueError("scenario field 'pedestrians' must be a list")
    hist = []
    for i, track in enumerate(peds):
        if not isinstance(track, list) or len(track) != 8:
            n = len(track) if isinstance(track, list) else type(track).__name__
            raise ValueError(f"scenario field 'pedestrians[{i}]' must list 8 observed [x, y] "
                             f"positions, got {n}")
        hist.append([_point(p, f"pedestrians[{i}][{j}]") for j, p in enumerate(track)])
    options = _options(data.get("options", {}) or {}, len(hist))
    return {"x0": x0, "goal": goal, "pedestrians": hist, "options": options}


def _networks(kind, holdout, weights="pretrained"):
    """``(ppn, esn, name)``: the scenario's ``networks`` (``kind``) of weight set
    ``weights``; ``name`` is the weight set, or ``"demo"``."""
    from zonojax import models
    from zonojax.mpc import demo_params

    if kind not in (None, "pretrained", "demo"):
        raise ValueError(f"scenario option 'networks' must be 'pretrained' or 'demo', got {kind!r}")
    if weights not in models.WEIGHT_SETS:
        raise ValueError(f"--weights must be one of {models.WEIGHT_SETS}, got {weights!r}")
    if weights != "pretrained":
        if kind == "demo":
            raise ValueError(f"--weights {weights} contradicts the scenario option "
                             "'networks': 'demo' (the demo networks have no weight sets)")
        nets = models.load_networks(holdout, weights)  # no demo fallback: errors say why
        return nets["ppn"], nets["esn"], weights
    if kind != "demo" and hasattr(models, "load_pretrained"):
        try:
            return models.load_pretrained("ppn", holdout), models.load_pretrained("esn", holdout), \
                "pretrained"
        except FileNotFoundError:
            if kind == "pretrained":
                raise
    elif kind == "pretrained":
        raise ValueError("no pretrained networks in this installation; use networks='demo'")
    ppn, esn = demo_params()
    return ppn, esn, "demo"


def plan(scenario: dict, weights: str = "pretrained") -> dict:
    """Solve a parsed scenario with the networks of weight set ``weights`` (``--weights``);
    returns the output dict described in the module docstring."""
    import time

    import jax
    import numpy as np

    from zonojax import mpc

    n = len(scenario["pedestrians"])
    opts = _options(scenario["options"], n)  # already valid from parse_scenario: a no-op
    p_max = opts.get("max_pedestrians", max(n, 1))
    cfg_kw = {key: opts[key] for key in _CONFIG_KEYS if key in opts}
    cfg_kw.setdefault("polish", True)
    config = mpc.MPCConfig(**cfg_kw)
    ppn, esn, kind = _networks(opts.get("networks"), opts.get("holdout", "univ"), weights)
    hist = np.asarray(scenario["pedestrians"], float).reshape(n, 8, 2)
    problem = mpc.make_problem(scenario["x0"], scenario["goal"], hist, ppn, esn,
                               max_pedestrians=p_max,
                               **{key: opts[key] for key in _COST_KEYS if key in opts})
    t0 = time.perf_counter()
    sol = jax.block_until_ready(mpc.solve(problem, config))
    t_first = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = jax.block_until_ready(mpc.solve(problem, config))
    t_solve = time.perf_counter() - t0
    marg = mpc.plan_margins(problem, config, sol.u)
    tolist = lambda a: np.asarray(a, float).tolist()
    coll = np.asarray(marg.collision, float)[:n]
    return {
        "status": mpc.STATUS_NAMES[int(sol.status)],
        "u": tolist(sol.u),
        "x": tolist(sol.x),
        "ego_zonotopes": {"centers": tolist(sol.ego_zonotopes.center),
                          "generators": tolist(sol.ego_zonotopes.generators)},
        "ped_zonotopes": {"centers": tolist(sol.ped_zonotopes.center[:n]),
                          "generators": tolist(sol.ped_zonotopes.generators[:n])},
        "margins": {
            "velocity": tolist(marg.velocity),
            "containment": tolist(marg.containment),
            "collision": [[None if not math.isfinite(v) else v for v in row] for row in
                          coll.tolist()],
            "input": tolist(marg.input),
            "note": "each value <= 0 when satisfied; collision is null for pedestrians "
                    "outside the sensing radius",
        },
        "solve_time_s": t_solve,
        "compile_time_s": max(t_first - t_solve, 0.0),
        "networks": kind,
        "stats": {"iterations": int(sol.stats.iterations),
                  "outer_iterations": int(sol.stats.outer_iterations),
                  "max_violation": float(sol.stats.max_violation),
                  "cost": float(sol.stats.cost), "converged": bool(sol.stats.converged),
                  "feasible": bool(sol.stats.feasible)},
    }


def run(args) -> int:
    if args.scenario is None:
        text = resources.files("zonojax").joinpath("scenarios/example.json").read_text()
        source = "built-in example"
    else:
        with open(args.scenario) as fh:
            text = fh.read()
        source = args.scenario
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"{source} is not valid JSON: {err}") from err
    out = plan(parse_scenario(data), args.weights)
    print(f"plan ({source}): status {out['status']}, cost {out['stats']['cost']:.4f}, "
          f"max violation {out['stats']['max_violation']:.2e}, "
          f"{out['stats']['iterations']} iterations, solve {1e3 * out['solve_time_s']:.2f} ms "
          f"(compile {out['compile_time_s']:.1f} s), networks: {out['networks']}")
    print("u =", [[round(v, 4) for v in row] for row in out["u"]])
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)
        print(f"wrote {args.json}")
    return 0
