"""The observation: a flat ``Box`` an MLP can learn from and a planner can decode.

Layout, all in SI units (float64), shape ``(EGO_FEATURES + K * VEHICLE_FEATURES,)``. Lateral
quantities are in the ego's lane-change frame: from its original lane's centre towards its target
lane (lane 0 the original lane, lane 1 the target lane, -1 and 2 the lanes beside them):

* ego: ``lat`` [m] (offset from the original lane's centre towards the target lane), ``speed``
  [m/s], ``acceleration`` [m/s²], the mode one-hot (5), ``lc_elapsed`` [s] (time since the current
  QLC or Return began, 0 if none), ``lc_duration`` [s] (its total duration), ``lc_start_lat`` [m]
  (its start), ``ref_lane`` (0 original, 1 target: the lane centre the reference holds when no
  manoeuvre is in progress), ``lanes_beyond_target`` and ``lanes_beyond_origin`` (how many lanes the
  road has beyond the target lane, and on the original lane's other side);
* K vehicles, nearest first: the nearest ahead and behind in the original and the target lane,
  then the nearest others by longitudinal distance; rows of ``presence`` (1/0), ``dx`` [m] (centre
  to centre, positive ahead), ``dy`` [m] (lateral, positive towards the target lane), ``dv`` [m/s]
  (their speed minus the ego's), ``acceleration`` [m/s²] (sensed looking back over the last
  low-level step), ``length`` [m] (so bumper gaps can be measured), ``lateral_speed`` [m/s]
  (sensed looking back, positive towards the target lane: a cut-in shows as it begins) and
  ``width`` [m]. Absent rows are zeros.

:func:`decode` turns the vector back into a :class:`Scene`; agents use it, nothing else.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from numba import njit

from hmdp_gym.constants import LANE_WIDTH, VEHICLE_WIDTH
from hmdp_gym.hmdp import N_MODES, Mode

EGO_FEATURES = (
    "lat",
    "speed",
    "acceleration",
    *(f"mode_{m.name.lower()}" for m in Mode),
    "lc_elapsed",
    "lc_duration",
    "lc_start_lat",
    "ref_lane",
    "lanes_beyond_target",
    "lanes_beyond_origin",
)
VEHICLE_FEATURES = ("presence", "dx", "dy", "dv", "acceleration", "length", "lateral_speed", "width")
N_EGO = len(EGO_FEATURES)
N_VEHICLE = len(VEHICLE_FEATURES)

# Typical magnitudes of each feature, used by learning agents to scale their inputs.
EGO_SCALE = np.array([3.8, 30.0, 5.0, 1, 1, 1, 1, 1, 2.4, 2.4, 3.8, 1.0, 1.0, 1.0])
VEHICLE_SCALE = np.array([1.0, 100.0, 3.8, 20.0, 5.0, 5.0, 1.0, 2.5])


def observation_size(vehicles_count: int) -> int:
    return N_EGO + N_VEHICLE * vehicles_count


def feature_scale(vehicles_count: int) -> np.ndarray:
    """Per-feature scale, shape ``(observation_size,)``: divide by it to get O(1) inputs."""
    return np.concatenate([EGO_SCALE, np.tile(VEHICLE_SCALE, vehicles_count)])


@dataclass(frozen=True)
class Scene:
    """A decoded observation; arrays of the present vehicles have shape ``(n,)``."""

    lat: float
    speed: float
    acceleration: float
    mode: Mode
    lc_elapsed: float
    lc_duration: float
    lc_start_lat: float
    ref_lane: int
    dx: np.ndarray
    dy: np.ndarray
    dv: np.ndarray
    others_acceleration: np.ndarray
    others_length: np.ndarray  # [m]
    others_lateral_speed: np.ndarray | None = None  # [m/s], towards the target lane
    others_width: np.ndarray | None = None  # [m]
    lanes_beyond_target: int = 0
    lanes_beyond_origin: int = 0
    others_lane: np.ndarray | None = None  # each row's lane, where rows are one per lane occupied

    def lanes(self, lane_width: float) -> np.ndarray:
        """Lane of each vehicle (0 original, 1 target): the lane of its row (:meth:`in_lanes`), else
        the lane its centre is in."""
        if self.others_lane is not None:
            return self.others_lane
        return np.rint((self.lat + self.dy) / lane_width).astype(np.int64)

    @property
    def others_speed(self) -> np.ndarray:
        return self.speed + self.dv

    def in_lanes(self, lane_width: float, lanes: tuple[int, ...] = (0, 1)) -> Scene:
        """The vehicles as they occupy ``lanes``: a row per vehicle and lane of ``lanes`` its body
        overlaps (a vehicle changing lanes is in both), the others left out; :meth:`lanes` then
        gives each row's lane. A scene already split by lanes is returned as it is."""
        if self.others_lane is not None:
            return self
        widths = np.full(len(self.dx), VEHICLE_WIDTH) if self.others_width is None else self.others_width
        lat = self.lat + self.dy
        centres = np.asarray(lanes, dtype=float) * lane_width
        overlaps = (lat[:, None] - 0.5 * widths[:, None] < centres + 0.5 * lane_width) & (
            lat[:, None] + 0.5 * widths[:, None] > centres - 0.5 * lane_width
        )  # (n, len(lanes)), row-major: a vehicle's lanes in the order given
        index, lane_index = np.nonzero(overlaps)

        def pick(values):
            return None if values is None else values[index]

        return replace(
            self,
            dx=self.dx[index],
            dy=self.dy[index],
            dv=self.dv[index],
            others_acceleration=self.others_acceleration[index],
            others_length=self.others_length[index],
            others_lateral_speed=pick(self.others_lateral_speed),
            others_width=pick(self.others_width),
            others_lane=np.asarray(lanes, dtype=np.int64)[lane_index],
        )


