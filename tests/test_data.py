"""zonojax.data on the real ETH/UCY files, recounted by a plain independent loop, and
its errors on malformed input."""

import os
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from zonojax import data

DATA = os.environ.get("ZONOJAX_DATA", str(Path(__file__).resolve().parents[2] / "shared/data/eth_ucy"))


def _plain_count(path, seq=16, obs=8, radius=4.0):
    """Windows and windows-with-neighbours, by dictionaries and loops only."""
    where = defaultdict(dict)  # frame -> ped -> (x, y)
    with open(path) as fh:
        for line in fh:
            f = line.split()
            if f:
                where[int(float(f[0]))][int(float(f[1]))] = (float(f[2]), float(f[3]))
    windows = with_nb = 0
    for f0 in sorted(where):
        frames = [f0 + 10 * k for k in range(seq)]
        if not all(fr in where for fr in frames):
            continue
        everywhere = set.intersection(*(set(where[fr]) for fr in frames))
        cur = where[frames[obs - 1]]
        for p in everywhere:
            windows += 1
            px, py = cur[p]
            if any(q != p and ((cur[q][0] - px) ** 2 + (cur[q][1] - py) ** 2) ** 0.5 <= radius
                   for q in everywhere):
                with_nb += 1
    return windows, with_nb


@pytest.mark.parametrize("holdout,part", [("univ", "test"), ("eth", "test"), ("zara1", "val")])
def test_window_counts_match_plain_loop(holdout, part):
    split = data.load_split(DATA, holdout, part)
    want = [_plain_count(f) for f in data.split_files(DATA, holdout, part)]
    assert split.stats.windows == sum(w for w, _ in want)
    assert split.stats.windows_with_neighbors == sum(n for _, n in want)
    assert len(split.windows) == split.stats.windows
    assert split.stats.neighbors_truncated == 0


def test_window_contents_against_raw_file():
    split = data.load_split(DATA, "zara1", "test")
    w = split.windows
    raw = np.loadtxt(data.split_files(DATA, "zara1", "test")[0])
    rng = np.random.default_rng(0)
    for i in rng.choice(len(w), 20, replace=False):
        ped, frame = w.ped_id[i], w.frame[i]
        track = raw[raw[:, 1] == ped]
        track = track[np.argsort(track[:, 0])]
        cur = track[track[:, 0] == frame][0, 2:]
        np.testing.assert_allclose(w.origin[i], cur, atol=1e-5)
        for k in range(8):  # future[k] is k+1 frames later, relative to the current position
            row = track[track[:, 0] == frame + 10 * (k + 1)][0, 2:]
            np.testing.assert_allclose(w.future[i, k], row - cur, atol=1e-4)
        np.testing.assert_allclose(w.goal[i], track[-1, 2:] - cur, atol=1e-4)  # destination
        np.testing.assert_allclose(w.end[i], w.future[i, -1])
        np.testing.assert_allclose(w.next_disp[i], w.future[i, 0])
        np.testing.assert_allclose(w.past[i, -1], 0.0)
        nb = w.neighbors_past[i][w.neighbors_mask[i]]
        d = np.linalg.norm(nb[:, -1], axis=-1)
        assert np.all(d <= 4.0) and np.all(np.diff(d) >= -1e-6)  # within 4 m, nearest first
        assert np.all(w.neighbors_past[i][~w.neighbors_mask[i]] == 0.0)


def test_max_neighbors_truncation_is_counted():
    full = data.load_split(DATA, "univ", "test", max_neighbors=32)
    small = data.load_split(DATA, "univ", "test", max_neighbors=4)
    assert small.windows.neighbors_mask.shape[1] == 4
    per_window = full.windows.neighbors_mask.sum(1)
    assert small.stats.neighbors_truncated == int(np.maximum(per_window - 4, 0).sum())
    assert small.stats.windows == full.stats.windows


