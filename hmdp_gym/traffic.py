"""Surrounding traffic: vehicles that keep their lanes, simulated together with numpy.

Three behaviours (README, The environment): ``"idm"`` vehicles follow the Intelligent Driver Model
towards a desired speed (which may follow a profile) and react to their leader, the ego included
once its body overlaps their lane; ``"profile"`` vehicles follow their speed profile exactly and
react to nothing; ``"replay"`` vehicles follow their recording (:mod:`hmdp_gym.replay`). Vehicles
never change lane, so the leader search is a sort per lane, not highway-env's all-pairs neighbour
search (compiled, :mod:`hmdp_gym.traffic_kernels`). A vehicle exists from its ``enter`` to its
``exit`` time; gaps are bumper to bumper with each vehicle's own length.
"""

from __future__ import annotations

import numpy as np

from hmdp_gym import traffic_kernels as kernels
from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.idm import BRAKE_LIMIT, idm_acceleration
from hmdp_gym.replay import Replay
from hmdp_gym.scenarios.schema import Scenario

EGO_HALF_LENGTH = 0.5 * VEHICLE_LENGTH  # the ego's half length [m]
EgoOccupancy = tuple[float, float, "tuple[bool, bool] | np.ndarray"]
"""``(x [m], speed [m/s], lanes_occupied)`` of the ego; lanes_occupied indexable by lane (0, 1)."""


def _check_two_lane_world(scenario: Scenario) -> None:
    """Until the traffic simulates lateral motion: a scenario beyond the two-lane world is refused."""
    beyond = (
        scenario.lanes_count != 2
        or scenario.target_lane != 1
        or any(
            v.behavior == "mobil"
            or v.lane_changes
            or (v.trajectory is not None and v.trajectory.y is not None)
            for v in scenario.vehicles
        )
    )
    if beyond:
        raise NotImplementedError(
            f"scenario {scenario.name!r}: more lanes and lane-changing traffic are not simulated yet"
        )


