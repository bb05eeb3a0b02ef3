"""Recorded vehicles (``behavior: "replay"``): their recordings, when a reactive one stops following
it, and how they go on past the recording's end.

Two replay modes (env config ``replay``):

* ``"reactive"`` (default): a recorded vehicle follows its recording until the ego's body enters a
  lane it occupies in front of it (the ego's centre ahead of its own), or the vehicle ahead of it
  in a lane it occupies has stopped following its recording; from then on it drives the IDM with
  its recorded speed as the desired speed, as nuPlan's reactive agents do, keeping its recorded
  lateral path. Without the second rule a recorded follower would drive into a leader that
  slowed for the ego.
* ``"log"``: the recording, whatever the ego does (it may rear-end the ego).

Positions, speeds and lateral positions on the recording are its samples, linear in between. A
vehicle recorded to the recording's end (``exit`` null) goes on past it as an IDM driver from its
last recorded state, and a lane change it was making completes to the lane it was heading for.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hmdp_gym import lane_changes
from hmdp_gym.scenarios.vehicle_schema import LANE_CHANGE_DURATION, VehicleSpec
from hmdp_gym.settings import REPLAY_MODES
from hmdp_gym.traffic_kernels import ego_in_lane

SETTLED = 0.2
"""A recording that ends moving sideways slower than this ends in its nearest lane [m/s]."""


@njit(cache=True)
def switched_now(on_log, off_log, bodies, slots, ego, road, out) -> int:
    """The reactive vehicles the ego, or a leader already off its recording, makes leave their
    recording now, into ``out`` in the order found (each lane scanned front to back); returns how
    many. ``on_log`` and ``off_log`` ``(n,)`` are updated."""
    count = 0
    lane, order, start = slots
    for lane_index in range(road.lanes):
        ego_here = ego_in_lane(ego, road, lane_index)
        leader_off_log = False
        for k in range(start[lane_index + 1] - 1, start[lane_index] - 1, -1):
            i = order[k] // 2
            if on_log[i] and (leader_off_log or (ego_here and ego.x > bodies.x[i])):
                on_log[i], off_log[i] = False, True
                out[count] = i
                count += 1
            leader_off_log = off_log[i]
    return count


class Replay:
    """The recorded vehicles of a traffic, by their index in it.

    :param specs: every vehicle of the scenario
    :param mode: ``"reactive"`` or ``"log"``
    :param lane_width: [m]; ``lanes_count``: the road's lanes
    """

    def __init__(
        self, specs: tuple[VehicleSpec, ...], mode: str, lane_width: float, lanes_count: int
    ) -> None:
        if mode not in REPLAY_MODES:
            raise ValueError(f"replay: expected one of {list(REPLAY_MODES)}, got {mode!r}")
        self.mode = mode
        self.lane_width = lane_width
        self.lanes_count = lanes_count
        self.index = [i for i, v in enumerate(specs) if v.behavior == "replay"]
        self.tracks = {i: specs[i].trajectory for i in self.index}
        self.goes_on = {i for i in self.index if not np.isfinite(specs[i].exit)}  # past the recording
        self.on_log = np.zeros(len(specs), dtype=bool)
        self.on_log[self.index] = True
        self.off_log = np.zeros(len(specs), dtype=bool)
        self.switched: list[int] = []  # off their recording for the IDM, in the order they left it
        self._lateral_done: set[int] = set()  # recorded lateral path over
        self._found = np.empty(len(specs), dtype=np.int64)

    def __bool__(self) -> bool:
        return bool(self.index)

    def lateral(self, i: int, t: float, lane: int) -> float:
        """Vehicle i's recorded lateral position at t [m], or its lane's centre if none was recorded."""
        track = self.tracks.get(i)
        recorded = None if track is None else track.lateral(t)
        return lane * self.lane_width if recorded is None else recorded

    def desired_speed(self, i: int, t: float) -> float:
        """The IDM desired speed of a vehicle off its recording: its recorded speed at t [m/s]."""
        return float(np.interp(t, self.tracks[i].times, self.tracks[i].speeds))

    def react(self, bodies, slots, ego, road) -> None:
        """Switch the reactive vehicles that the ego, or a switched leader, makes leave their recording."""
        if self.mode == "reactive" and ego.present and self.on_log.any():
            count = switched_now(self.on_log, self.off_log, bodies, slots, ego, road, self._found)
            self.switched += self._found[:count].tolist()

    def move(self, t1: float, x: np.ndarray, y: np.ndarray, speed: np.ndarray, manoeuvres) -> None:
        """The recorded vehicles at t1 [s]: on their recording, its positions and speeds; off it,
        their recorded lateral path (the IDM moves them along); past its end, the IDM from their
        last state and a lane change completed."""
        for i in self.index:
            track = self.tracks[i]
            past_end = t1 > track.times[-1] + 1e-9
            if past_end and i in self.goes_on:
                self._go_on(i, t1, y, manoeuvres)
                continue
            if self.on_log[i]:  # held at the last sample past the end (the vehicle has left)
                x[i] = np.interp(t1, track.times, track.x)
                speed[i] = np.interp(t1, track.times, track.speeds)
            if track.y is not None and not past_end:
                y[i] = np.interp(t1, track.times, track.y)

    def _go_on(self, i: int, t1: float, y: np.ndarray, manoeuvres) -> None:
        """Vehicle i's recording has ended: from now on an IDM driver, its lane change completed."""
        if self.on_log[i]:
            self.on_log[i], self.off_log[i] = False, True
            self.switched.append(i)
        if i in self._lateral_done:
            return
        self._lateral_done.add(i)
        track = self.tracks[i]
        if track.y is None:
            return
        sideways = (track.y[-1] - track.y[-2]) / (track.times[-1] - track.times[-2])
        position = track.y[-1] / self.lane_width
        lane = (
            np.ceil(position)
            if sideways > SETTLED
            else np.floor(position)
            if sideways < -SETTLED
            else np.rint(position)
        )
        lane = int(min(max(lane, 0), self.lanes_count - 1))
        lane_changes.begin(i, lane, track.times[-1], LANE_CHANGE_DURATION, manoeuvres, y, self.lane_width)
