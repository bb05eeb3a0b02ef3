"""The vehicles present around the ego at one instant, in the ego's lane-change frame.

:class:`Surroundings` is built from the :class:`~hmdp_gym.traffic.Traffic` once per low-level step
and shared by the MPC, the metrics, the observation, the collision test, the roles and the
records. Lateral quantities are in the ego's lane-change frame: measured from the centre of the
ego's original lane towards its target lane (so lane 0 is the original lane, lane 1 the target
lane, -1 the lane on the original lane's other side, 2 the one beyond the target). Two views:

* the vehicles, one row each (``table``, with ``length``, ``width``, ``heading``,
  ``lateral_speed``, ``changing``, ``index``): the MPC, the collision test, the observation;
* the lanes they occupy, a row per vehicle and lane its body overlaps (``lane_table``,
  ``lane``, ``lane_length``): a vehicle changing lanes is in both, for the roles, the leaders and
  the metrics.

The searches over them are compiled kernels (numba, cached), so a step costs little more with a
thousand vehicles than with ten.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hmdp_gym.collision import first_hit
from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.roles import ROLES, role_slots
from hmdp_gym.traffic import Traffic


@njit(cache=True)
def _frame_rows(index, x, y, speed, sensed, origin_y, direction, table) -> None:
    """Rows ``[x, lat, speed, sensed acceleration]`` of the vehicles ``index``, lat in the frame."""
    for k in range(index.shape[0]):
        i = index[k]
        table[k, 0], table[k, 1], table[k, 2], table[k, 3] = (
            x[i],
            (y[i] - origin_y) * direction,
            speed[i],
            sensed[i],
        )


@njit(cache=True)
def _occupancy(table, half_width, lane_width, rows, lanes) -> int:
    """A row per vehicle of ``table`` and frame lane its body overlaps (in vehicle order, the lower
    lane first): the vehicle's row in ``rows``, the lane in ``lanes``; returns how many."""
    m, half_lane = 0, 0.5 * lane_width
    for k in range(table.shape[0]):
        lat, half = table[k, 1], half_width[k]
        low = int(math.floor((lat - half + half_lane) / lane_width))
        high = int(math.ceil((lat + half - half_lane) / lane_width))
        for lane in range(low, high + 1):
            centre = lane * lane_width
            if lat - half < centre + half_lane and lat + half > centre - half_lane:
                rows[m], lanes[m] = k, lane
                m += 1
    return m


@njit(cache=True)
def _nearest_ahead(table, lanes, length, ego_x, ego_length, in_right, in_left) -> tuple[float, float]:
    """Bumper gap [m] and speed [m/s] of the vehicle with the smallest x at or ahead of ``ego_x``
    in frame lanes 0 (``in_right``) and 1 (``in_left``); (inf, 0) if none; ties: the first."""
    best = -1
    for k in range(table.shape[0]):
        in_lane = (in_right and lanes[k] == 0) or (in_left and lanes[k] == 1)
        if in_lane and table[k, 0] >= ego_x and (best < 0 or table[k, 0] < table[best, 0]):
            best = k
    if best < 0:
        return math.inf, 0.0
    return table[best, 0] - ego_x - 0.5 * (ego_length + length[best]), table[best, 2]


@njit(cache=True)
def _followers(table, rows, lanes, count, lane, ego_x, changing, keep) -> None:
    """``keep[k]`` False for the vehicles behind ``ego_x`` that occupy ``lane`` alone and keep it."""
    keep[:] = True
    for r in range(count):
        k = rows[r]
        alone = (r == 0 or rows[r - 1] != k) and (r + 1 == count or rows[r + 1] != k)
        if lanes[r] == lane and alone and not changing[k] and table[k, 0] < ego_x:
            keep[k] = False


