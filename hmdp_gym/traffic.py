"""Surrounding traffic: vehicles that keep their lanes, simulated together with numpy.

Three behaviours (README, The environment): ``"idm"`` vehicles follow the Intelligent Driver Model
towards a desired speed (which may follow a profile) and react to their leader, the ego included
once its body overlaps their lane; ``"profile"`` vehicles follow their speed profile exactly and
react to nothing; ``"replay"`` vehicles follow their recording (:mod:`hmdp_gym.replay`). Vehicles
never change lane, so the leader search is a sort per lane, not highway-env's all-pairs neighbour
search. A vehicle exists from its ``enter`` to its ``exit`` time; gaps are bumper to bumper with
each vehicle's own length.
"""

from __future__ import annotations

import bisect
import itertools
import math

import numpy as np

from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.replay import Replay
from hmdp_gym.scenarios.schema import Scenario

# Intelligent Driver Model parameters (highway-env's IDMVehicle, braking bounded; a_max per vehicle).
IDM_COMFORT_DECEL = 5.0  # comfortable deceleration b [m/s²]
IDM_BRAKE_MAX = 9.0  # physical braking limit [m/s²]
IDM_DISTANCE_WANTED = 5.0  # jam distance s0, bumper to bumper [m]
IDM_TIME_WANTED = 1.5  # desired time headway T [s]
IDM_DELTA = 4.0  # acceleration exponent []


def idm_denominator(acc_max: np.ndarray | float) -> np.ndarray | float:
    """2·sqrt(a_max·b) of the IDM's desired gap [m/s²], elementwise."""
    return 2.0 * np.sqrt(acc_max * IDM_COMFORT_DECEL)


def idm_acceleration(speed, target, gap, lead_speed, acc_max, denominator, brake_max: float = IDM_BRAKE_MAX):
    """IDM acceleration [m/s²], elementwise, bounded to [-brake_max, acc_max].

    :param speed: [m/s], >= 0
    :param target: desired speed [m/s], > 0
    :param gap: bumper-to-bumper gap to the leader [m] (inf: no leader, the interaction term is 0)
    :param lead_speed: the leader's speed [m/s]
    :param denominator: :func:`idm_denominator` of ``acc_max``
    """
    acc = acc_max * (1.0 - (speed / target) ** IDM_DELTA)
    desired = IDM_DISTANCE_WANTED + speed * IDM_TIME_WANTED + speed * (speed - lead_speed) / denominator
    ratio = desired / np.maximum(gap, 1e-2)
    acc = acc - acc_max * ratio**2
    return np.minimum(np.maximum(acc, -brake_max), acc_max)


EGO_HALF_LENGTH = 0.5 * VEHICLE_LENGTH  # the ego's half length [m]
EgoOccupancy = tuple[float, float, "tuple[bool, bool] | np.ndarray"]
"""``(x [m], speed [m/s], lanes_occupied)`` of the ego; lanes_occupied indexable by lane (0, 1)."""


