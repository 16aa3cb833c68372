"""ETH/UCY pedestrian data: reading, leave-one-out splits and windowing (DESIGN §3).

Files hold one annotation per line, ``frame  ped_id  x  y`` (whitespace separated, metres);
consecutive annotated frames are ``frame_step = 10`` video frames = 0.4 s apart.

A *window* is one pedestrian (the ego) present at ``obs_len + pred_len`` consecutive
annotated frames (8 + 8 by default; every start frame, stride 1). The ego's *current*
frame is the last observed one (index ``obs_len - 1``); all positions in a window are
relative to the ego's current position. Its *goal* is its destination: the last position
of its whole track in that file, not the window's end (``end``). *Neighbours* are the other
pedestrians present through the whole window and within ``radius`` of the ego at the
current frame, sorted by that distance and padded to ``max_neighbors`` with a mask; any
beyond ``max_neighbors`` (the farthest ones) are dropped and counted in
``WindowStats.neighbors_truncated``.
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import numpy as np

from zonojax._checks import finite_real, static_int

HOLDOUTS = ("eth", "hotel", "univ", "zara1", "zara2")
PARTS = ("train", "val", "test")
ENV_VAR = "ZONOJAX_DATA"
FRAME_STEP = 10
DT = 0.4  # seconds between annotated frames: one LIP step, one crowd and planner step
OBS_LEN = 8  # observed positions per agent (the last is the current one), DT apart
_MAX_EXACT = 2.0 ** 53  # every integer up to this is a float64


class DataError(ValueError):
    """A data folder or file does not have the expected layout or content."""


@dataclasses.dataclass(frozen=True)
class Scene:
    """One annotation file as dense arrays.

    Attributes:
      name: file stem (``students001``).
      path: file path.
      frames: ``(T,)`` annotated frame numbers, consecutive (``frame_step`` apart; gaps in
        the file are frames where nobody is annotated).
      ped_ids: ``(P,)`` pedestrian ids.
      positions: ``(T, P, 2)`` metres, NaN where absent.
      present: ``(T, P)`` bool.
    """

    name: str
    path: str
    frames: np.ndarray
    ped_ids: np.ndarray
    positions: np.ndarray
    present: np.ndarray

    def destination(self) -> np.ndarray:
        """``(P, 2)`` last annotated position of each pedestrian's whole track."""
        t = self.positions.shape[0]
        last = t - 1 - np.argmax(self.present[::-1], axis=0)
        return self.positions[last, np.arange(self.positions.shape[1])]


class Windows(NamedTuple):
    """A batch of ``B`` windows (numpy arrays; ``K = max_neighbors``), ego-centric metres.

    past: ``(B, obs_len, 2)`` ego's observed positions, the last is ``(0, 0)``.
    future: ``(B, pred_len, 2)`` ego's future positions.
    goal: ``(B, 2)`` ego's destination (last position of its whole track).
    end: ``(B, 2)`` the window's end point (``future[:, -1]``).
    next_disp: ``(B, 2)`` the ego's next displacement (``future[:, 0]``).
    neighbors_past: ``(B, K, obs_len, 2)``.
    neighbors_future: ``(B, K, pred_len, 2)``.
    neighbors_mask: ``(B, K)`` bool.
    origin: ``(B, 2)`` world position of the ego's current frame.
    scene: ``(B,)`` index into the split's ``scene_names``.
    frame: ``(B,)`` the current (last observed) frame number.
    ped_id: ``(B,)`` the ego's pedestrian id.
    """

    past: np.ndarray
    future: np.ndarray
    goal: np.ndarray
    end: np.ndarray
    next_disp: np.ndarray
    neighbors_past: np.ndarray
    neighbors_future: np.ndarray
    neighbors_mask: np.ndarray
    origin: np.ndarray
    scene: np.ndarray
    frame: np.ndarray
    ped_id: np.ndarray

    def __len__(self) -> int:  # the batch size; build new ones with Windows(*arrays)
        return self.past.shape[0]

    def take(self, idx) -> Windows:
        return Windows(*(a[idx] for a in self))

    def with_neighbors(self) -> Windows:
        """Only the windows with at least one neighbour (ESN's samples)."""
        return self.take(np.flatnonzero(self.neighbors_mask.any(axis=1)))


@dataclasses.dataclass
class WindowStats:
    """Counts behind a split, so nothing is dropped silently."""

    files: int = 0
    rows: int = 0
    pedestrians: int = 0
    windows: int = 0
    windows_with_neighbors: int = 0
    neighbors_total: int = 0
    neighbors_max: int = 0
    neighbors_truncated: int = 0
    unique_frames_with_neighbors: int = 0

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclasses.dataclass
class Split:
    """``load_split``'s result: windows, the scene names they index and the counts."""

    holdout: str
    part: str
    windows: Windows
    scene_names: tuple[str, ...]
    stats: WindowStats
    file_hashes: dict[str, str]


