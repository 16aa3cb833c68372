"""Planner-training samples: the robot put in a real person's place in an ETH/UCY window.

One sample is one window (``zonojax.data.Windows``) with at least one neighbour (ESN's
sample definition, DESIGN §3), in the window's ego-centric frame (metres, the person's
current position at the origin):

* the robot's LIP state ``x0 = (0, 0, v, theta)``: heading ``theta`` the direction of the
  person's last observed displacement (``past[-1] - past[-2]``, rad; 0 for a person standing
  still) and speed ``v`` that displacement over ``DT`` (m/s), clipped to the LIP velocity
  bounds -- as ``zonojax.sim.evaluate`` places the robot in real-crowd replay;
* the goal: the person's destination (last position of their whole track in the file);
* the neighbours: the window's neighbours (present through the whole window, within 4 m at
  the current frame, nearest first), their 8 observed positions, at most
  ``max_pedestrians`` of them (the farthest beyond that are dropped and counted);
* targets: the person's next ``horizon`` real positions and the neighbours' real positions
  at the same instants.

Every array has a fixed shape with masks, so samples of any scene stack into one batch.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from zonojax._checks import static_bool, static_int
from zonojax.data import DT, OBS_LEN, Windows, load_split
from zonojax.lip import LIPParams

__all__ = ["PlannerSamples", "SampleSet", "load_planner_samples", "planner_samples"]


class PlannerSamples(NamedTuple):
    """A batch of ``B`` planner-training samples (numpy; ``P = max_pedestrians``,
    ``N = horizon``), ego-centric metres.

    x0: ``(B, 4)`` robot LIP state ``(x, y, v, theta)`` = ``(0, 0, v, theta)`` (m, m, m/s, rad).
    goal: ``(B, 2)`` the person's destination (m).
    ped_history: ``(B, P, 8, 2)`` neighbours' observed positions, oldest first (m).
    ped_mask: ``(B, P)`` bool, real neighbours.
    target: ``(B, N, 2)`` the person's next ``N`` real positions (m), ``DT`` apart.
    ped_future: ``(B, P, N, 2)`` the neighbours' real positions at the same instants (m).
    scene: ``(B,)`` int, index into the set's ``scene_names``.
    frame: ``(B,)`` int, the current (last observed) frame number.
    ped_id: ``(B,)`` int, the replaced person's id.
    origin: ``(B, 2)`` world position of the frame's origin (m).
    """

    x0: np.ndarray
    goal: np.ndarray
    ped_history: np.ndarray
    ped_mask: np.ndarray
    target: np.ndarray
    ped_future: np.ndarray
    scene: np.ndarray
    frame: np.ndarray
    ped_id: np.ndarray
    origin: np.ndarray

    def __len__(self) -> int:  # the batch size (so ``_replace`` cannot work: use ``replace``)
        return self.x0.shape[0]

    def replace(self, **arrays) -> PlannerSamples:
        """A copy with the named arrays replaced."""
        return PlannerSamples(**{**dict(zip(self._fields, self)), **arrays})

    def take(self, idx) -> PlannerSamples:
        """The samples at ``idx`` (any numpy index)."""
        return PlannerSamples(*(a[idx] for a in self))

    @property
    def max_pedestrians(self) -> int:
        return self.ped_history.shape[1]

    @property
    def horizon(self) -> int:
        return self.target.shape[1]


@dataclasses.dataclass
class SampleSet:
    """:func:`load_planner_samples`' result: the samples, the file stems their ``scene``
    indexes, the sha256 of every file read (by file name), and counts: ``windows`` (all
    windows of the files), ``samples`` (those with >= 1 neighbour), ``neighbors_dropped``
    (neighbours beyond ``max_pedestrians``)."""

    holdout: str
    part: str
    samples: PlannerSamples
    scene_names: tuple[str, ...]
    file_hashes: dict[str, str]
    windows: int
    neighbors_dropped: int


def _robot_state(past: np.ndarray, lip: LIPParams) -> np.ndarray:
    disp = past[:, -1] - past[:, -2]
    lo, hi = lip.v_bounds
    speed = np.clip(np.linalg.norm(disp, axis=-1) / DT, lo, hi)
    heading = np.arctan2(disp[:, 1], disp[:, 0])
    zeros = np.zeros_like(speed)
    return np.stack([zeros, zeros, speed, heading], axis=-1)


def planner_samples(windows: Windows, max_pedestrians: int = 10, horizon: int = 4,
                    lip: LIPParams | None = None, require_neighbors: bool = True,
                    ) -> tuple[PlannerSamples, int]:
    """Planner samples of ``windows`` (module docstring).

    Args:
      windows: ego-centric windows (``zonojax.data``), with ``pred_len >= horizon``.
      max_pedestrians: neighbour slots ``P`` (an int >= 1; keep it fixed across batches so
        one compiled program serves them all).
      horizon: the planner's ``N`` (steps compared with the person's path).
      lip: its speed bounds clip the robot's initial speed (default ``LIPParams()``).
      require_neighbors: keep only windows with >= 1 neighbour (ESN's samples).
    Returns:
      ``(samples, neighbors_dropped)``, the latter the number of neighbours beyond
      ``max_pedestrians`` (the farthest of their window) left out.
    """
    own = "learn.planner_samples"
    if not isinstance(windows, Windows):
        raise TypeError(f"{own}: windows must be zonojax.data.Windows, got "
                        f"{type(windows).__name__}")
    p = static_int(own, "max_pedestrians", max_pedestrians, lo=1)
    n = static_int(own, "horizon", horizon, lo=1)
    require_neighbors = static_bool(own, "require_neighbors", require_neighbors)
    lip = LIPParams() if lip is None else lip
    if windows.past.shape[1] != OBS_LEN:
        raise ValueError(f"{own}: windows need obs_len = {OBS_LEN}, got {windows.past.shape[1]}")
    if windows.future.shape[1] < n:
        raise ValueError(f"{own}: windows need pred_len >= horizon = {n}, got "
                         f"{windows.future.shape[1]}")
    if require_neighbors:
        windows = windows.with_neighbors()
    mask = windows.neighbors_mask
    k = mask.shape[1]
    dropped = int(mask[:, p:].sum()) if k > p else 0
    hist = np.zeros((len(windows), p, OBS_LEN, 2), np.float32)
    fut = np.zeros((len(windows), p, n, 2), np.float32)
    m = np.zeros((len(windows), p), bool)
    kk = min(k, p)
    hist[:, :kk] = windows.neighbors_past[:, :kk]
    fut[:, :kk] = windows.neighbors_future[:, :kk, :n]
    m[:, :kk] = mask[:, :kk]  # neighbours are sorted nearest first: the nearest are kept
    samples = PlannerSamples(
        x0=_robot_state(windows.past.astype(np.float64), lip).astype(np.float32),
        goal=windows.goal.astype(np.float32),
        ped_history=hist, ped_mask=m,
        target=windows.future[:, :n].astype(np.float32),
        ped_future=fut,
        scene=windows.scene.astype(np.int32), frame=windows.frame.astype(np.int64),
        ped_id=windows.ped_id.astype(np.int64), origin=windows.origin.astype(np.float32))
    return samples, dropped


def load_planner_samples(data_dir, holdout: str, part: str, max_pedestrians: int = 10,
                         horizon: int = 4, lip: LIPParams | None = None) -> SampleSet:
    """Planner samples of every file of ``<data_dir>/<holdout>/<part>/`` (``data_dir``
    ``None``: ``$ZONOJAX_DATA``). With the standard leave-one-out layout the ``train`` and
    ``val`` parts of ``holdout`` hold only the other scenes; ``zonojax.data.DataError`` for
    an unknown holdout or part and for missing files."""
    split = load_split(data_dir, holdout, part)
    samples, dropped = planner_samples(split.windows, max_pedestrians, horizon, lip)
    return SampleSet(holdout, part, samples, split.scene_names, dict(split.file_hashes),
                     len(split.windows), dropped)
