"""``zonojax plan``: schema validation (errors name the field, nothing solved) and one run."""

import json
import math

import numpy as np
import pytest

from zonojax import cli, mpc
from zonojax import zonotope as zt
from zonojax._cli_plan import parse_scenario


def _good():
    track = [[1.0 + 0.1 * k, 2.0] for k in range(8)]
    return {"robot": {"x": 0.0, "y": 0.0, "v": 0.3, "theta": 0.0}, "goal": [5.0, 1.0],
            "pedestrians": [track], "options": {"max_pedestrians": 8}}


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
])
def test_bad_scenarios_name_the_field(mutate, field):
    d = _good()
    mutate(d)
    with pytest.raises(ValueError, match=field.replace("[", r"\[").replace("]", r"\]")):
        parse_scenario(d)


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
