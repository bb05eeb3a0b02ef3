"""The env's road as highway-env has it: the scenario's lanes and a ``Vehicle`` per vehicle.

The world runs on arrays (:mod:`hmdp_gym.world`). :class:`RoadScene` mirrors a
:class:`~hmdp_gym.snapshot.Snapshot` of it in highway-env's objects, for highway-env's viewer
(:mod:`hmdp_gym.rendering`) and for code that reads ``env.unwrapped.road`` and
``env.unwrapped.vehicle`` as it would in highway-env's envs. It is a copy, synced when it is read
or drawn: changing it changes nothing in the world. highway-env's y axis points to the right of
the driving direction and its lane 0 is the leftmost, so our lane k (0 the rightmost of N) is
highway-env's lane N - 1 - k, its centre at y = (N - 1 - k) lane widths; a vehicle at lateral
position y_road [m] and heading h [rad] (positive to the left) is at y = (N - 1) lane widths -
y_road, heading -h.
"""

from __future__ import annotations

import numpy as np
from highway_env.road.lane import LineType, StraightLane
from highway_env.road.road import Road, RoadNetwork
from highway_env.vehicle.kinematics import Vehicle

from hmdp_gym.snapshot import Snapshot

ROAD_LENGTH = 10000.0  # [m]
ROAD_START = -1000.0  # [m]


def lane_lines(index: int, lanes: int) -> tuple[LineType, LineType]:
    """The line types of highway-env lane ``index`` of ``lanes`` (its left side, its right side):
    continuous at the road's edges, striped between lanes (each drawn once, by the lane on its left)."""
    left = LineType.CONTINUOUS_LINE if index == 0 else LineType.NONE
    right = LineType.CONTINUOUS_LINE if index == lanes - 1 else LineType.STRIPED
    return left, right


class RoadScene:
    """highway-env's ``Road`` of ``lanes`` ``StraightLane`` s, with a ``Vehicle`` for the ego and
    for each vehicle present (:attr:`ego`, :attr:`others`, in the snapshot's order).

    :param lane_width: [m]
    :param record_history: highway-env's ``show_trajectories``: the vehicles keep a history
    :param lanes: how many lanes the road has (2 to 5)
    """

    def __init__(self, lane_width: float, record_history: bool, lanes: int = 2) -> None:
        network = RoadNetwork()
        for index in range(lanes):  # highway-env lane 0 = our leftmost lane, lanes - 1
            y = index * lane_width
            lane = StraightLane(
                [ROAD_START, y],
                [ROAD_START + ROAD_LENGTH, y],
                width=lane_width,
                line_types=lane_lines(index, lanes),
            )
            network.add_lane("a", "b", lane)
        self.lane_width = lane_width
        self.lanes = lanes
        self.road = Road(network=network, record_history=record_history)
        self.ego = Vehicle(self.road, [0.0, 0.0])
        self.others: list[Vehicle] = []
        self._names: tuple[str, ...] | None = None

    def lateral(self, y: float) -> float:
        """highway-env's y [m] of a lateral position ``y`` in road coordinates [m]."""
        return (self.lanes - 1) * self.lane_width - y

    def sync(self, snapshot: Snapshot) -> Road:
        """Place the vehicles as ``snapshot`` has them (new ``Vehicle`` s when vehicles entered or left)."""
        if self._names != snapshot.names:
            self._populate(snapshot)
        x, y, heading, speed = snapshot.ego
        ego = self.ego
        ego.position = np.array([x, self.lateral(y)])
        ego.heading, ego.speed, ego.crashed = -heading, speed, snapshot.ego_crashed
        rows = zip(
            self.others,
            snapshot.x.tolist(),
            snapshot.y.tolist(),
            snapshot.heading.tolist(),
            snapshot.speed.tolist(),
            snapshot.crashed.tolist(),
            strict=True,
        )
        for vehicle, vx, vy, vheading, vspeed, crashed in rows:
            vehicle.position = np.array([vx, self.lateral(vy)])
            vehicle.heading, vehicle.speed, vehicle.crashed = -vheading, vspeed, bool(crashed)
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