def resolve_data_dir(data_dir: str | os.PathLike | None = None) -> Path:
    """The ETH/UCY root: ``data_dir``, else ``$ZONOJAX_DATA``; checked to be a folder.

    An empty ``data_dir`` (``""``) counts as not given, like an empty ``$ZONOJAX_DATA``."""
    if data_dir is not None and not isinstance(data_dir, (str, os.PathLike)):
        raise TypeError(f"data folder must be a str, os.PathLike or None, got {data_dir!r}")
    if isinstance(data_dir, str) and data_dir == "":
        data_dir = None
    if data_dir is None:
        data_dir = os.environ.get(ENV_VAR)
        if not data_dir:
            raise DataError(
                f"no ETH/UCY data folder given: pass --data-dir or set {ENV_VAR} to the folder "
                f"holding {', '.join(HOLDOUTS)} (each with train/ val/ test/ of .txt files)"
            )
    path = Path(data_dir).expanduser()
    if path.exists() and not path.is_dir():
        raise DataError(
            f"ETH/UCY data folder {str(path)!r} is not a directory; expected a folder holding "
            f"{', '.join(HOLDOUTS)}, each with train/ val/ test/ of .txt files"
        )
    if not path.is_dir():
        raise DataError(
            f"ETH/UCY data folder {str(path)!r} does not exist; expected a folder holding "
            f"{', '.join(HOLDOUTS)}, each with train/ val/ test/ of .txt files"
        )
    return path


def split_files(data_dir: str | os.PathLike | None, holdout: str, part: str) -> list[Path]:
    """Sorted ``.txt`` files of ``<data_dir>/<holdout>/<part>/``, with clear errors."""
    if holdout not in HOLDOUTS:
        raise DataError(f"unknown holdout {holdout!r}; expected one of {HOLDOUTS}")
    if part not in PARTS:
        raise DataError(f"unknown part {part!r}; expected one of {PARTS}")
    root = resolve_data_dir(data_dir)
    folder = root / holdout / part
    if not folder.is_dir():
        raise DataError(f"missing folder {str(folder)!r} (expected <data>/{holdout}/{part}/)")
    files = sorted(folder.glob("*.txt"))
    if not files:
        raise DataError(f"no .txt files in {str(folder)!r} (expected 'frame ped_id x y' files)")
    return files


def file_sha256(path: str | os.PathLike) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def read_annotations(path: str | os.PathLike) -> np.ndarray:
    """Parse a ``frame ped_id x y`` file into ``(rows, 4)`` float64, validating every line.

    Raises ``DataError`` naming the file and line for a wrong field count, a non-number,
    a non-finite value, a non-integer frame or id (or one beyond ``+-2**53``, where floats
    stop holding every integer), or a duplicate ``(frame, ped_id)``. Blank lines are skipped.
    """
    path = Path(path)
    rows, lines = [], []
    raw = path.read_bytes()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        lineno = raw[: err.start].count(b"\n") + 1
        raise DataError(
            f"{path}:{lineno}: not a UTF-8 text file ({err.reason} at byte {err.start}); "
            f"expected 'frame ped_id x y' lines"
        ) from None
    text = text.replace("\r\n", "\n").replace("\r", "\n")  # as open() would read it
    for lineno, line in enumerate(text.split("\n"), start=1):
        fields = line.split()
        if not fields:
            continue
        if len(fields) != 4:
            raise DataError(
                f"{path}:{lineno}: expected 4 fields 'frame ped_id x y', got {len(fields)}"
            )
        try:
            vals = [float(f) for f in fields]
        except ValueError:
            raise DataError(f"{path}:{lineno}: non-numeric field in {line.strip()!r}")
        if not all(np.isfinite(vals)):
            raise DataError(f"{path}:{lineno}: non-finite value in {line.strip()!r}")
        if vals[0] != round(vals[0]) or vals[1] != round(vals[1]):
            raise DataError(f"{path}:{lineno}: frame and ped_id must be integers")
        if abs(vals[0]) > _MAX_EXACT or abs(vals[1]) > _MAX_EXACT:
            raise DataError(f"{path}:{lineno}: frame and ped_id must be integers within "
                            f"+-2**53 (exactly representable), got {line.strip()!r}")
        rows.append(vals)
        lines.append(lineno)
    if not rows:
        raise DataError(f"{path}: no annotations")
    arr = np.asarray(rows, dtype=np.float64)
    key = arr[:, :2].astype(np.int64)  # exact: |frame|, |ped_id| <= 2**53
    _, first, counts = np.unique(key, axis=0, return_index=True, return_counts=True)
    if np.any(counts > 1):
        dup = np.flatnonzero(np.all(key == key[first[np.argmax(counts > 1)]], axis=1))
        raise DataError(
            f"{path}:{lines[dup[1]]}: duplicate (frame, ped_id) = "
            f"({int(arr[dup[1], 0])}, {int(arr[dup[1], 1])}), first at line {lines[dup[0]]}"
        )
    return arr


