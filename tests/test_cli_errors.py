"""Bad input to the ``zonojax`` CLI is a one-line error and exit code 2, raised before any
compilation or training (argparse-level checks exit with ``SystemExit(2)``)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from zonojax.cli import main

DATA = Path(os.environ.get("ZONOJAX_DATA", "/work/shared/data/eth_ucy"))
needs_data = pytest.mark.skipif(not DATA.is_dir(), reason="ETH/UCY data not available")


def _err(capsys) -> str:
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    return err


def _cli_error(capsys, argv) -> str:
    """Run ``argv``; it must fail as bad input (exit 2, one ``zonojax ...: error:`` line)."""
    assert main(argv) == 2
    err = _err(capsys)
    assert err.startswith("zonojax ") and ": error: " in err and "\n" not in err, err
    return err


def _usage_error(capsys, argv) -> str:
    """Run ``argv``; argparse must reject it (``SystemExit(2)``, before any work)."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    return _err(capsys)


@pytest.fixture(scope="module")
def no_windows(tmp_path_factory) -> Path:
    """The ETH/UCY layout with every file cut to its first 5 lines: too few frames for any
    window, SGAN sequence or replay trial."""
    root = tmp_path_factory.mktemp("no_windows")
    if not DATA.is_dir():  # a synthetic layout of the same shape
        for h in ("eth", "hotel", "univ", "zara1", "zara2"):
            for part in ("train", "val", "test"):
                (root / h / part).mkdir(parents=True)
                (root / h / part / "a.txt").write_text("0 1 0.0 0.0\n0 2 1.0 0.0\n10 1 0.1 0\n")
        return root
    for f in DATA.glob("*/*/*.txt"):
        out = root / f.relative_to(DATA)
        out.parent.mkdir(parents=True, exist_ok=True)
        with open(f) as fh:
            out.write_text("".join(next(fh) for _ in range(5)))
    return root


# 1, 2: PPN / ESN on data without windows
@pytest.mark.parametrize("net", ["ppn", "esn"])
def test_eval_without_test_windows(capsys, no_windows, net):
    err = _cli_error(capsys, ["eval", net, "--holdout", "univ", "--data-dir", str(no_windows)])
    assert "no test windows" in err and str(no_windows / "univ" / "test") in err


def test_train_ppn_without_windows(capsys, no_windows):
    err = _cli_error(capsys, ["train", "ppn", "--holdout", "univ", "--data-dir", str(no_windows),
                              "--out-dir", str(no_windows / "w")])
    assert "no train windows" in err and str(no_windows / "univ" / "train") in err
    assert not (no_windows / "w").exists()


# 3, 4, 7, 11, 12: integer flags checked by argparse, naming the flag
@pytest.mark.parametrize("argv, flag", [
    (["train", "sgan", "--holdout", "eth", "--batch-size", "0"], "--batch-size"),
    (["train", "sgan", "--holdout", "eth", "--iterations", "0"], "--iterations"),
    (["train", "ppn", "--holdout", "eth", "--epochs", "0"], "--epochs"),
    (["eval", "ppn", "--holdout", "eth", "--samples", "-2"], "--samples"),
    (["eval", "esn", "--holdout", "eth", "--samples", "0"], "--samples"),
    (["eval", "sgan", "--holdout", "eth", "--subset", "0"], "--subset"),
    (["eval", "sgan", "--holdout", "eth", "--subset", "-1"], "--subset"),
    (["eval", "sgan", "--holdout", "eth", "--num-samples", "0"], "--num-samples"),
    (["navigate", "--capacity", "-1"], "--capacity"),
    (["navigate", "--steps", "0"], "--steps"),
    (["data-stats", "--max-neighbors", "-3"], "--max-neighbors"),
    (["data-stats", "--max-neighbors", "0"], "--max-neighbors"),
])
def test_integer_flags_must_be_positive(capsys, argv, flag):
    err = _usage_error(capsys, argv)
    assert f"argument {flag}: must be >= 1" in err


# 5: any OSError about a path the user gave
def test_plan_scenario_is_a_directory(capsys, tmp_path, monkeypatch):
    err = _cli_error(capsys, ["plan", "--scenario", str(tmp_path)])
    assert "directory" in err.lower() and str(tmp_path) in err
    # an OSError that names no file is not about the user's input: not hidden
    import zonojax.cli._demo as demo

    def boom(args):
        raise OSError("the disk is on fire")

    monkeypatch.setattr(demo, "run", boom)
    with pytest.raises(OSError, match="on fire"):
        main(["demo"])


# 6: a data file that is not UTF-8 text
def test_non_utf8_data_file_is_named(capsys, tmp_path):
    folder = tmp_path / "zara1" / "train"
    folder.mkdir(parents=True)
    bad = folder / "binary.txt"
    bad.write_bytes(b"0 1 0.0 0.0\n\xff\xfe\x00\x81 garbage\n")
    err = _cli_error(capsys, ["data-stats", "--data-dir", str(tmp_path), "--holdout", "zara1"])
    assert f"{bad}:2" in err and "UTF-8" in err