class Traffic:
    """State of the surrounding vehicles, arrays of shape ``(n,)``.

    ``x`` [m], ``speed`` [m/s], ``sensed_acceleration`` [m/s²] and ``present`` (in its lane now)
    are updated in place by :meth:`step`; ``lane`` (0 right, 1 left), ``length`` and ``width``
    [m] never change. ``active`` indexes the present vehicles.

    :param scenario: the validated scenario
    :param replay: how recorded vehicles are replayed, ``"reactive"`` or ``"log"``
    """

    def __init__(self, scenario: Scenario, replay: str = "reactive") -> None:
        specs = scenario.vehicles
        self.n = len(specs)
        self.names = [v.name for v in specs]
        self.lane = np.array([v.lane for v in specs], dtype=np.int64)
        self.x = np.array([v.x for v in specs], dtype=float)
        self.speed = np.array([v.initial_speed for v in specs], dtype=float)
        self.length = np.array([v.length for v in specs], dtype=float)  # [m]
        self.width = np.array([v.width for v in specs], dtype=float)  # [m]
        self._half = (0.5 * self.length).tolist()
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
        self._profile_index = np.flatnonzero(self.is_profile)
        self._constant_target = all(p.is_constant for p in self.profiles)
        self._target = np.array([p.speed(0.0) for p in self.profiles], dtype=float)
        # Static index sets: vehicles never change lane or behaviour.
        self._lane_members = [np.flatnonzero(self.lane == lane).tolist() for lane in (0, 1)]
        self._idm_index = np.flatnonzero([v.behavior == "idm" for v in specs])
        self._idm_list = self._idm_index.tolist()
        idm_acc_max = self.acc_max[self._idm_index]
        self._idm_acc_max = idm_acc_max
        self._idm_denominator = idm_denominator(idm_acc_max)
        self._idm_target = self._target[self._idm_index]
        self._idm_target_floor = np.maximum(self._idm_target, 1e-3)
        # A slice (a view, no gather) when the IDM vehicles are contiguous, as in random scenarios.
        contiguous = len(self._idm_list) > 0 and self._idm_list == list(
            range(self._idm_list[0], self._idm_list[-1] + 1)
        )
        self._idm_select = slice(self._idm_list[0], self._idm_list[-1] + 1) if contiguous else self._idm_index
        # IDM vehicles whose desired speed varies: (position in the IDM subset, profile).
        self._idm_dynamic = [
            (k, self.profiles[i]) for k, i in enumerate(self._idm_list) if not self.profiles[i].is_constant
        ]
        # Profile vehicles: constant ones move at their speed; the others integrate the profile.
        self._profile_constant = [int(i) for i in self._profile_index if self.profiles[i].is_constant]
        self._profile_dynamic = [int(i) for i in self._profile_index if not self.profiles[i].is_constant]
        self._constant_x0 = self._x0[self._profile_constant]
        self._constant_speed = self.speed[self._profile_constant]
        self._constant_enter = self.enter[self._profile_constant]
        # The sensed acceleration at t = 0 is each vehicle's acceleration at that instant.
        self.sensed_acceleration = self._initial_acceleration()
        self.acceleration = self.sensed_acceleration.copy()

    def _initial_acceleration(self) -> np.ndarray:
        acc = np.zeros(self.n)
        for i in (*self._profile_index, *self.replay.index):
            acc[i] = self.profiles[i].acceleration(0.0)
        if len(self._idm_list):
            acc[self._idm_index] = self._idm_subset_acceleration(None)
        return acc

    def target_speeds(self, t: float) -> np.ndarray:
        """Desired speed of every vehicle at time t [m/s], shape ``(n,)``."""
        if self._constant_target:
            return self._target
        return np.array([p.speed(t) for p in self.profiles])

    def _idm_targets(self, t: float) -> np.ndarray:
        """Desired speed of the IDM vehicles at time t [m/s], shape ``(n_idm,)``."""
        if not self._idm_dynamic:
            return self._idm_target
        target = self._idm_target.copy()
        for k, profile in self._idm_dynamic:
            target[k] = profile.speed(t)
        return target

    def _members(self, lane: int) -> list[int]:
        """The vehicles present in ``lane`` now."""
        members = self._lane_members[lane]
        return [i for i in members if self.present[i]] if self._varying else members

    def _leader_lists(self, ego: EgoOccupancy | None) -> tuple[list[float], list[float]]:
        """Bumper gap to the leader and its speed for every vehicle, as lists (inf gap if none)."""
        xs = self.x.tolist()
        vs = self.speed.tolist()
        half = self._half
        gap = [math.inf] * self.n
        lead_speed = [0.0] * self.n
        for lane in (0, 1):
            # Sorted by x, ties by index: the order of a stable argsort over the lane's members.
            order = sorted(self._members(lane), key=xs.__getitem__)
            if ego is not None and ego[2][lane]:
                # The ego goes after every vehicle at its x (it was appended before the stable sort).
                order.insert(bisect.bisect_right([xs[j] for j in order], ego[0]), -1)
            for follower, leader in itertools.pairwise(order):
                if follower < 0:
                    continue
                if leader < 0:
                    gap[follower] = ego[0] - xs[follower] - (EGO_HALF_LENGTH + half[follower])
                    lead_speed[follower] = ego[1]
                else:
                    gap[follower] = xs[leader] - xs[follower] - (half[leader] + half[follower])
                    lead_speed[follower] = vs[leader]
        return gap, lead_speed

    def _leader_gaps(self, ego: EgoOccupancy | None) -> tuple[np.ndarray, np.ndarray]:
        """Bumper-to-bumper gap [m] and speed [m/s] of each vehicle's leader (inf gap if none).

        :param ego: ``(x, speed, lanes_occupied)`` of the ego, lanes_occupied a bool pair
        """
        gap, lead_speed = self._leader_lists(ego)
        return np.array(gap, dtype=float), np.array(lead_speed, dtype=float)

    def _idm_subset_acceleration(self, ego: EgoOccupancy | None, leaders=None) -> np.ndarray:
        """IDM acceleration of the IDM vehicles [m/s²], shape ``(n_idm,)`` (crashes not applied).

        :param leaders: :meth:`_leader_lists` of this instant, if already at hand
        """
        target = (
            np.maximum(self._idm_targets(self.time), 1e-3) if self._idm_dynamic else self._idm_target_floor
        )
        speed = np.maximum(self.speed[self._idm_select], 0.0)
        gap_list, lead_list = self._leader_lists(ego) if leaders is None else leaders
        gap = np.array([gap_list[i] for i in self._idm_list])
        lead_speed = np.array([lead_list[i] for i in self._idm_list])
        return idm_acceleration(speed, target, gap, lead_speed, self._idm_acc_max, self._idm_denominator)

    def _idm_acceleration(self, ego: EgoOccupancy | None) -> np.ndarray:
        """IDM acceleration [m/s²] of every vehicle, shape ``(n,)``; 0 for profile vehicles."""
        acc = np.zeros(self.n)
        if len(self._idm_list):
            acc[self._idm_index] = self._idm_subset_acceleration(ego)
        return acc

    def step(self, dt: float, ego: EgoOccupancy | None = None) -> None:
        """Advance all vehicles by ``dt`` [s]; ``ego`` as in :meth:`_leader_gaps`."""
        previous_speed = self.speed.copy()
        replay = self.replay
        if replay:
            replay.react(self.x.tolist(), self.lane.tolist(), self.present.tolist(), ego)
        leaders = self._leader_lists(ego) if len(self._idm_list) or replay.switched else None
        if len(self._idm_list):
            index = self._idm_select
            speed = self.speed[index]  # may be a view: read before self.speed is written below
            acc = self._idm_subset_acceleration(ego, leaders)
            if self.crashed.any():
                acc = np.where(self.crashed[index], -speed / dt, acc)
            self.acceleration[index] = acc
            # Euler, as highway-env's Vehicle.step: position first, then speed.
            self.x[index] = self.x[index] + speed * dt
            self.speed[index] = np.maximum(speed + acc * dt, 0.0)
        if replay.switched:
            self._switched_step(dt, leaders)
        t1 = self.time + dt
        if self._profile_constant:
            self.x[self._profile_constant] = (
                self._constant_x0 + (t1 - self._constant_enter) * self._constant_speed
            )
        for i in self._profile_dynamic:
            self.x[i] = self._x0[i] + self.profiles[i].distance(self.enter[i], t1)
            self.speed[i] = self.profiles[i].speed(t1)
        for i in replay.on_log:
            self.x[i], self.speed[i] = replay.position(i, t1)
        if self._varying:
            self._update_presence(self.time, t1)
        self.time = t1
        self.sensed_acceleration = (self.speed - previous_speed) / dt

    def _switched_step(self, dt: float, leaders: tuple[list[float], list[float]]) -> None:
        """Recorded vehicles that left their recording: one IDM (Euler) step towards their recorded speed."""
        index = self.replay.switched
        speed = np.maximum(self.speed[index], 0.0)
        target = np.maximum([self.replay.desired_speed(i, self.time) for i in index], 1e-3)
        acc_max = self.acc_max[index]
        gap = np.array([leaders[0][i] for i in index])
        lead_speed = np.array([leaders[1][i] for i in index])
        acc = idm_acceleration(speed, target, gap, lead_speed, acc_max, idm_denominator(acc_max))
        acc = np.where(self.crashed[index], -speed / dt, acc)
        self.acceleration[index] = acc
        self.x[index] = self.x[index] + speed * dt
        self.speed[index] = np.maximum(speed + acc * dt, 0.0)

    def _update_presence(self, t0: float, t1: float) -> None:
        """Who is in a lane at t1 [s] after a step from t0; a vehicle waits at its entry state
        (``x`` at ``enter``) until the step after it entered."""
        waiting = t0 < self.enter - 1e-9
        if waiting.any():
            self.x[waiting] = self._x0[waiting]
            self.speed[waiting] = [self.profiles[i].speed(self.enter[i]) for i in np.flatnonzero(waiting)]
        self.present = (self.enter - 1e-9 <= t1) & (t1 < self.exit - 1e-9)
        self.active = np.flatnonzero(self.present)

    def mark_same_lane_collisions(self) -> None:
        """Vehicles whose bodies overlap in a lane are crashed (they stop)."""
        xs = self.x.tolist()
        half = self._half
        for lane in (0, 1):
            members = self._members(lane)
            if len(members) < 2:
                continue
            order = sorted(members, key=xs.__getitem__)
            for behind, ahead in itertools.pairwise(order):
                if xs[ahead] - xs[behind] < half[ahead] + half[behind]:
                    self.crashed[behind] = True
                    self.crashed[ahead] = True