def read_scene(path: str | os.PathLike, frame_step: int = FRAME_STEP) -> Scene:
    """Read one file into a dense :class:`Scene` (``frame_step``: an int ``>= 1``, the
    video frames between consecutive annotated frames)."""
    frame_step = static_int("read_scene", "frame_step", frame_step, lo=1)
    path = Path(path)
    arr = read_annotations(path)
    frames_raw = arr[:, 0].astype(np.int64)
    f0 = frames_raw.min()
    off = frames_raw - f0
    if np.any(off % frame_step):
        bad = int(np.argmax(off % frame_step != 0))
        raise DataError(
            f"{path}: frame {int(frames_raw[bad])} is not a multiple of frame_step={frame_step} "
            f"from the first frame {int(f0)}"
        )
    t_idx = off // frame_step
    ped_ids, p_idx = np.unique(arr[:, 1].astype(np.int64), return_inverse=True)
    t = int(t_idx.max()) + 1
    positions = np.full((t, len(ped_ids), 2), np.nan)
    positions[t_idx, p_idx] = arr[:, 2:4]
    present = np.zeros((t, len(ped_ids)), bool)
    present[t_idx, p_idx] = True
    return Scene(path.stem, str(path), f0 + frame_step * np.arange(t), ped_ids, positions, present)


def scene_windows(
    scene: Scene,
    obs_len: int = 8,
    pred_len: int = 8,
    radius: float = 4.0,
    max_neighbors: int = 32,
    scene_index: int = 0,
    stats: WindowStats | None = None,
) -> Windows:
    """All windows of one scene (see the module docstring).

    ``obs_len``, ``pred_len``: ints ``>= 1``; ``radius``: a finite number ``>= 0`` (m);
    ``max_neighbors``, ``scene_index``: ints ``>= 0``."""
    obs_len, pred_len, radius, max_neighbors = _window_args(
        "scene_windows", obs_len, pred_len, radius, max_neighbors)
    scene_index = static_int("scene_windows", "scene_index", scene_index, lo=0)
    seq = obs_len + pred_len
    pos, present = scene.positions, scene.present
    t_total, n_peds = present.shape
    dest = scene.destination()
    out = {k: [] for k in Windows._fields}
    n_win = max(t_total - seq + 1, 0)
    if n_win:
        csum = np.concatenate([np.zeros((1, n_peds), np.int64), np.cumsum(present, 0)], 0)
        full = (csum[seq:] - csum[:-seq]) == seq  # (n_win, P): present through the window
    for t0 in range(n_win):
        peds = np.flatnonzero(full[t0])
        if peds.size == 0:
            continue
        tracks = pos[t0 : t0 + seq, peds]  # (seq, n, 2)
        cur = tracks[obs_len - 1]  # (n, 2)
        dist = np.linalg.norm(cur[:, None] - cur[None], axis=-1)
        np.fill_diagonal(dist, np.inf)
        for i, p in enumerate(peds):
            near = np.flatnonzero(dist[i] <= radius)
            near = near[np.argsort(dist[i, near], kind="stable")]
            if stats is not None:
                stats.neighbors_total += near.size
                stats.neighbors_max = max(stats.neighbors_max, int(near.size))
                stats.neighbors_truncated += max(near.size - max_neighbors, 0)
            near = near[:max_neighbors]
            rel = tracks - cur[i]
            nb = np.zeros((max_neighbors, seq, 2))
            nb[: near.size] = np.swapaxes(rel[:, near], 0, 1)
            mask = np.zeros(max_neighbors, bool)
            mask[: near.size] = True
            out["past"].append(rel[:obs_len, i])
            out["future"].append(rel[obs_len:, i])
            out["goal"].append(dest[p] - cur[i])
            out["end"].append(rel[-1, i])
            out["next_disp"].append(rel[obs_len, i])
            out["neighbors_past"].append(nb[:, :obs_len])
            out["neighbors_future"].append(nb[:, obs_len:])
            out["neighbors_mask"].append(mask)
            out["origin"].append(cur[i])
            out["scene"].append(scene_index)
            out["frame"].append(scene.frames[t0 + obs_len - 1])
            out["ped_id"].append(scene.ped_ids[p])
    return _stack(out, obs_len, pred_len, max_neighbors)