def test_batches_are_deterministic():
    w = data.load_split(DATA, "zara1", "val").windows
    a = [b.ped_id for b in data.iterate_batches(w, 64, seed=3)]
    b = [b.ped_id for b in data.iterate_batches(w, 64, seed=3)]
    c = [b.ped_id for b in data.iterate_batches(w, 64, seed=4)]
    assert all(np.array_equal(x, y) for x, y in zip(a, b))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c))
    assert sum(len(x) for x in a) == len(w)
    assert all(len(x) == 64 for x in data.iterate_batches(w, 64, drop_last=True))
    with pytest.raises(ValueError):
        next(data.iterate_batches(w, 0))


def test_with_neighbors_filter():
    w = data.load_split(DATA, "zara1", "val").windows
    f = w.with_neighbors()
    assert np.all(f.neighbors_mask.any(1)) and len(f) == int(w.neighbors_mask.any(1).sum())


def _write(tmp_path, text, name="scene.txt"):
    d = tmp_path / "univ" / "test"
    d.mkdir(parents=True, exist_ok=True)
    (d / name).write_text(text)
    return tmp_path


@pytest.mark.parametrize("text,match", [
    ("0\t1\t1.0\n", r"scene.txt:1: expected 4 fields"),
    ("0\t1\t1.0\t2.0\n10\t1\tabc\t2.0\n", r"scene.txt:2: non-numeric"),
    ("0\t1\t1.0\t2.0\n0\t1\t1.5\t2.0\n", r"scene.txt:2: duplicate \(frame, ped_id\) = \(0, 1\)"),
    ("0\t1\tnan\t2.0\n", r"scene.txt:1: non-finite"),
    ("0\t1.5\t1.0\t2.0\n", r"scene.txt:1: frame and ped_id must be integers"),
    ("0\t1\t1.0\t2.0\n15\t1\t1.0\t2.0\n", r"frame 15 is not a multiple of frame_step=10"),
    ("\n\n", r"no annotations"),
])
def test_malformed_files_raise_named_errors(tmp_path, text, match):
    root = _write(tmp_path, text)
    with pytest.raises(data.DataError, match=match):
        data.load_split(root, "univ", "test")


def test_missing_folders_and_env(tmp_path, monkeypatch):
    with pytest.raises(data.DataError, match="does not exist"):
        data.load_split(tmp_path / "nope", "univ", "test")
    with pytest.raises(data.DataError, match=r"missing folder .*univ/test"):
        data.load_split(tmp_path, "univ", "test")
    (tmp_path / "univ" / "test").mkdir(parents=True)
    with pytest.raises(data.DataError, match="no .txt files"):
        data.load_split(tmp_path, "univ", "test")
    with pytest.raises(data.DataError, match="unknown holdout"):
        data.load_split(tmp_path, "mars", "test")
    with pytest.raises(data.DataError, match="unknown part"):
        data.load_split(tmp_path, "univ", "dev")
    monkeypatch.delenv("ZONOJAX_DATA", raising=False)
    with pytest.raises(data.DataError, match="ZONOJAX_DATA"):
        data.load_split(None, "univ", "test")
    monkeypatch.setenv("ZONOJAX_DATA", DATA)
    assert data.load_split(None, "zara1", "val").stats.windows > 0