# 8: SGAN eval and the replay on data without scenes
def test_eval_sgan_without_test_scenes(capsys, no_windows):
    err = _cli_error(capsys, ["eval", "sgan", "--holdout", "univ", "--data-dir",
                              str(no_windows)])
    assert "no test scenes" in err and str(no_windows / "univ" / "test") in err


def test_navigate_replay_without_trials(capsys, no_windows):
    err = _cli_error(capsys, ["navigate", "--replay", "univ", "--data-dir", str(no_windows),
                              "--quiet"])
    assert "no replay trials" in err and str(no_windows / "univ" / "test") in err


# 9, 15: the --plan file of full-order
def test_full_order_plan_must_match_steps(capsys, tmp_path):
    plan = tmp_path / "p.npy"
    np.save(plan, np.zeros((1, 3, 4)))
    err = _cli_error(capsys, ["full-order", "--trials", "1", "--steps", "5", "--plan", str(plan)])
    assert str(plan) in err and "--steps + 1 = 6" in err and "(1, 3, 4)" in err


def test_full_order_plan_shapes_accepted(tmp_path):
    from zonojax.cli._fullorder import _load_plan

    ok = np.zeros((6, 4), np.float32)
    for i, arr in enumerate((ok, ok[None], np.zeros((3, 6, 4)))):
        np.save(tmp_path / f"p{i}.npy", arr)
        assert _load_plan(tmp_path / f"p{i}.npy", 3, 5).shape == (3, 6, 4)
    np.save(tmp_path / "two.npy", np.zeros((2, 6, 4)))
    with pytest.raises(ValueError, match="1 or --trials = 3"):
        _load_plan(tmp_path / "two.npy", 3, 5)


def test_full_order_plan_text_file(capsys, tmp_path):
    plan = tmp_path / "bad.npy"
    plan.write_text("0 0 0.5 0\n0.2 0 0.5 0\n")
    err = _cli_error(capsys, ["full-order", "--trials", "1", "--steps", "2", "--plan", str(plan)])
    assert str(plan) in err and "not a valid .npy array" in err and "pickled" not in err
    plan.write_bytes(b"\x93NUMPY\x01\x00")  # a truncated .npy
    err = _cli_error(capsys, ["full-order", "--trials", "1", "--steps", "2", "--plan", str(plan)])
    assert str(plan) in err and "damaged .npy" in err


# 10: demo --out
def test_demo_output_path(tmp_path):
    from zonojax.cli._demo import output_path

    assert output_path(tmp_path) == tmp_path / "demo.png"
    assert output_path(tmp_path / "pic") == tmp_path / "pic.png"
    assert output_path(tmp_path / "pic.png") == tmp_path / "pic.png"


def test_demo_out_in_missing_folder(capsys, tmp_path):  # checked before the demo's work
    err = _cli_error(capsys, ["demo", "--out", str(tmp_path / "nope" / "demo.png")])
    assert "--out: folder" in err and str(tmp_path / "nope") in err


# 13: SGAN holdouts are the same choices as PPN / ESN
@pytest.mark.parametrize("parent", ["train", "eval"])
def test_sgan_holdout_choices(capsys, parent):
    err = _usage_error(capsys, [parent, "sgan", "--holdout", "bogus"])
    assert "invalid choice: 'bogus'" in err and "zara2" in err


# 14: the hint for a missing PPN writes where ESN looks for it
@needs_data
def test_train_esn_hint_names_out_dir(capsys, tmp_path):
    w = tmp_path / "w"
    err = _cli_error(capsys, ["train", "esn", "--holdout", "univ", "--out-dir", str(w)])
    assert f"zonojax train ppn --holdout univ --out-dir {w}`" in err and "--ppn-dir" in err
    assert not w.exists()


@needs_data
def test_train_esn_hint_names_ppn_dir(capsys, tmp_path):
    w, p = tmp_path / "w", tmp_path / "p"
    err = _cli_error(capsys, ["train", "esn", "--holdout", "univ", "--out-dir", str(w),
                              "--ppn-dir", str(p)])
    assert f"zonojax train ppn --holdout univ --out-dir {p}`" in err and "--ppn-dir" in err


def test_eval_hint_names_weights_dir(capsys, tmp_path, no_windows):
    err = _cli_error(capsys, ["eval", "esn", "--holdout", "univ", "--data-dir", str(no_windows),
                              "--weights-dir", str(tmp_path)])
    assert f"zonojax train esn --holdout univ --out-dir {tmp_path}`" in err


@pytest.mark.parametrize("flag,value,match", [("--speed", "2", "v must be within"),
                                              ("--max-turn-deg", "20", "max_turn"),
                                              ("--max-turn-deg", "-1", "max_turn")])
def test_full_order_plan_values_checked_before_the_model_loads(capsys, monkeypatch, flag,
                                                               value, match):
    from zonojax import fullorder

    def no_model(*a, **k):
        raise AssertionError("the model was loaded before the plan values were checked")

    monkeypatch.setattr(fullorder, "make_sim", no_model)  # the name the CLI imports
    err = _cli_error(capsys, ["full-order", "--trials", "1", "--steps", "2", flag, value])
    assert flag in err and match in err