def _window_args(owner, obs_len, pred_len, radius, max_neighbors):
    return (static_int(owner, "obs_len", obs_len, lo=1),
            static_int(owner, "pred_len", pred_len, lo=1),
            finite_real(owner, "radius", radius, lo=0.0),
            static_int(owner, "max_neighbors", max_neighbors, lo=0))


def _stack(out: dict, obs_len: int, pred_len: int, k: int) -> Windows:
    shapes = {
        "past": (obs_len, 2), "future": (pred_len, 2), "goal": (2,), "end": (2,),
        "next_disp": (2,), "neighbors_past": (k, obs_len, 2),
        "neighbors_future": (k, pred_len, 2), "neighbors_mask": (k,), "origin": (2,),
        "scene": (), "frame": (), "ped_id": (),
    }
    dtypes = {"neighbors_mask": bool, "scene": np.int32, "frame": np.int64, "ped_id": np.int64}
    arrays = []
    for name in Windows._fields:
        dt = dtypes.get(name, np.float32)
        if out[name]:
            arrays.append(np.asarray(out[name], dtype=dt))
        else:
            arrays.append(np.zeros((0,) + shapes[name], dtype=dt))
    return Windows(*arrays)


def concat_windows(parts: list[Windows]) -> Windows:
    """One :class:`Windows` from a non-empty sequence of them (same ``obs_len``,
    ``pred_len`` and ``max_neighbors``)."""
    parts = list(parts)
    if not parts:
        raise ValueError("concat_windows: parts must hold at least one Windows, got none")
    for i, w in enumerate(parts):
        if not isinstance(w, Windows):
            raise TypeError(f"concat_windows: parts[{i}] must be Windows, got "
                            f"{type(w).__name__}")
        if any(a.shape[1:] != b.shape[1:] for a, b in zip(w, parts[0])):
            raise ValueError(f"concat_windows: parts[{i}] has other window shapes "
                             f"(obs_len, pred_len or max_neighbors) than parts[0]")
    return Windows(*(np.concatenate(cols, axis=0) for cols in zip(*parts)))


def load_split(
    data_dir: str | os.PathLike | None,
    holdout: str,
    part: str,
    obs_len: int = 8,
    pred_len: int = 8,
    radius: float = 4.0,
    max_neighbors: int = 32,
) -> Split:
    """Windows of every file of ``<data_dir>/<holdout>/<part>/``.

    ``data_dir=None`` reads ``$ZONOJAX_DATA``. See the module docstring for what a
    window, its goal and its neighbours are. ``obs_len``, ``pred_len``: ints ``>= 1``;
    ``radius``: a finite number ``>= 0`` (m); ``max_neighbors``: an int ``>= 0``.
    """
    obs_len, pred_len, radius, max_neighbors = _window_args(
        "load_split", obs_len, pred_len, radius, max_neighbors)
    files = split_files(data_dir, holdout, part)
    stats = WindowStats()
    parts, names, hashes = [], [], {}
    for i, f in enumerate(files):
        scene = read_scene(f)
        stats.files += 1
        stats.rows += int(scene.present.sum())
        stats.pedestrians += len(scene.ped_ids)
        w = scene_windows(scene, obs_len, pred_len, radius, max_neighbors, i, stats)
        parts.append(w)
        names.append(scene.name)
        hashes[f.name] = file_sha256(f)
    windows = concat_windows(parts)
    stats.windows = len(windows)
    has_nb = windows.neighbors_mask.any(axis=1)
    stats.windows_with_neighbors = int(has_nb.sum())
    stats.unique_frames_with_neighbors = len(
        set(zip(windows.scene[has_nb].tolist(), windows.frame[has_nb].tolist()))
    )
    return Split(holdout, part, windows, tuple(names), stats, hashes)


def iterate_batches(
    windows: Windows,
    batch_size: int,
    seed: int = 0,
    shuffle: bool = True,
    drop_last: bool = False,
) -> Iterator[Windows]:
    """Deterministic batches: the same ``seed`` gives the same order every time
    (``batch_size``: an int ``>= 1``; checked when called, not at the first batch)."""
    if not isinstance(windows, Windows):
        raise TypeError(f"iterate_batches: windows must be Windows, got "
                        f"{type(windows).__name__}")
    batch_size = static_int("iterate_batches", "batch_size", batch_size, lo=1)
    return _batches(windows, batch_size, seed, shuffle, drop_last)


def _batches(windows, batch_size, seed, shuffle, drop_last):
    n = len(windows)
    order = np.random.default_rng(seed).permutation(n) if shuffle else np.arange(n)
    stop = n - n % batch_size if drop_last else n
    for start in range(0, stop, batch_size):
        yield windows.take(order[start : start + batch_size])
