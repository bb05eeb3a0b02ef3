"""Surrounding traffic on a straight road of 2 to 5 lanes: IDM and MOBIL drivers, scripted and
recorded vehicles, changing lanes with continuous lateral motion.

Four behaviours (the manual's Environment page): ``"idm"`` vehicles follow the Intelligent Driver
Model towards a desired speed (which may follow a profile) and react to their leader, the ego
included once its body overlaps their lane; ``"mobil"`` ones also change lanes by MOBIL
(:mod:`hmdp_gym.lane_changes`); ``"profile"`` vehicles follow their speed profile exactly and react
to nothing; ``"replay"`` vehicles follow their recording (:mod:`hmdp_gym.replay`). ``"idm"`` and
``"profile"`` vehicles change lanes where their scenario scripts it. A vehicle occupies every lane
its body overlaps, for leaders, followers and collisions alike (:mod:`hmdp_gym.traffic_kernels`).
A vehicle exists from its ``enter`` to its ``exit`` time; gaps are bumper to bumper with each
vehicle's own length.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hmdp_gym import lane_changes
from hmdp_gym import traffic_kernels as kernels
from hmdp_gym.constants import LANE_WIDTH, VEHICLE_LENGTH, VEHICLE_WIDTH
from hmdp_gym.elementary import atan2
from hmdp_gym.idm import BRAKE_LIMIT
from hmdp_gym.replay import Replay
from hmdp_gym.scenarios.schema import Scenario

CHANGING_SPEED = 0.2
"""A vehicle moving sideways faster than this is changing lanes (a recorded one) [m/s]."""


class EgoPose(NamedTuple):
    """The ego as the traffic sees it, in road coordinates (lane k's centre at k lane widths)."""

    x: float
    """[m]"""
    y: float
    """[m]"""
    speed: float
    """[m/s]"""
    target_lane: int
    """The lane its lane change heads for while one is in progress, else -1."""


class Traffic:
    """State of the surrounding vehicles, arrays of shape ``(n,)``, in road coordinates.

    ``x`` [m], ``y`` [m] (lateral, lane k's centre at k lane widths), ``speed`` [m/s],
    ``lateral_speed`` and ``sensed_acceleration`` (looking back over the last step) [m/s, m/s²],
    ``present`` (on the road now), ``crashed`` are updated in place by :meth:`step`; ``lane`` is
    the lane of each centre now; ``length`` and ``width`` [m] never change. ``active`` indexes the
    present vehicles.

    :param scenario: the validated scenario
    :param replay: how recorded vehicles are replayed, ``"reactive"`` or ``"log"``
    :param lane_width: [m]; ``ego_width``: the ego's width [m]
    """

    def __init__(
        self,
        scenario: Scenario,
        replay: str = "reactive",
        lane_width: float = LANE_WIDTH,
        ego_width: float = VEHICLE_WIDTH,
    ) -> None:
        specs = scenario.vehicles
        self.n = len(specs)
        self.lane_width = lane_width
        self._ego_half_width = 0.5 * ego_width  # [m]
        self.road = kernels.Road(scenario.lanes_count, float(lane_width))
        self.names = [v.name for v in specs]
        self.x = np.array([v.x for v in specs], dtype=float)
        self.speed = np.array([v.initial_speed for v in specs], dtype=float)
        self.length = np.array([v.length for v in specs], dtype=float)  # [m]
        self.width = np.array([v.width for v in specs], dtype=float)  # [m]
        self.enter = np.array([v.enter for v in specs], dtype=float)  # [s]
        self.exit = np.array([v.exit for v in specs], dtype=float)  # [s]
        self.replay = Replay(specs, replay, lane_width, scenario.lanes_count)
        self.y = np.array([self.replay.lateral(i, v.enter, v.lane) for i, v in enumerate(specs)], dtype=float)
        self.lane = np.array([v.lane for v in specs], dtype=np.int64)
        self.lateral_speed = np.zeros(self.n)
        self._varying = bool(np.any(self.enter > 0.0) or np.any(np.isfinite(self.exit)))
        self.present = np.array([v.present(0.0) for v in specs], dtype=bool)
        self.active = np.flatnonzero(self.present)
        self.profiles = [v.profile for v in specs]
        self.crashed = np.zeros(self.n, dtype=bool)
        self.time = 0.0
        self._x0 = self.x.copy()
        self._setup_kernels(specs)
        self._setup_lane_changes(specs)
        self.sensed_acceleration = self._initial_acceleration()
        self.acceleration = self.sensed_acceleration.copy()

    # ------------------------------------------------------------------ set-up
    def _setup_kernels(self, specs) -> None:
        """The kernels' views of the vehicles (arrays updated in place, never rebound) and buffers."""
        self.bodies = kernels.Bodies(
            self.x, self.y, self.speed, 0.5 * self.length, 0.5 * self.width, self.present
        )
        lanes = self.road.lanes
        self.slots = kernels.Slots(np.full(2 * self.n, kernels.NO_LANE, dtype=np.int64),
                                   np.arange(2 * self.n, dtype=np.int64), np.zeros(lanes + 1, dtype=np.int64))  # fmt: skip
        self.leader = np.full(self.n, kernels.NOBODY, dtype=np.int64)  # each IDM driver's leader
        self._previous_speed, self._previous_y = np.empty(self.n), np.empty(self.n)
        drivers = [i for i, v in enumerate(specs) if v.behavior in ("idm", "mobil")]
        self._drivers = np.array(drivers, dtype=np.int64)
        self.max_acceleration = np.array([v.max_acceleration for v in specs], dtype=float)
        self._dynamic_targets = [i for i in drivers if not self.profiles[i].is_constant]
        self.target_speed = np.array([p.speed(0.0) for p in self.profiles], dtype=float)
        self.profile_index = [i for i, v in enumerate(specs) if v.behavior == "profile"]

    def _setup_lane_changes(self, specs) -> None:
        n = self.n
        self.manoeuvres = lane_changes.Manoeuvres(np.full(n, kernels.NO_LANE, dtype=np.int64),
                                                   np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n))  # fmt: skip
        self._scripts = {i: list(v.lane_changes) for i, v in enumerate(specs) if v.lane_changes}
        mobil = [i for i, v in enumerate(specs) if v.behavior == "mobil"]
        self.mobil = lane_changes.MobilDrivers(
            np.array(mobil, dtype=np.int64),
            np.array([specs[i].mobil.politeness for i in mobil], dtype=float),
            np.array([specs[i].mobil.gain for i in mobil], dtype=float),
            np.array([specs[i].mobil.max_braking for i in mobil], dtype=float),
            np.array([specs[i].lane_change_duration for i in mobil], dtype=float),
        )
        # highway-env starts each driver's decision timer at a phase of its own, from its position.
        self._mobil_timer = np.array([(self.x[i] + self.y[i]) * math.pi % 1.0 for i in mobil], dtype=float)

    def _initial_acceleration(self) -> np.ndarray:
        """Each vehicle's acceleration at t = 0 [m/s²]: the IDM's now, a profile's or recording's."""
        acc = np.zeros(self.n)
        for i in self.profile_index + self.replay.index:
            acc[i] = self.profiles[i].acceleration(0.0)
        if len(self._drivers):
            kernels.occupy(self.bodies, self.road, self.slots)
            ego = self._ego_view(None)
            kernels.idm_step(self._idm_drivers(), self.bodies, self.slots, ego, self.road, BRAKE_LIMIT,
                             1.0, False, acc, self.leader)  # fmt: skip
        return acc

    # ------------------------------------------------------------------ views
    def _ego_view(self, ego: EgoPose | None) -> kernels.Ego:
        if ego is None:  # before the first step: nobody reacts to the ego
            return kernels.Ego(
                False, 0.0, 0.0, 0.0, 0.5 * VEHICLE_LENGTH, self._ego_half_width, kernels.NO_LANE
            )
        return kernels.Ego(True, float(ego.x), float(ego.y), float(ego.speed), 0.5 * VEHICLE_LENGTH,
                           self._ego_half_width, int(ego.target_lane))  # fmt: skip

    def _idm_drivers(self) -> kernels.IDMDrivers:
        index = np.array([*self._drivers.tolist(), *self.replay.switched], dtype=np.int64)
        for i in self._dynamic_targets:
            self.target_speed[i] = self.profiles[i].speed(self.time)
        for i in self.replay.switched:
            self.target_speed[i] = self.replay.desired_speed(i, self.time)
        return kernels.IDMDrivers(index, self.target_speed[index], self.max_acceleration[index],
                                  self.manoeuvres.target_lane, self.crashed)  # fmt: skip

    @property
    def changing(self) -> np.ndarray:
        """Which vehicles are changing lanes now: a lane change in progress, or moving sideways."""
        return (self.manoeuvres.target_lane != kernels.NO_LANE) | (
            np.abs(self.lateral_speed) > CHANGING_SPEED
        )

    @property
    def heading(self) -> np.ndarray:
        """Each vehicle's heading as its path gives it [rad] (positive towards the left): a lane
        change's quintic path at this instant (as the ego's heading is its reference's), a
        recording's path over the last step, straight ahead otherwise."""
        rate = np.zeros(self.n)
        rate[self.replay.index] = self.lateral_speed[self.replay.index]
        lane_changes.path_rates(self.manoeuvres, self.time, rate)
        heading = np.zeros(self.n)
        for i in np.flatnonzero(rate).tolist():  # straight ahead (0) unless moving sideways
            heading[i] = atan2(float(rate[i]), max(float(self.speed[i]), 1e-6))
        return heading

    # ------------------------------------------------------------------ the step
    def step(self, dt: float, ego: EgoPose | None = None) -> None:
        """Advance all vehicles by ``dt`` [s]; they react to the ``ego`` now (None: to nothing)."""
        t, t1 = self.time, self.time + dt
        view = self._ego_view(ego)
        self._previous_speed[:] = self.speed
        self._previous_y[:] = self.y
        kernels.occupy(self.bodies, self.road, self.slots)
        if self.replay:
            self.replay.react(self.bodies, self.slots, view, self.road)
        self._lane_change_decisions(t, dt, view)
        kernels.idm_step(self._idm_drivers(), self.bodies, self.slots, view, self.road, BRAKE_LIMIT, dt,
                         True, self.acceleration, self.leader)  # fmt: skip
        for i in self.profile_index:
            self.x[i] = self._x0[i] + self.profiles[i].distance(self.enter[i], t1)
            self.speed[i] = self.profiles[i].speed(t1)
        self.replay.move(t1, self.x, self.y, self.speed, self.manoeuvres)
        lane_changes.advance_lateral(self.manoeuvres, t1, self.y)
        if self._varying:
            self._update_presence(t, t1)
        self.time = t1
        kernels.sensed_rates(self.speed, self._previous_speed, dt, self.sensed_acceleration)
        kernels.sensed_rates(self.y, self._previous_y, dt, self.lateral_speed)
        np.rint(self.y / self.lane_width, out=self._previous_y)
        self.lane[:] = np.clip(self._previous_y, 0, self.road.lanes - 1).astype(np.int64)

    def _lane_change_decisions(self, t: float, dt: float, view: kernels.Ego) -> None:
        """Scripted lane changes that begin within this step (on their path from their own start
        time, so the path is exact at every step's end), and MOBIL's decisions."""
        for i, script in self._scripts.items():
            if script and script[0].time < t + dt - 1e-9 and self.present[i] and not self.crashed[i]:
                change = script.pop(0)
                lane_changes.begin(
                    i, change.lane, change.time, change.duration, self.manoeuvres, self.y, self.lane_width
                )
        if len(self.mobil.index):
            drivers = lane_changes.Drivers(self.target_speed, self.max_acceleration)
            lane_changes.mobil_step(self.mobil, self._mobil_timer, dt, t, drivers, self.bodies, self.slots,
                                    view, self.road, self.manoeuvres, self.crashed)  # fmt: skip

    def _update_presence(self, t0: float, t1: float) -> None:
        """Who is on the road at t1 [s] after a step from t0; a vehicle waits at its entry state
        (``x`` at ``enter``) until the step after it entered."""
        waiting = t0 < self.enter - 1e-9
        if waiting.any():
            self.x[waiting] = self._x0[waiting]
            self.speed[waiting] = [self.profiles[i].speed(self.enter[i]) for i in np.flatnonzero(waiting)]
        self.present[:] = (self.enter - 1e-9 <= t1) & (t1 < self.exit - 1e-9)
        self.active = np.flatnonzero(self.present)

    def mark_same_lane_collisions(self) -> None:
        """Vehicles whose bodies overlap in a lane they share are crashed (they stop)."""
        kernels.occupy(self.bodies, self.road, self.slots)
        kernels.mark_collisions(self.bodies, self.slots, self.crashed)