def test_data_stats_cli(tmp_path, capsys):
    from zonojax.cli import main

    out = tmp_path / "stats.json"
    assert main(["data-stats", "--data-dir", DATA, "--holdout", "zara1", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "zara1" in text and "windows" in text
    import json

    rows = json.loads(out.read_text())["stats"]
    assert [r["part"] for r in rows] == ["train", "val", "test"]
    assert main(["data-stats", "--data-dir", str(tmp_path / "nope")]) == 2


TWO_PEDS = "".join(f"{10 * t}\t{p}\t{0.4 * t}\t{float(p)}\n" for t in range(20) for p in (1, 2))


@pytest.mark.parametrize("kw,err,match", [
    ({"obs_len": 0}, ValueError, "obs_len must be an int >= 1, got 0"),
    ({"obs_len": -1}, ValueError, "obs_len must be an int >= 1, got -1"),
    ({"obs_len": 8.0}, TypeError, "obs_len must be an int"),
    ({"pred_len": 0}, ValueError, "pred_len must be an int >= 1"),
    ({"max_neighbors": -1}, ValueError, "max_neighbors must be an int >= 0"),
    ({"radius": float("nan")}, ValueError, "radius must be a finite number"),
    ({"radius": -1.0}, ValueError, "radius must be a finite number >= 0"),
])
def test_window_arguments_are_checked(tmp_path, kw, err, match):
    root = _write(tmp_path, TWO_PEDS)
    with pytest.raises(err, match="load_split: " + match):
        data.load_split(root, "univ", "test", **kw)
    scene = data.read_scene(root / "univ" / "test" / "scene.txt")
    with pytest.raises(err, match="scene_windows: " + match):
        data.scene_windows(scene, **kw)


@pytest.mark.parametrize("step,err", [(0, ValueError), (-10, ValueError), (10.0, TypeError)])
def test_read_scene_frame_step_is_checked(tmp_path, step, err):
    root = _write(tmp_path, TWO_PEDS)
    with pytest.raises(err, match="read_scene: frame_step must be an int >= 1"):
        data.read_scene(root / "univ" / "test" / "scene.txt", frame_step=step)


def test_concat_and_iterate_batches_arguments(tmp_path):
    with pytest.raises(ValueError, match="concat_windows: parts must hold at least one"):
        data.concat_windows([])
    w = data.load_split(_write(tmp_path, TWO_PEDS), "univ", "test").windows
    assert len(data.concat_windows([w, w])) == 2 * len(w) > 0
    with pytest.raises(ValueError, match="other window shapes"):
        data.concat_windows([w, data.scene_windows(data.read_scene(
            tmp_path / "univ" / "test" / "scene.txt"), max_neighbors=2)])
    with pytest.raises(TypeError, match="iterate_batches: batch_size must be an int"):
        data.iterate_batches(w, 100.0)  # raised at the call, not at the first batch


def test_huge_frames_and_ids_are_rejected_not_false_duplicates(tmp_path):
    bad = tmp_path / "big.txt"
    bad.write_text("0\t1\t1.0\t2.0\n1e20\t1\t1.0\t2.0\n")
    with pytest.raises(data.DataError, match=r"big.txt:2: frame and ped_id must be integers "
                                             r"within \+-2\*\*53"):
        data.read_annotations(bad)
    ok = tmp_path / "ids.txt"  # ids that collided in the old frame * 2**32 + id key
    ok.write_text("0\t4294967296\t1.0\t2.0\n1\t0\t1.0\t2.0\n0\t-1\t0.0\t0.0\n"
                  "-1\t4294967295\t0.0\t0.0\n")
    assert data.read_annotations(ok).shape == (4, 4)


def test_data_dir_that_is_a_file_or_empty(tmp_path, monkeypatch):
    f = tmp_path / "a_file.txt"
    f.write_text("0 1 1.0 2.0\n")
    with pytest.raises(data.DataError, match="is not a directory"):
        data.load_split(f, "univ", "test")
    monkeypatch.delenv("ZONOJAX_DATA", raising=False)
    monkeypatch.chdir(tmp_path)  # "" must not silently mean the current folder
    with pytest.raises(data.DataError, match="no ETH/UCY data folder given"):
        data.resolve_data_dir("")
    monkeypatch.setenv("ZONOJAX_DATA", "")
    with pytest.raises(data.DataError, match="no ETH/UCY data folder given"):
        data.resolve_data_dir(None)
    monkeypatch.setenv("ZONOJAX_DATA", str(tmp_path))
    assert data.resolve_data_dir("") == tmp_path  # like None: the environment variable
