"""``zonojax plan``: schema validation (errors name the field, nothing solved) and one run."""

import json
import math

import numpy as np
import pytest

from zonojax import cli, mpc
from zonojax import zonotope as zt
from zonojax.cli._plan import parse_scenario


def _good():
    track = [[1.0 + 0.1 * k, 2.0] for k in range(8)]
    return {"robot": {"x": 0.0, "y": 0.0, "v": 0.3, "theta": 0.0}, "goal": [5.0, 1.0],
            "pedestrians": [track], "options": {"max_pedestrians": 10}}


@pytest.mark.parametrize("mutate, field", [
    (lambda d: d.pop("goal"), "'goal'"),
    (lambda d: d["robot"].pop("theta"), "robot.theta"),
    (lambda d: d.__setitem__("goal", [1.0]), "goal"),
    (lambda d: d["pedestrians"][0].pop(), "pedestrians[0]"),
    (lambda d: d["pedestrians"][0].__setitem__(3, [1.0, float("nan")]), "pedestrians[0][3][1]"),
    (lambda d: d["robot"].__setitem__("v", "fast"), "robot.v"),
    (lambda d: d["pedestrians"][0].__setitem__(2, [1.0, True]), "pedestrians[0][2][1]"),
    (lambda d: d["options"].__setitem__("colour", 1), "colour"),
    (lambda d: d["options"].__setitem__("polish", "yes"), "options.polish"),
    (lambda d: d["options"].__setitem__("max_pedestrians", None), "options.max_pedestrians"),
    (lambda d: d["options"].__setitem__("max_pedestrians", "5"), "options.max_pedestrians"),
    (lambda d: d["options"].__setitem__("max_pedestrians", 2.5), "options.max_pedestrians"),
    (lambda d: d["options"].__setitem__("max_pedestrians", True), "options.max_pedestrians"),
    (lambda d: d["options"].__setitem__("max_pedestrians", 0), "options.max_pedestrians"),
    (lambda d: d["options"].__setitem__("max_iter", 0), "options.max_iter"),
    (lambda d: d["options"].__setitem__("max_iter", "50"), "options.max_iter"),
    (lambda d: d["options"].__setitem__("ped_penalty", -1), "options.ped_penalty"),
    (lambda d: d["options"].__setitem__("sensing_radius", -1), "options.sensing_radius"),
    (lambda d: d["options"].__setitem__("safety_margin", None), "options.safety_margin"),
    (lambda d: d["options"].__setitem__("networks", "trained"), "options.networks"),
    (lambda d: d.__setitem__("option", d.pop("options")), (r"unknown scenario field.*'option'.*"
                                                           r"allowed: .*'options'")),
    (lambda d: d.__setitem__("pedestrian", []), "'pedestrian'"),
    (lambda d: d["robot"].__setitem__("omega", 0.1), (r"'robot' field.*'omega'.*allowed: "
                                                      r"\['theta', 'v', 'x', 'y'\]")),
])
def test_bad_scenarios_name_the_field(mutate, field):
    d = _good()
    mutate(d)
    if "*" not in field:  # a plain field name, not a pattern
        field = field.replace("[", r"\[").replace("]", r"\]")
    with pytest.raises(ValueError, match=field):
        parse_scenario(d)


def test_good_scenario_options_and_shipped_example():
    """Valid options parse to plain numbers; the built-in example (the repository's only
    scenario file) parses."""
    from importlib import resources

    d = _good()
    d["options"].update(max_pedestrians=1, max_iter=7.0, ped_penalty=None,
                        sensing_radius=None, safety_margin=0.05, networks="demo")
    opts = parse_scenario(d)["options"]
    assert opts["max_pedestrians"] == 1 and opts["max_iter"] == 7
    assert isinstance(opts["max_iter"], int) and opts["ped_penalty"] is None
    d = _good()
    d["options"].update(safety_distance=0.5, prediction_inflation=0.1, clearance_growth=0.05,
                        speed_inflation=0.15, recovery_horizon=10.0)
    opts = parse_scenario(d)["options"]
    assert (opts["safety_distance"], opts["prediction_inflation"], opts["clearance_growth"],
            opts["speed_inflation"], opts["recovery_horizon"]) == (0.5, 0.1, 0.05, 0.15, 10)
    assert isinstance(opts["recovery_horizon"], int)
    d = _good()
    d["options"].update(w_pos=6, w_heading=0.5, v_terminal=-0.05)  # the cost (make_problem)
    opts = parse_scenario(d)["options"]
    assert (opts["w_pos"], opts["w_heading"], opts["v_terminal"]) == (6.0, 0.5, -0.05)
    for bad in ({"safety_distance": -1.0}, {"clearance_growth": "x"},
                {"prediction_inflation": -0.1}, {"speed_inflation": -0.1},
                {"recovery_horizon": 2.5}, {"w_pos": -1.0}, {"w_heading": "x"},
                {"v_terminal": None}):
        d = _good()
        d["options"].update(bad)
        with pytest.raises(ValueError, match=f"options.{next(iter(bad))}"):
            parse_scenario(d)
    d = _good()
    d["pedestrians"] = []
    d["options"] = None  # no options at all
    assert parse_scenario(d)["options"] == {}
    text = resources.files("zonojax").joinpath("scenarios/example.json").read_text()
    parsed = parse_scenario(json.loads(text))
    assert len(parsed["pedestrians"]) == 5 and parsed["options"]["max_pedestrians"] == 32


def test_cli_unknown_top_level_key_exit_code(tmp_path, capsys):
    d = _good()
    d["option"] = d.pop("options")  # a typo used to be dropped silently
    path = tmp_path / "typo.json"
    path.write_text(json.dumps(d))
    assert cli.main(["plan", "--scenario", str(path)]) == 2
    assert "'option'" in capsys.readouterr().err


def test_cli_bad_file_exit_code(tmp_path, capsys):
    d = _good()
    d["robot"]["x"] = "nan"
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    out = tmp_path / "plan.json"
    assert cli.main(["plan", "--scenario", str(path), "--json", str(out)]) == 2
    assert "robot.x" in capsys.readouterr().err
    assert not out.exists()  # nothing solved on bad input
    path.write_text("{not json")
    assert cli.main(["plan", "--scenario", str(path)]) == 2


def test_cli_plan_writes_schema(tmp_path):
    path = tmp_path / "s.json"
    path.write_text(json.dumps(_good()))
    out = tmp_path / "plan.json"
    assert cli.main(["plan", "--scenario", str(path), "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    assert res["status"] in mpc.STATUS_NAMES.values()
    u, x = np.array(res["u"]), np.array(res["x"])
    assert u.shape == (4, 2) and x.shape == (5, 4)
    ego_c = np.array(res["ego_zonotopes"]["centers"])
    ego_g = np.array(res["ego_zonotopes"]["generators"])
    assert ego_c.shape == (4, 2) and ego_g.shape == (4, 2, 6)
    assert np.array(res["ped_zonotopes"]["centers"]).shape == (1, 4, 2)
    assert np.array(res["ped_zonotopes"]["generators"]).shape == (1, 4, 2, 4)
    assert res["solve_time_s"] > 0
    # margins are consistent with the zonotopes written out
    cont = [float(zt.margin(zt.Zonotope(ego_c[q], ego_g[q]), x[q + 1, :2])) for q in range(4)]
    np.testing.assert_allclose(res["margins"]["containment"], cont, atol=1e-4)
    assert all(v is None or math.isfinite(v) for v in res["margins"]["collision"][0])
