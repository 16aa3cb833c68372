"""``--weights pretrained|finetuned`` on ``zonojax navigate``, ``plan`` and ``full-order``:
the fine-tuned set is read from a temporary root (``FINETUNED_DIR`` patched), never from
files the package may or may not ship."""

from __future__ import annotations

import json
import shutil

import jax
import numpy as np
import pytest
from flax import serialization
from flax.core import unfreeze

import zonojax.models._pretrained as P
from zonojax.cli import _navigate as N
from zonojax.cli import main
from zonojax.models import load_pretrained, weights_path
from zonojax.sim import evaluate as V


def _use_finetuned_root(monkeypatch, root):
    monkeypatch.setattr(P, "FINETUNED_DIR", root)
    return root


def _copy_pretrained(root, net, holdout="univ"):
    (root / net).mkdir(parents=True, exist_ok=True)
    for ext in (".msgpack", ".json"):
        shutil.copy(weights_path(net, holdout).with_suffix(ext), root / net / f"{holdout}{ext}")


def _write_perturbed_esn(root, holdout="univ", net="esn"):
    """A fine-tuned set's ``net`` that differs from the pretrained one, written under
    ``root``; returns its parameters. ESN: every zonotope's centre residual (output
    ``10 i + 1`` of ``D_latent/dense_3``, ``d_y``) 0.1 m lower, so the predicted ego
    zonotopes drift to -y by 0.1 m a step; at the closed-loop settings below this turns
    the first step the other way (noise of 0.05 on every parameter, or the last layer x3,
    changed only the planner's cost and status there: the plans sat on the input bounds).
    PPN: its last layer (``D_latent/dense_3``, the endpoint) x3."""
    params = unfreeze(load_pretrained(net, holdout))
    last = params["params"]["D_latent"]["dense_3"]
    if net == "esn":
        last["bias"] = last["bias"].at[1::10].add(-0.1)
    else:
        last["kernel"], last["bias"] = 3.0 * last["kernel"], 3.0 * last["bias"]
    (root / net).mkdir(parents=True, exist_ok=True)
    (root / net / f"{holdout}.msgpack").write_bytes(serialization.to_bytes(params))
    return params


def _assert_same_leaves(a, b):
    la, lb = jax.tree_util.tree_leaves(a), jax.tree_util.tree_leaves(b)
    assert len(la) == len(lb) > 0
    for x, y in zip(la, lb):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


# -- no networks compiled: the argument plumbing ------------------------------------------

def test_runs_label_the_network_planners_per_weight_set():
    runs = N._runs(["esn_mpc", "lip_mpc_cv", "esn_mpc_decoupled", "social_force_robot"],
                   ["pretrained", "finetuned", "pretrained"])
    assert runs == [("esn_mpc", "esn_mpc", "pretrained"),
                    ("esn_mpc+finetuned", "esn_mpc", "finetuned"),
                    ("lip_mpc_cv", "lip_mpc_cv", None),
                    ("esn_mpc_decoupled", "esn_mpc_decoupled", "pretrained"),
                    ("esn_mpc_decoupled+finetuned", "esn_mpc_decoupled", "finetuned"),
                    ("social_force_robot", "social_force_robot", None)]
    assert N._runs(["esn_mpc"], ["finetuned"]) == [("esn_mpc+finetuned", "esn_mpc",
                                                    "finetuned")]
    assert N._width(runs) == len("esn_mpc_decoupled+finetuned")
    assert N._header() == N.HEADER and "planner" in N._header(27)


def test_make_planner_uses_the_weight_set(tmp_path, monkeypatch):
    _use_finetuned_root(monkeypatch, tmp_path)
    with pytest.raises(FileNotFoundError, match="no fine-tuned ESN weights"):
        V.make_planner("esn_mpc", "univ", weights="finetuned")
    _write_perturbed_esn(tmp_path)
    assert V.make_planner("esn_mpc", "univ", weights="finetuned").name == "esn_mpc+finetuned"
    assert (V.make_planner("esn_mpc_decoupled", "univ", weights="finetuned").name
            == "esn_mpc_decoupled+finetuned")
    assert V.make_planner("esn_mpc", "univ").name == "esn_mpc"
    # no networks: the same planner whatever the set
    assert V.make_planner("lip_mpc_cv", weights="finetuned").name == "lip_mpc_cv"
    with pytest.raises(ValueError, match=r"unknown weights 'best'; expected one of "
                                         r"\('pretrained', 'finetuned'\)"):
        V.make_planner("esn_mpc", weights="best")


def test_bad_weights_are_usage_errors(capsys):
    for argv in (["navigate", "--weights", "best"], ["plan", "--weights", "best"],
                 ["full-order", "--weights", "best"], ["navigate", "--weights"]):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "--weights" in err, err
        if "best" in argv:
            assert "'pretrained', 'finetuned'" in err, err