def encode(
    ego: np.ndarray,
    mode: Mode,
    lc: tuple[float, float, float],
    ref_lane: int,
    ego_acceleration: float,
    others: np.ndarray,
    lengths: np.ndarray,
    vehicles_count: int,
    perception_distance: float,
    lateral_speeds: np.ndarray | None = None,
    widths: np.ndarray | None = None,
    lanes_around: tuple[int, int] = (0, 0),
    lane_width: float = LANE_WIDTH,
) -> np.ndarray:
    """Build the observation vector.

    :param ego: ``[x, lat, heading, speed]``
    :param lc: ``(lc_elapsed, lc_duration, lc_start_lat)``
    :param others: ``(n, 4)`` rows ``[x, lat, speed, sensed acceleration]``
    :param lengths: ``(n,)`` their lengths [m]; ``lateral_speeds`` [m/s] and ``widths`` [m]
        ``(n,)`` (default 0 and :data:`~hmdp_gym.constants.VEHICLE_WIDTH`)
    :param lanes_around: ``(lanes beyond the target, lanes beyond the origin)``
    """
    obs = np.zeros(observation_size(vehicles_count))
    obs[0], obs[1], obs[2] = ego[1], ego[3], ego_acceleration
    obs[3 + int(mode)] = 1.0
    obs[3 + N_MODES : 3 + N_MODES + 3] = lc
    obs[3 + N_MODES + 3] = ref_lane
    obs[N_EGO - 2], obs[N_EGO - 1] = lanes_around
    if len(others):
        rows = obs[N_EGO:].reshape(vehicles_count, N_VEHICLE)
        ego_row = np.asarray(ego, dtype=float)[[0, 1, 3]]  # x, lat, speed
        others, lengths = np.asarray(others, dtype=float), np.asarray(lengths, dtype=float)
        n = len(others)
        lateral = np.zeros(n) if lateral_speeds is None else np.asarray(lateral_speeds, dtype=float)
        width = np.full(n, VEHICLE_WIDTH) if widths is None else np.asarray(widths, dtype=float)
        _fill_rows(
            ego_row, others, lengths, lateral, width, float(perception_distance), float(lane_width), rows
        )
    return obs


@njit(cache=True)
def _by_distance(indices, distance) -> None:
    """Stable insertion sort of ``indices`` by ``distance[index]``, in place (ties keep their order)."""
    for k in range(1, indices.shape[0]):
        item = indices[k]
        j = k - 1
        while j >= 0 and distance[item] < distance[indices[j]]:
            indices[j + 1] = indices[j]
            j -= 1
        indices[j + 1] = item