class Surroundings:
    """The present vehicles in the ego's lane-change frame (see the module).

    :param traffic: the traffic now
    :param origin_y: the ego's original lane's centre in road coordinates [m]
    :param direction: +1 if the target lane is to the left, -1 to the right
    """

    def __init__(self, traffic: Traffic, origin_y: float = 0.0, direction: int = 1) -> None:
        index = traffic.active
        self.index = index
        self._traffic = traffic
        everybody = len(index) == traffic.n  # everybody present: the traffic's own arrays, no copies
        self.length = traffic.length if everybody else traffic.length[index]
        self.width = traffic.width if everybody else traffic.width[index]
        self.changing = traffic.changing[index]
        self.lateral_speed = traffic.lateral_speed[index] * direction
        self.table = np.empty((len(index), 4))
        """Rows ``[x [m], lat [m], speed [m/s], sensed acceleration [m/s²]]``, shape ``(m, 4)``."""
        _frame_rows(index, traffic.x, traffic.y, traffic.speed, traffic.sensed_acceleration, origin_y,
                    float(direction), self.table)  # fmt: skip
        self._direction = direction
        rows, lanes = np.empty(2 * len(index), dtype=np.int64), np.empty(2 * len(index), dtype=np.int64)
        count = _occupancy(self.table, 0.5 * self.width, traffic.lane_width, rows, lanes)
        self._rows = rows[:count]
        self.lane = lanes[:count]
        """The frame lane of each row of :attr:`lane_table`."""
        self.lane_table = self.table[self._rows] if count != len(index) else self.table
        """:attr:`table`'s row of the vehicle of each lane it occupies, ``(rows, 4)``."""
        self.lane_length = self.length[self._rows] if count != len(index) else self.length

    @property
    def names(self) -> list[str]:
        return [self._traffic.names[i] for i in self.index.tolist()]

    @property
    def heading(self) -> np.ndarray:
        """Each vehicle's heading in the frame [rad]."""
        return self._traffic.heading[self.index] * self._direction

    def first_hit(self, ego: np.ndarray, ego_width: float) -> int | None:
        """Traffic index of a vehicle whose body intersects the ego's (``[x, lat, heading, speed]``), or None."""
        table = self.table
        hit = first_hit(ego, VEHICLE_LENGTH, ego_width, self.index, table[:, 0], table[:, 1], self.heading,
                        self.length, self.width)  # fmt: skip
        return None if hit < 0 else int(hit)

    def gaps(self, ego_x: float) -> dict[str, float | None]:
        """Bumper-to-bumper gap to Or, Og and Ob [m] (None where there is none)."""
        x = self.lane_table[:, 0]
        gaps: dict[str, float | None] = {}
        for role, j in zip(ROLES, role_slots(x, ego_x, self.lane), strict=True):
            # |dx| minus the centre distance at which the bumpers touch [m]
            gaps[role] = (
                None if j < 0 else float(abs(x[j] - ego_x) - 0.5 * (VEHICLE_LENGTH + self.lane_length[j]))
            )
        return gaps

    def leader(self, ego_x: float, in_right: bool, in_left: bool) -> tuple[float, float]:
        """Bumper gap [m] and speed [m/s] of the nearest vehicle ahead (centre at or ahead of the
        ego's) occupying frame lane 0 (``in_right``) or 1 (``in_left``); (inf, 0) if none."""
        return _nearest_ahead(
            self.lane_table, self.lane, self.lane_length, ego_x, VEHICLE_LENGTH, in_right, in_left
        )

    def without_followers(self, lane: int, ego_x: float) -> np.ndarray:
        """The rows of :attr:`table` but the vehicles behind the ego that keep ``lane`` alone, ``(k, 4)``."""
        keep = np.empty(len(self.table), dtype=np.bool_)
        _followers(self.table, self._rows, self.lane, len(self._rows), lane, ego_x, self.changing, keep)
        return self.table[keep]

    def record(self) -> dict:
        """Each vehicle's x [m], lateral position y [m] and lane in road coordinates (lane k's
        centre at k lane widths) and speed [m/s], by name (a low-level record)."""
        traffic, index = self._traffic, self.index.tolist()
        return {
            traffic.names[i]: {
                "x": float(traffic.x[i]),
                "y": float(traffic.y[i]),
                "speed": float(traffic.speed[i]),
                "lane": int(traffic.lane[i]),
            }
            for i in index
        }
