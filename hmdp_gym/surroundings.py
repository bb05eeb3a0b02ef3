"""The vehicles present around the ego at one instant, as the env's consumers read them.

:class:`Surroundings` is built from the :class:`~hmdp_gym.traffic.Traffic` once per low-level step
and shared by the MPC, the metrics, the observation, the collision test, the roles and the
records: every one of them sees only the vehicles in a lane now (a recorded vehicle exists from
its ``enter`` to its ``exit`` time), each with its own length and width.
"""

from __future__ import annotations

import numpy as np

from hmdp_gym.collision import first_hit
from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.roles import role_gaps
from hmdp_gym.scenarios.schema import LANES
from hmdp_gym.traffic import Traffic


class Surroundings:
    """The present vehicles; arrays of shape ``(m,)``, ``index`` their place in the traffic.

    :param traffic: the traffic now
    :param lane_lat: lateral position of each traffic vehicle's lane centre [m], shape ``(n,)``
    """

    def __init__(self, traffic: Traffic, lane_lat: np.ndarray) -> None:
        index = traffic.active
        self.index = index
        self.names = [traffic.names[i] for i in index.tolist()]
        self.lane = traffic.lane[index]
        self.length = traffic.length[index]
        self.width = traffic.width[index]
        table = np.empty((len(index), 4))
        table[:, 0] = traffic.x[index]
        table[:, 1] = lane_lat[index]
        table[:, 2] = traffic.speed[index]
        table[:, 3] = traffic.sensed_acceleration[index]
        self.table = table
        """Rows ``[x [m], lat [m], speed [m/s], sensed acceleration [m/s²]]``, shape ``(m, 4)``."""

    def first_hit(self, ego: np.ndarray, ego_width: float) -> int | None:
        """Traffic index of a vehicle whose body intersects the ego's (``[x, lat, heading, speed]``), or None."""
        rows = zip(
            self.index.tolist(),
            self.table[:, 0].tolist(),
            self.table[:, 1].tolist(),
            self.length.tolist(),
            self.width.tolist(),
            strict=True,
        )
        return first_hit(tuple(float(v) for v in ego), (VEHICLE_LENGTH, ego_width), rows)

    def gaps(self, ego_x: float) -> dict[str, float | None]:
        """Bumper-to-bumper gap to Or, Og and Ob [m] (None where there is none)."""
        reach = 0.5 * (VEHICLE_LENGTH + self.length)  # centre distance at which bumpers touch [m]
        return role_gaps(self.table[:, 0] - ego_x, self.lane, reach)

    def followers(self, lane: int, ego_x: float) -> np.ndarray:
        """Which vehicles are behind the ego in ``lane``, bool ``(m,)``."""
        return (self.lane == lane) & (self.table[:, 0] < ego_x)

    def record(self) -> dict:
        """Each vehicle's x [m], speed [m/s] and lane, by name (a low-level record)."""
        return {
            name: {"x": float(row[0]), "speed": float(row[2]), "lane": LANES[int(lane)]}
            for name, row, lane in zip(self.names, self.table.tolist(), self.lane.tolist(), strict=True)
        }