def test_missing_finetuned_esn_is_a_clear_error_before_any_work(tmp_path, monkeypatch,
                                                                capsys):
    """navigate, plan and full-order: exit 2 naming the file and the command that writes
    it, before any trial, solve or model load (navigate builds every planner first)."""
    import zonojax.fullorder
    import zonojax.mpc

    def started(*a, **kw):
        raise AssertionError("work started before the weights were checked")

    monkeypatch.setattr(V, "run_trials", started)
    monkeypatch.setattr(zonojax.mpc, "solve", started)
    monkeypatch.setattr(zonojax.fullorder, "make_sim", started)
    _use_finetuned_root(monkeypatch, tmp_path)
    want = str(tmp_path / "esn" / "univ.msgpack")
    hint = f"zonojax train esn-mpc --holdout univ --out {tmp_path}"
    for argv in (["navigate", "--weights", "pretrained", "finetuned", "--quiet"],
                 ["plan", "--weights", "finetuned"],
                 ["full-order", "--plan-source", "esn-mpc", "--weights", "finetuned",
                  "--digit-model", str(tmp_path / "no_model.xml")]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        assert err.startswith(f"zonojax {argv[0]}: error: no fine-tuned ESN weights at {want}")
        assert hint in err and "\n" not in err, err
    # the command of the hint writes the file that was missing
    from zonojax.cli import build_parser

    args = build_parser().parse_args(hint.split()[1:])
    assert (args.holdout, weights_path("esn", args.holdout, args.out)) == ("univ",
                                                                          tmp_path / "esn"
                                                                          / "univ.msgpack")


def test_weights_contradictions(tmp_path, monkeypatch, capsys):
    _use_finetuned_root(monkeypatch, tmp_path)
    _write_perturbed_esn(tmp_path)
    assert main(["full-order", "--weights", "finetuned"]) == 2  # random plans: no networks
    assert "needs --plan-source esn-mpc" in capsys.readouterr().err
    scenario = tmp_path / "s.json"
    track = [[1.0 + 0.1 * k, 2.0] for k in range(8)]
    scenario.write_text(json.dumps({"robot": {"x": 0.0, "y": 0.0, "v": 0.3, "theta": 0.0},
                                    "goal": [5.0, 1.0], "pedestrians": [track],
                                    "options": {"networks": "demo"}}))
    assert main(["plan", "--scenario", str(scenario), "--weights", "finetuned"]) == 2
    assert "'networks': 'demo'" in capsys.readouterr().err


def test_plan_networks_come_from_the_weight_set(tmp_path, monkeypatch):
    from zonojax.cli._plan import _networks

    _use_finetuned_root(monkeypatch, tmp_path)
    moved = _write_perturbed_esn(tmp_path)
    ppn, esn, name = _networks(None, "univ", "finetuned")
    assert name == "finetuned"
    _assert_same_leaves(esn, moved)
    _assert_same_leaves(ppn, load_pretrained("ppn", "univ"))  # the set has no PPN
    assert _networks(None, "univ")[2] == "pretrained"


def test_navigate_without_networks_runs_once_whatever_the_weights(tmp_path, monkeypatch):
    """The social-force robot has no networks: one row with weights null, and no fine-tuned
    files needed."""
    _use_finetuned_root(monkeypatch, tmp_path / "none")
    js = tmp_path / "r.json"
    assert main(["navigate", "--planners", "social_force_robot", "--crowd", "constant_velocity",
                 "--pedestrians", "3", "--trials", "2", "--steps", "10", "--chunk", "5",
                 "--timing-steps", "0", "--weights", "pretrained", "finetuned",
                 "--json", str(js), "--quiet"]) == 0
    out = json.loads(js.read_text())
    assert [(e["planner"], e["weights"], e["networks"]) for e in out["results"]] == [
        ("social_force_robot", None, None)]
    assert out["config"]["weights"] == ["pretrained", "finetuned"]
    assert out["planners"] == ["social_force_robot"]


def test_replay_uses_each_scenes_holdout_per_weight_set(tmp_path, monkeypatch):
    """Replay builds each network planner once per (scene, weight set) with that scene's
    holdout, labels the rows, and skips (with its reason) a scene whose fine-tuned ESN is
    missing. The planner itself is the cheap social-force robot here: which networks a
    planner gets is make_planner's (tested above and by the closed loop below)."""
    root = _use_finetuned_root(monkeypatch, tmp_path / "ft")
    _write_perturbed_esn(root, "zara1")  # eth has no fine-tuned ESN
    calls = []
    robot = V.social_force_robot(capacity=20)

    def fake(name, holdout, *a, weights="pretrained", **kw):
        calls.append((name, holdout, weights))
        V.make_planner(name, holdout, weights=weights)  # the real loading and its errors
        return robot

    monkeypatch.setattr(N, "make_planner", fake)
    js, nz = tmp_path / "replay.json", tmp_path / "replay.npz"
    assert main(["navigate", "--replay", "zara1", "eth", "--replay-limit", "1", "--planners",
                 "esn_mpc", "--weights", "pretrained", "finetuned", "--json", str(js),
                 "--npz", str(nz), "--quiet"]) == 0
    assert calls == [("esn_mpc", "zara1", "pretrained"), ("esn_mpc", "zara1", "finetuned"),
                     ("esn_mpc", "eth", "pretrained"), ("esn_mpc", "eth", "finetuned")]
    out = json.loads(js.read_text())
    rows = [(r["scene"], r["planner"], r["weights"], r.get("networks"), "skipped" in r)
            for r in out["replay"]]
    src = {"ppn": "pretrained", "esn": "finetuned"}
    pre = {"ppn": "pretrained", "esn": "pretrained"}
    assert rows == [("zara1", "esn_mpc", "pretrained", pre, False),
                    ("zara1", "esn_mpc+finetuned", "finetuned", src, False),
                    ("eth", "esn_mpc", "pretrained", pre, False),
                    ("eth", "esn_mpc+finetuned", "finetuned", None, True)]
    assert str(root / "esn" / "eth.msgpack") in out["replay"][3]["skipped"]
    assert out["weights"] == ["pretrained", "finetuned"]
    assert out["planners"] == ["esn_mpc", "esn_mpc+finetuned"]
    # --npz in replay: every run that ran, per scene file, with its per-trial replay errors
    with np.load(nz) as arrays:
        tags = sorted({k.split("_traj_")[0] for k in arrays if "_traj_" in k})
        assert tags == ["eth_biwi_eth_esn_mpc", "zara1_crowds_zara01_esn_mpc",
                        "zara1_crowds_zara01_esn_mpc+finetuned"]
        for tag, row in zip(tags, [out["replay"][2], out["replay"][0], out["replay"][1]]):
            assert arrays[tag + "_replay_ade"].shape == (1,)
            assert float(arrays[tag + "_replay_ade"][0]) == pytest.approx(row["ade_mean"])
            assert bool(arrays[tag + "_metric_collision"][0]) == (row["collision_rate"] == 1.0)


def test_navigate_containment_uses_the_runs_networks(tmp_path, monkeypatch):
    """The prediction diagnostics of a fine-tuned run evaluate that set's PPN and ESN."""
    from types import SimpleNamespace

    _use_finetuned_root(monkeypatch, tmp_path)
    esn = _write_perturbed_esn(tmp_path)
    ppn = _write_perturbed_esn(tmp_path, net="ppn")
    seen = []

    def containment(res, p, e, cfg):
        seen.append((p, e))
        return {"miss_rate": 0.0, "miss_rate_inflated": 0.0, "n": 0, "margin_q95": 0.0}

    monkeypatch.setattr(V, "prediction_containment", containment)
    monkeypatch.setattr(V, "first_contacts", lambda res, cont: [])
    monkeypatch.setattr(V, "contact_breakdown", lambda contacts, names: {})
    args = SimpleNamespace(ped_penalty=None, safety_margin=0.0, plan_distance=0.5,
                           speed_inflation=0.0, recovery_hysteresis=0.0,
                           recovery_observed=False)
    N._safety(args, None, "univ", "finetuned")
    N._safety(args, None, "univ", "pretrained")
    _assert_same_leaves(seen[0][0], ppn)
    _assert_same_leaves(seen[0][1], esn)
    _assert_same_leaves(seen[1][0], load_pretrained("ppn", "univ"))
    _assert_same_leaves(seen[1][1], load_pretrained("esn", "univ"))


# -- ESN-MPC in closed loop with both weight sets -----------------------------------------

# one pedestrian, one trial of 2 steps, the paper's rows (no recovery: the cheapest ESN-MPC
# program to compile), lockstep
NAV = ["navigate", "--planners", "esn_mpc", "--crowd", "constant_velocity", "--pedestrians",
       "1", "--trials", "1", "--steps", "2", "--chunk", "2", "--capacity", "1",
       "--timing-steps", "0", "--lanes", "0", "--paper-constraints", "--quiet"]


def _navigate(tmp_path, name, weights):
    js, npz = tmp_path / f"{name}.json", tmp_path / f"{name}.npz"
    assert main(NAV + ["--weights", *weights, "--json", str(js), "--npz", str(npz)]) == 0
    with np.load(npz) as z:
        arrays = dict(z)
    return json.loads(js.read_text()), arrays


def _run_arrays(arrays, label):
    tag = f"constant_velocity_{label}_1_"
    return {k[len(tag):]: v for k, v in arrays.items() if k.startswith(tag)}


_METRICS = ("success_rate", "collision_rate", "robot_caused_collision_rate",
            "min_distance_median", "steps_to_goal_median", "velocity_median",
            "prediction_miss_rate", "prediction_pairs", "prediction_margin_q95")


@pytest.fixture(scope="module")
def identical_sets(tmp_path_factory):
    """navigate with both sets, the fine-tuned ESN a copy of the pretrained one (no PPN)."""
    tmp = tmp_path_factory.mktemp("identical")
    with pytest.MonkeyPatch.context() as mp:
        _use_finetuned_root(mp, tmp / "ft")
        _copy_pretrained(tmp / "ft", "esn")
        return _navigate(tmp, "both", ["pretrained", "finetuned"])


@pytest.mark.slow
@pytest.mark.xdist_group("cli_weights")  # one worker: the two share identical_sets' run
def test_navigate_both_weight_sets_identical_weights_identical_rows(identical_sets):
    out, arrays = identical_sets
    res = out["results"]
    assert [(e["planner"], e["weights"]) for e in res] == [("esn_mpc", "pretrained"),
                                                          ("esn_mpc+finetuned", "finetuned")]
    assert res[0]["networks"] == {"ppn": "pretrained", "esn": "pretrained"}
    assert res[1]["networks"] == {"ppn": "pretrained", "esn": "finetuned"}  # PPN fell back
    assert out["planners"] == ["esn_mpc", "esn_mpc+finetuned"]
    assert out["config"]["weights"] == ["pretrained", "finetuned"]
    for k in _METRICS + ("first_contacts",):
        assert res[0][k] == res[1][k], k
    timing = ("wall_s", "compile_s", "solve_hz")
    assert ({k: v for k, v in res[0]["summary"].items() if k not in timing}
            == {k: v for k, v in res[1]["summary"].items() if k not in timing})
    a, b = _run_arrays(arrays, "esn_mpc"), _run_arrays(arrays, "esn_mpc+finetuned")
    assert a.keys() == b.keys() and "traj_robot" in a and "metric_success" in a
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


@pytest.mark.slow
@pytest.mark.xdist_group("cli_weights")  # one worker: the two share identical_sets' run
def test_navigate_perturbed_finetuned_esn_changes_the_run(identical_sets, tmp_path,
                                                          monkeypatch):
    """The same trial with an ESN moved off the pretrained one: another robot path (its first
    turn the other way, ~0.1 m apart after 2 steps) and other planner costs."""
    _use_finetuned_root(monkeypatch, tmp_path / "ft")
    _write_perturbed_esn(tmp_path / "ft")
    out, arrays = _navigate(tmp_path, "perturbed", ["finetuned"])
    (e,) = out["results"]
    assert (e["planner"], e["weights"]) == ("esn_mpc+finetuned", "finetuned")
    _, ref_arrays = identical_sets
    ref = _run_arrays(ref_arrays, "esn_mpc")
    got = _run_arrays(arrays, "esn_mpc+finetuned")
    # the same scenario (seed): start, goal and the crowd's first positions agree
    np.testing.assert_array_equal(got["traj_robot"][:, 0], ref["traj_robot"][:, 0])
    np.testing.assert_array_equal(got["traj_ped_positions"][:, 0], ref["traj_ped_positions"][:, 0])
    # ... and the perturbed ESN plans another path
    assert np.abs(got["traj_robot"][:, 1:, :2] - ref["traj_robot"][:, 1:, :2]).max() > 1e-2
    assert np.abs(got["traj_u"] - ref["traj_u"]).max() > 1e-2
    assert np.abs(got["traj_cost"] - ref["traj_cost"]).max() > 1e-3


def test_navigate_notes_a_finetuned_esn_run_in_another_planner():
    """The shipped fine-tuned ESN was trained through the paper's rows (its card): running
    it in the default ESN-MPC (Definition 1) is noted, in the paper's rows it is not."""
    import types

    from zonojax.cli._navigate import _trained_for_note
    from zonojax.models import load_card

    assert load_card("esn", "univ", weights="finetuned")["planner"] == "paper"
    default = types.SimpleNamespace(plan_distance=0.5)
    paper = types.SimpleNamespace(plan_distance=None)
    note = _trained_for_note(default, "univ", "finetuned")
    assert note and "paper's pedestrian rows" in note and "Definition 1" in note
    assert _trained_for_note(paper, "univ", "finetuned") is None
    assert _trained_for_note(default, "univ", "pretrained") is None