class Traffic:
    """State of the surrounding vehicles, arrays of shape ``(n,)``.

    ``x`` [m], ``speed`` [m/s], ``sensed_acceleration`` [m/s²] and ``present`` (in its lane now)
    are updated in place by :meth:`step`; ``lane`` (0 right, 1 left), ``length`` and ``width``
    [m] never change. ``active`` indexes the present vehicles.

    :param scenario: the validated scenario
    :param replay: how recorded vehicles are replayed, ``"reactive"`` or ``"log"``
    """

    def __init__(self, scenario: Scenario, replay: str = "reactive") -> None:
        _check_two_lane_world(scenario)
        specs = scenario.vehicles
        self.n = len(specs)
        self.names = [v.name for v in specs]
        self.lane = np.array([v.lane for v in specs], dtype=np.int64)
        self.x = np.array([v.x for v in specs], dtype=float)
        self.speed = np.array([v.initial_speed for v in specs], dtype=float)
        self.length = np.array([v.length for v in specs], dtype=float)  # [m]
        self.width = np.array([v.width for v in specs], dtype=float)  # [m]
        self.half = 0.5 * self.length  # [m]
        self.enter = np.array([v.enter for v in specs], dtype=float)  # [s]
        self.exit = np.array([v.exit for v in specs], dtype=float)  # [s]
        self.replay = Replay(specs, replay)
        # Presence changes only where a vehicle enters late or leaves: else every vehicle, always.
        self._varying = bool(np.any(self.enter > 0.0) or np.any(np.isfinite(self.exit)))
        self.present = np.array([v.present(0.0) for v in specs], dtype=bool)
        self.active = np.flatnonzero(self.present)
        self.profiles = [v.profile for v in specs]
        self.is_profile = np.array([v.behavior == "profile" for v in specs], dtype=bool)
        self.acc_max = np.array([v.max_acceleration for v in specs], dtype=float)
        self.crashed = np.zeros(self.n, dtype=bool)
        self.time = 0.0
        self._x0 = self.x.copy()
        self._setup_kernels(specs)
        # The sensed acceleration at t = 0 is each vehicle's acceleration at that instant.
        self.sensed_acceleration = self._initial_acceleration()
        self.acceleration = self.sensed_acceleration.copy()

    def _setup_kernels(self, specs) -> None:
        """Static index sets (vehicles never change lane or behaviour) and the kernels' buffers."""
        self._order = np.arange(self.n)  # (lane, x, index) order, kept sorted by the kernels
        self._gap = np.empty(self.n)  # bumper gap to each vehicle's leader [m]
        self._lead_speed = np.empty(self.n)  # its speed [m/s]
        # The kernels' view of the vehicles (arrays updated in place, never rebound).
        self._vehicles = kernels.Vehicles(self._order, self.lane, self.present, self.x, self.speed, self.half)
        self._previous_speed = np.empty(self.n)
        self._idm_index = np.flatnonzero([v.behavior == "idm" for v in specs])
        self._idm_acc_max = self.acc_max[self._idm_index]
        self._idm_target = np.array([self.profiles[i].speed(0.0) for i in self._idm_index], dtype=float)
        # IDM vehicles whose desired speed varies: (position in the IDM subset, profile).
        self._idm_dynamic = [
            (k, self.profiles[i])
            for k, i in enumerate(self._idm_index.tolist())
            if not self.profiles[i].is_constant
        ]
        profile_index = np.flatnonzero(self.is_profile)
        # Profile vehicles: constant ones move at their speed; the others integrate the profile.
        self._profile_constant = np.array(
            [i for i in profile_index.tolist() if self.profiles[i].is_constant], dtype=np.int64
        )
        self._profile_dynamic = [int(i) for i in profile_index if not self.profiles[i].is_constant]
        constant = self._profile_constant
        self._constant = kernels.ConstantSpeed(
            constant, self._x0[constant], self.enter[constant], self.speed[constant]
        )
        self._initial_index = np.array([*profile_index.tolist(), *self.replay.index], dtype=np.int64)

    def _initial_acceleration(self) -> np.ndarray:
        acc = np.zeros(self.n)
        for i in self._initial_index.tolist():
            acc[i] = self.profiles[i].acceleration(0.0)
        if len(self._idm_index):
            self._leaders(None)
            kernels.idm_step(
                self._idm_arguments(acc, 1.0, apply=False), self._gap, self._lead_speed, self.x, self.speed
            )
        return acc

    def _idm_targets(self) -> np.ndarray:
        """Desired speed of the IDM vehicles now [m/s], shape ``(n_idm,)``."""
        if not self._idm_dynamic:
            return self._idm_target
        target = self._idm_target.copy()
        for k, profile in self._idm_dynamic:
            target[k] = profile.speed(self.time)
        return target

    def _idm_arguments(self, acceleration: np.ndarray, dt: float, apply: bool) -> kernels.IDMVehicles:
        """The IDM vehicles as :func:`~hmdp_gym.traffic_kernels.idm_step` takes them, the
        accelerations written to ``acceleration``, a step of ``dt`` [s] applied or not."""
        step = kernels.IDMStep(BRAKE_LIMIT, float(dt), bool(apply), bool(apply))
        return kernels.IDMVehicles(
            self._idm_index, self._idm_targets(), self._idm_acc_max, self.crashed, step, acceleration
        )

    def _occupancy(self, ego: EgoOccupancy | None) -> kernels.Ego:
        """The ego as the leader search takes it."""
        if ego is None:
            return kernels.Ego(0.0, 0.0, EGO_HALF_LENGTH, False, False)
        return kernels.Ego(float(ego[0]), float(ego[1]), EGO_HALF_LENGTH, bool(ego[2][0]), bool(ego[2][1]))

    def _leaders(self, ego: EgoOccupancy | None) -> None:
        """Fill ``_gap`` and ``_lead_speed``: each vehicle's leader now (inf gap if none)."""
        kernels.leaders(self._vehicles, self._occupancy(ego), self._gap, self._lead_speed)

    def _leader_gaps(self, ego: EgoOccupancy | None) -> tuple[np.ndarray, np.ndarray]:
        """Bumper-to-bumper gap [m] and speed [m/s] of each vehicle's leader (inf gap if none).

        :param ego: ``(x, speed, lanes_occupied)`` of the ego, lanes_occupied a bool pair
        """
        self._leaders(ego)
        return self._gap.copy(), self._lead_speed.copy()

    def step(self, dt: float, ego: EgoOccupancy | None = None) -> None:
        """Advance all vehicles by ``dt`` [s]; ``ego`` as in :meth:`_leader_gaps`."""
        replay = self.replay
        if replay:
            replay.react(self.x.tolist(), self.lane.tolist(), self.present.tolist(), ego)
        t1 = self.time + dt
        idm = self._idm_arguments(self.acceleration, dt, apply=True)
        leader = (self._gap, self._lead_speed)
        kernels.advance(
            self._vehicles, self._occupancy(ego), *leader, idm, self._constant, t1, self._previous_speed
        )
        if replay.switched:
            self._switched_step(dt)
        for i in self._profile_dynamic:
            self.x[i] = self._x0[i] + self.profiles[i].distance(self.enter[i], t1)
            self.speed[i] = self.profiles[i].speed(t1)
        for i in replay.on_log:
            self.x[i], self.speed[i] = replay.position(i, t1)
        if self._varying:
            self._update_presence(self.time, t1)
        self.time = t1
        kernels.sensed_acceleration(self.speed, self._previous_speed, dt, self.sensed_acceleration)

    def _switched_step(self, dt: float) -> None:
        """Recorded vehicles that left their recording: one IDM (Euler) step towards their recorded speed."""
        for i in self.replay.switched:
            speed = max(float(self.speed[i]), 0.0)
            target = self.replay.desired_speed(i, self.time)
            acc = idm_acceleration(
                speed, target, self._gap[i], self._lead_speed[i], self.acc_max[i], BRAKE_LIMIT
            )
            acc = -speed / dt if self.crashed[i] else acc
            self.acceleration[i] = acc
            self.x[i] = self.x[i] + speed * dt
            self.speed[i] = max(speed + acc * dt, 0.0)

    def _update_presence(self, t0: float, t1: float) -> None:
        """Who is in a lane at t1 [s] after a step from t0; a vehicle waits at its entry state
        (``x`` at ``enter``) until the step after it entered."""
        waiting = t0 < self.enter - 1e-9
        if waiting.any():
            self.x[waiting] = self._x0[waiting]
            self.speed[waiting] = [self.profiles[i].speed(self.enter[i]) for i in np.flatnonzero(waiting)]
        self.present[:] = (self.enter - 1e-9 <= t1) & (t1 < self.exit - 1e-9)
        self.active = np.flatnonzero(self.present)

    def mark_same_lane_collisions(self) -> None:
        """Vehicles whose bodies overlap in a lane are crashed (they stop)."""
        kernels.mark_collisions(self._vehicles, self.crashed)
