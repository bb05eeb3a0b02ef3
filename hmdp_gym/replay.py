"""Recorded vehicles (``behavior: "replay"``): their recordings, and when a reactive one stops following it.

Two replay modes (env config ``replay``):

* ``"reactive"`` (default): a recorded vehicle follows its recording until the ego's body enters
  its lane in front of it (the ego's centre ahead of its own), or the vehicle ahead of it in its
  lane has stopped following its recording; from then on it drives the IDM with its recorded
  speed as the desired speed, as nuPlan's reactive agents do. Without the second rule a recorded
  follower would drive into a leader that slowed for the ego.
* ``"log"``: the recording, whatever the ego does (it may rear-end the ego).

Positions and speeds on the recording are its samples, linear in between, so a replay reproduces
the recorded positions, not integrated speeds.
"""

from __future__ import annotations

import numpy as np

from hmdp_gym.scenarios.vehicle_schema import VehicleSpec
from hmdp_gym.settings import REPLAY_MODES


class Replay:
    """The recorded vehicles of a traffic, by their index in it.

    :param specs: every vehicle of the scenario
    :param mode: ``"reactive"`` or ``"log"``
    """

    def __init__(self, specs: tuple[VehicleSpec, ...], mode: str) -> None:
        if mode not in REPLAY_MODES:
            raise ValueError(f"replay: expected one of {list(REPLAY_MODES)}, got {mode!r}")
        self.mode = mode
        self.index = [i for i, v in enumerate(specs) if v.behavior == "replay"]
        self.tracks = {i: specs[i].trajectory for i in self.index}
        self.on_log = set(self.index)  # still following their recording
        self.switched: list[int] = []  # left their recording for the IDM, in the order they did

    def __bool__(self) -> bool:
        return bool(self.index)

    def position(self, i: int, t: float) -> tuple[float, float]:
        """Recorded (x [m], speed [m/s]) of vehicle i at time t [s]."""
        track = self.tracks[i]
        return float(np.interp(t, track.times, track.x)), float(np.interp(t, track.times, track.speeds))

    def desired_speed(self, i: int, t: float) -> float:
        """The IDM desired speed of a vehicle that left its recording: its recorded speed at t [m/s]."""
        return float(np.interp(t, self.tracks[i].times, self.tracks[i].speeds))

    def react(self, xs: list[float], lanes: list[int], present: list[bool], ego) -> None:
        """Switch the reactive vehicles the ego (``(x, speed, lanes_occupied)``) or a switched
        leader now makes leave their recording; each lane is scanned front to back."""
        if self.mode != "reactive" or not self.on_log or ego is None:
            return
        ego_x, _, occupied = ego
        for lane in (0, 1):
            members = sorted(
                (i for i in range(len(xs)) if lanes[i] == lane and present[i]), key=lambda i: -xs[i]
            )
            leader_off_log = False
            for i in members:
                if i in self.on_log and (leader_off_log or (occupied[lane] and ego_x > xs[i])):
                    self.on_log.discard(i)
                    self.switched.append(i)
                leader_off_log = i in self.switched
