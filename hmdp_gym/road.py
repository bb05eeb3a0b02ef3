"""The env's road as highway-env has it: the scenario's two lanes and a ``Vehicle`` per vehicle.

The world runs on arrays (:mod:`hmdp_gym.world`). :class:`RoadScene` mirrors a
:class:`~hmdp_gym.snapshot.Snapshot` of it in highway-env's objects, for highway-env's viewer
(:mod:`hmdp_gym.rendering`) and for code that reads ``env.unwrapped.road`` and
``env.unwrapped.vehicle`` as it would in highway-env's envs. It is a copy, synced when it is read
or drawn: changing it changes nothing in the world. highway-env's y axis points to the right of
the driving direction, so the right (original) lane sits at y = lane width and the left (target)
lane at y = 0.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from hmdp_gym.snapshot import Snapshot

ROAD_LENGTH = 10000.0  # [m]
ROAD_START = -1000.0  # [m]


class RoadScene:
    """highway-env's ``Road`` of two ``StraightLane`` s, with a ``Vehicle`` for the ego and for
    each vehicle present (:attr:`ego`, :attr:`others`, in the snapshot's order).

    :param lane_width: [m]
    :param record_history: highway-env's ``show_trajectories``: the vehicles keep a history
    """

    def __init__(self, lane_width: float, record_history: bool) -> None:
        network = RoadNetwork()
        lines = ((LineType.CONTINUOUS_LINE, LineType.STRIPED), (LineType.NONE, LineType.CONTINUOUS_LINE))
        for lane_id, y in enumerate((0.0, lane_width)):  # highway-env lane 0 = our left lane
            lane = StraightLane(
                [ROAD_START, y], [ROAD_START + ROAD_LENGTH, y], width=lane_width, line_types=lines[lane_id]
            )
            network.add_lane("a", "b", lane)
        self.lane_width = lane_width
        self.road = Road(network=network, record_history=record_history)
        self.ego = Vehicle(self.road, [0.0, 0.0])
        self.others: list[Vehicle] = []
        self._names: tuple[str, ...] | None = None

    def sync(self, snapshot: Snapshot) -> Road:
        """Place the vehicles as ``snapshot`` has them (new ``Vehicle`` s when vehicles entered or left)."""
        if self._names != snapshot.names:
            self._populate(snapshot)
        width = self.lane_width
        x, lat, heading, speed = snapshot.ego
        ego = self.ego
        ego.position = np.array([x, width - lat])
        ego.heading, ego.speed, ego.crashed = -heading, speed, snapshot.ego_crashed
        for i, vehicle in enumerate(self.others):
            vehicle.position = np.array([snapshot.x[i], width - snapshot.lane[i] * width])
            vehicle.heading, vehicle.speed = 0.0, snapshot.speed[i]
            vehicle.crashed = bool(snapshot.crashed[i])
        return self.road

    def _populate(self, snapshot: Snapshot) -> None:
        self.ego.WIDTH = snapshot.vehicle_width
        self.others = []
        for name, length, width in zip(snapshot.names, snapshot.length, snapshot.width, strict=True):
            vehicle = Vehicle(self.road, [0.0, 0.0])
            vehicle.name = name
            vehicle.LENGTH, vehicle.WIDTH = float(length), float(width)
            self.others.append(vehicle)
        self.road.vehicles = [self.ego, *self.others]
        self._names = snapshot.names
