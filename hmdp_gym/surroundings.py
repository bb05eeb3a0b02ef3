"""The vehicles present around the ego at one instant, as the env's consumers read them.

:class:`Surroundings` is built from the :class:`~hmdp_gym.traffic.Traffic` once per low-level step
and shared by the MPC, the metrics, the observation, the collision test, the roles and the
records: every one of them sees only the vehicles in a lane now (a recorded vehicle exists from
its ``enter`` to its ``exit`` time), each with its own length and width. The searches over them
are compiled kernels (numba, cached), so a step costs little more with a thousand vehicles than
with ten.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hmdp_gym.collision import first_hit
from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.roles import ROLES, role_slots
from hmdp_gym.scenarios.vehicle_schema import LANE_NAMES
from hmdp_gym.traffic import Traffic


@njit(cache=True)
def _fill_table(index, x, lat, speed, sensed, table) -> None:
    """Rows ``[x, lat, speed, sensed acceleration]`` of the vehicles ``index``, out ``(m, 4)``."""
    for k in range(index.shape[0]):
        i = index[k]
        table[k, 0], table[k, 1], table[k, 2], table[k, 3] = x[i], lat[i], speed[i], sensed[i]


@njit(cache=True)
def _nearest_ahead(table, lanes, length, ego_x, ego_length, in_right, in_left) -> tuple[float, float]:
    """Bumper gap [m] and speed [m/s] of the vehicle with the smallest x at or ahead of ``ego_x``
    in the lanes marked ``in_right``, ``in_left``; (inf, 0) if none; ties: the first."""
    best = -1
    for k in range(table.shape[0]):
        in_lane = in_right if lanes[k] == 0 else in_left
        if in_lane and table[k, 0] >= ego_x and (best < 0 or table[k, 0] < table[best, 0]):
            best = k
    if best < 0:
        return math.inf, 0.0
    return table[best, 0] - ego_x - 0.5 * (ego_length + length[best]), table[best, 2]


@njit(cache=True)
def _without_followers(table, lanes, lane, ego_x, out) -> int:
    """The rows of ``table`` but those behind ``ego_x`` in ``lane``, into ``out``; returns how many."""
    m = 0
    for k in range(table.shape[0]):
        if not (lanes[k] == lane and table[k, 0] < ego_x):
            out[m, :] = table[k, :]
            m += 1
    return m


class Surroundings:
    """The present vehicles; arrays of shape ``(m,)``, ``index`` their place in the traffic.

    :param traffic: the traffic now
    :param lane_lat: lateral position of each traffic vehicle's lane centre [m], shape ``(n,)``
    """

    def __init__(self, traffic: Traffic, lane_lat: np.ndarray) -> None:
        index = traffic.active
        self.index = index
        self._traffic = traffic
        if len(index) == traffic.n:  # everybody is present: the traffic's own arrays, no copies
            self.lane, self.length, self.width = traffic.lane, traffic.length, traffic.width
        else:
            self.lane, self.length, self.width = (
                traffic.lane[index],
                traffic.length[index],
                traffic.width[index],
            )
        self.table = np.empty((len(index), 4))
        """Rows ``[x [m], lat [m], speed [m/s], sensed acceleration [m/s²]]``, shape ``(m, 4)``."""
        _fill_table(index, traffic.x, lane_lat, traffic.speed, traffic.sensed_acceleration, self.table)

    @property
    def names(self) -> list[str]:
        return [self._traffic.names[i] for i in self.index.tolist()]

    def first_hit(self, ego: np.ndarray, ego_width: float) -> int | None:
        """Traffic index of a vehicle whose body intersects the ego's (``[x, lat, heading, speed]``), or None."""
        table = self.table
        hit = first_hit(
            ego, VEHICLE_LENGTH, ego_width, self.index, table[:, 0], table[:, 1], self.length, self.width
        )
        return None if hit < 0 else int(hit)

    def gaps(self, ego_x: float) -> dict[str, float | None]:
        """Bumper-to-bumper gap to Or, Og and Ob [m] (None where there is none)."""
        x = self.table[:, 0]
        gaps: dict[str, float | None] = {}
        for role, j in zip(ROLES, role_slots(x, ego_x, self.lane), strict=True):
            # |dx| minus the centre distance at which the bumpers touch [m]
            gaps[role] = None if j < 0 else float(abs(x[j] - ego_x) - 0.5 * (VEHICLE_LENGTH + self.length[j]))
        return gaps

    def leader(self, ego_x: float, in_right: bool, in_left: bool) -> tuple[float, float]:
        """Bumper gap [m] and speed [m/s] of the nearest vehicle ahead (centre at or ahead of the
        ego's) in the lanes marked (right, left); (inf, 0) if none."""
        return _nearest_ahead(self.table, self.lane, self.length, ego_x, VEHICLE_LENGTH, in_right, in_left)

    def without_followers(self, lane: int, ego_x: float) -> np.ndarray:
        """The rows of :attr:`table` but the vehicles behind the ego in ``lane``, ``(k, 4)``."""
        out = np.empty_like(self.table)
        return out[: _without_followers(self.table, self.lane, lane, ego_x, out)]

    def record(self) -> dict:
        """Each vehicle's x [m], speed [m/s] and lane, by name (a low-level record)."""
        return {
            name: {"x": float(row[0]), "speed": float(row[2]), "lane": LANE_NAMES[int(lane)]}
            for name, row, lane in zip(self.names, self.table.tolist(), self.lane.tolist(), strict=True)
        }