@njit(cache=True)
def _observed(dx, lat, perception_distance, lane_width, count) -> np.ndarray:
    """Indices of the observed vehicles, nearest first.

    The nearest vehicle ahead and behind in the original and the target lane (their centres' lanes)
    come first (so a stopped car beyond a dense platoon is never crowded out), then the nearest
    others by |dx|, up to ``count``.
    """
    distance = np.abs(dx)
    in_range = np.flatnonzero(distance <= perception_distance)
    _by_distance(in_range, distance)
    chosen = np.empty(count, dtype=np.int64)
    k = 0
    for lane in (0, 1):
        for ahead in (True, False):
            for index in in_range:
                if np.rint(lat[index] / lane_width) == lane and (dx[index] >= 0.0) == ahead:
                    if k < count:
                        chosen[k] = index
                        k += 1
                    break
    for index in in_range:
        if k >= count:
            break
        if not (chosen[:k] == index).any():
            chosen[k] = index
            k += 1
    chosen = chosen[:k]
    _by_distance(chosen, distance)
    return chosen


@njit(cache=True)
def _fill_rows(ego, others, lengths, lateral_speeds, widths, perception_distance, lane_width, rows) -> None:
    """The observed vehicles' rows ``[1, dx, dy, dv, acceleration, length, lateral_speed, width]``,
    nearest first.

    :param ego: ``[x, lat, speed]`` of the ego; ``rows``: out, ``(K, N_VEHICLE)`` zeros
    """
    dx = others[:, 0] - ego[0]
    near = _observed(dx, others[:, 1], perception_distance, lane_width, rows.shape[0])
    for k in range(near.shape[0]):
        j = near[k]
        rows[k, 0] = 1.0
        rows[k, 1] = dx[j]
        rows[k, 2] = others[j, 1] - ego[1]
        rows[k, 3] = others[j, 2] - ego[2]
        rows[k, 4] = others[j, 3]
        rows[k, 5] = lengths[j]
        rows[k, 6] = lateral_speeds[j]
        rows[k, 7] = widths[j]


def decode(obs: np.ndarray) -> Scene:
    """Observation vector -> :class:`Scene`. Raises ValueError on a malformed or non-finite one."""
    obs = np.asarray(obs, dtype=float)
    if obs.ndim != 1 or (obs.size - N_EGO) % N_VEHICLE or obs.size < N_EGO:
        raise ValueError(
            f"observation: expected a flat vector of {N_EGO} + {N_VEHICLE}·K values, got shape {obs.shape}"
        )
    bad = np.flatnonzero(~np.isfinite(obs))
    if bad.size:
        raise ValueError(f"observation[{bad[0]}]: expected a finite number, got {obs[bad[0]]!r}")
    one_hot = obs[3 : 3 + N_MODES]
    if not np.isclose(one_hot.sum(), 1.0) or not np.all((one_hot == 0) | (one_hot == 1)):
        raise ValueError(f"observation[3:8]: the mode must be one-hot, got {one_hot.tolist()}")
    rows = obs[N_EGO:].reshape(-1, N_VEHICLE)
    present = rows[:, 0] > 0.5
    lc_elapsed, lc_duration, lc_start_lat = obs[3 + N_MODES : 3 + N_MODES + 3]
    return Scene(
        lat=float(obs[0]),
        speed=float(obs[1]),
        acceleration=float(obs[2]),
        mode=Mode(int(np.argmax(one_hot))),
        lc_elapsed=float(lc_elapsed),
        lc_duration=float(lc_duration),
        lc_start_lat=float(lc_start_lat),
        ref_lane=int(round(obs[3 + N_MODES + 3])),
        dx=rows[present, 1].copy(),
        dy=rows[present, 2].copy(),
        dv=rows[present, 3].copy(),
        others_acceleration=rows[present, 4].copy(),
        others_length=rows[present, 5].copy(),
        others_lateral_speed=rows[present, 6].copy(),
        others_width=rows[present, 7].copy(),
        lanes_beyond_target=int(round(obs[N_EGO - 2])),
        lanes_beyond_origin=int(round(obs[N_EGO - 1])),
    )
