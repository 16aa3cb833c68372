"""The paper's parameter tables (Table I: network layers; Table II: MPC/LIP/simulation
parameters), read from the library's defaults and the shipped weights, beside the paper's
values.

    python experiments/table_params.py [--out figures/]

Writes ``table_params.md`` and ``table_params.tex``; prints the Markdown. A row whose value
differs from the paper is marked ``≠`` and explained in its note column (in the
Markdown; the LaTeX tables hold the values only).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path


def network_rows(holdout: str = "univ"):
    """``(network, module, widths 'in->...->out')`` from the shipped parameter tree."""
    from zonojax.models import load_pretrained

    rows = []
    for net in ("ppn", "esn"):
        params = load_pretrained(net, holdout)["params"]
        for module in sorted(params):
            layers = params[module]
            kernels = [layers[k]["kernel"] for k in sorted(layers, key=lambda s: int(s.split("_")[-1]))]
            widths = [kernels[0].shape[0]] + [k.shape[1] for k in kernels]
            rows.append((net.upper(), module, "→".join(str(w) for w in widths)))
    return rows


# Table I as printed in the paper (some widths do not add up; see zonojax.models docstring)
PAPER_TABLE_I = {
    ("PPN", "E_ped"): "16→32→16", ("PPN", "E_end"): "2→8→16", ("PPN", "E_nxt"): "2→32→16",
    ("PPN", "E_latent"): "48→8→16→32", ("PPN", "D_latent"): "48→32→16→32→2",
    ("PPN", "P_future"): "50→32→16→32→70",
    ("ESN", "E_goal"): "2→8→16→2", ("ESN", "E_future"): "16→64→32→16",
    ("ESN", "E_nxt"): "2→64→32→2", ("ESN", "E_traj"): "16→64→32→16",
    ("ESN", "E_latent"): "36→8→50→16", ("ESN", "D_latent"): "36→128→64→128→70",
}
NOTES_TABLE_I = {
    ("ESN", "E_latent"): "last layer outputs (μ, log σ²) of the 16-d latent: 2 × 16",
}

NOTES_TABLE_II = {
    "pedestrian constraint": "the library's default is the paper's row, hard; `zonojax "
                             "navigate` keeps the safety distance instead (hard rows, "
                             "`MPCConfig(safety_distance=0.5, prediction_inflation=0.1, "
                             "clearance_growth=0.05)`); `--paper-constraints` is the paper's "
                             "soft form (`MPCConfig(ped_penalty=100.0)`)",
    "iteration cap": "the paper's cap is IPOPT's iterations; ours caps Newton steps, all "
                     "outer loops together",
    "safety distance d": "the paper names d without a value",
}


def parameter_rows():
    """``(group, parameter, zonojax default, paper value, unit)``."""
    from zonojax import lip, mpc
    from zonojax.sim import env as E

    L, M, V = lip.LIPParams(), mpc.MPCConfig(), E.EnvConfig()
    C = mpc.COST_WEIGHTS  # make_problem's defaults (traced problem data, not MPCConfig)
    deg = math.degrees
    return [
        ("LIP", "step time T", L.step_time, 0.4, "s"),
        ("LIP", "CoM height H", L.com_height, 1.02, "m"),
        ("LIP", "gravity g", L.gravity, 9.81, "m/s²"),
        ("LIP", "u_f bounds", L.u_f_bounds, (-0.1, 0.4), "m"),
        ("LIP", "u_Δθ bounds", tuple(round(deg(b), 6) for b in L.u_dtheta_bounds), (-15.0, 15.0), "°"),
        ("LIP", "v bounds", L.v_bounds, (-0.1, 1.0), "m/s"),
        ("MPC", "horizon N", M.horizon, 4, "steps"),
        ("MPC", "W1 (position, velocity)", C["w_pos"], 3.0, ""),
        ("MPC", "W2 (heading)", C["w_heading"], 1.0, ""),
        ("MPC", "terminal velocity", C["v_terminal"], 0.0, "m/s"),
        ("MPC", "robot body generators", M.body_half_width, 0.15, "m"),
        ("MPC", "sensing radius", M.sensing_radius, 4.0, "m"),
        ("MPC", "pedestrian constraint", "hard (AL)" if M.ped_penalty is None else M.ped_penalty,
         "soft, penalty 100", ""),
        ("MPC", "iteration cap", M.max_iter, 50, "iterations"),
        ("Env", "arena", V.arena_size, 14.0, "m (square side)"),
        ("Env", "goal", V.goal, (10.0, 10.0), "m"),
        ("Env", "start", f"({V.start_x:g}, U[{V.start_y[0]:g}, {V.start_y[1]:g}])", "(0, U[0, 13])", "m"),
        ("Env", "initial heading", V.start_heading, 0.0, "rad"),
        ("Env", "steps per trial", V.n_steps, 100, "× 0.4 s"),
        ("Env", "success radius", V.goal_tolerance, 1.0, "m"),
        ("Env", "safety distance d", V.safety_distance, "d (not given)", "m"),
    ]


def _same(a, b) -> bool:
    try:
        if isinstance(a, tuple) or isinstance(b, tuple):
            return len(a) == len(b) and all(math.isclose(float(x), float(y)) for x, y in zip(a, b))
        return math.isclose(float(a), float(b))
    except (TypeError, ValueError):
        return str(a) == str(b)


def to_markdown(net_rows, par_rows) -> str:
    out = ["### Table I — network layers (shipped weights)", "",
           "| network | module | zonojax | paper | note |", "| --- | --- | --- | --- | --- |"]
    for net, mod, widths in net_rows:
        paper = PAPER_TABLE_I.get((net, mod), "–")
        note = NOTES_TABLE_I.get((net, mod), "" if widths == paper else "differs")
        out.append(f"| {net} | `{mod}` | {widths} | {paper} | {note} |")
    out += ["", "### Table II — model, MPC and simulation parameters (library defaults)", "",
            "| group | parameter | zonojax | paper | unit | note |",
            "| --- | --- | --- | --- | --- | --- |"]
    for group, name, ours, paper, unit in par_rows:
        mark = "" if _same(ours, paper) else " ≠"
        note = NOTES_TABLE_II.get(name, "")
        out.append(f"| {group} | {name} | {ours}{mark} | {paper} | {unit} | {note} |")
    return "\n".join(out) + "\n"


def to_latex(net_rows, par_rows) -> str:
    lines = [r"\begin{tabular}{llll}", r"\hline", r"network & module & zonojax & paper \\", r"\hline"]
    for net, mod, widths in net_rows:
        w = widths.replace("→", r"$\to$")
        p = PAPER_TABLE_I.get((net, mod), "--").replace("→", r"$\to$")
        lines.append(rf"{net} & \texttt{{{mod.replace('_', chr(92) + '_')}}} & {w} & {p} \\")
    lines += [r"\hline", r"\end{tabular}", "", r"\begin{tabular}{lllll}", r"\hline",
              r"group & parameter & zonojax & paper & unit \\", r"\hline"]
    for group, name, ours, paper, unit in par_rows:
        lines.append(f"{group} & {name} & {ours} & {paper} & {unit} \\\\")
    lines += [r"\hline", r"\end{tabular}"]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="figures")
    ap.add_argument("--holdout", default="univ")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    nets, pars = network_rows(args.holdout), parameter_rows()
    md = to_markdown(nets, pars)
    (out / "table_params.md").write_text(md)
    (out / "table_params.tex").write_text(to_latex(nets, pars))
    print(md)
    print(f"wrote {out}/table_params.md, {out}/table_params.tex")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
