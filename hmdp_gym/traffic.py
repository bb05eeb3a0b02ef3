"""Surrounding traffic: vehicles that keep their lanes, simulated together with numpy.

Two behaviours (README, The environment): ``"idm"`` vehicles follow the Intelligent Driver Model towards a
desired speed (which may follow a profile) and react to their leader, the ego included once its
body overlaps their lane; ``"profile"`` vehicles follow their speed profile exactly and react to
nothing. Vehicles never change lane, so the leader search is a sort per lane, not highway-env's
all-pairs neighbour search.
"""

from __future__ import annotations

import bisect
import itertools
import math

import numpy as np

from hmdp_gym.constants import VEHICLE_LENGTH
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


EgoOccupancy = tuple[float, float, "tuple[bool, bool] | np.ndarray"]
"""``(x [m], speed [m/s], lanes_occupied)`` of the ego; lanes_occupied indexable by lane (0, 1)."""


class Traffic:
    """State of the surrounding vehicles, arrays of shape ``(n,)``.

    ``x`` [m], ``speed`` [m/s] and ``sensed_acceleration`` [m/s²] are updated in place by
    :meth:`step`; ``lane`` (0 right, 1 left) never changes.

    :param scenario: the validated scenario
    """

    def __init__(self, scenario: Scenario) -> None:
        specs = scenario.vehicles
        self.n = len(specs)
        self.names = [v.name for v in specs]
        self.lane = np.array([v.lane for v in specs], dtype=np.int64)
        self.x = np.array([v.x for v in specs], dtype=float)
        self.speed = np.array([v.initial_speed for v in specs], dtype=float)
        self.length = np.full(self.n, VEHICLE_LENGTH)  # [m]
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
        self._idm_index = np.flatnonzero(~self.is_profile)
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
        # The sensed acceleration at t = 0 is each vehicle's acceleration at that instant.
        self.sensed_acceleration = self._initial_acceleration()
        self.acceleration = self.sensed_acceleration.copy()

    def _initial_acceleration(self) -> np.ndarray:
        acc = np.zeros(self.n)
        for i in self._profile_index:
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

    def _leader_lists(self, ego: EgoOccupancy | None) -> tuple[list[float], list[float]]:
        """Gap to the leader and its speed for every vehicle, as lists (inf gap if none)."""
        xs = self.x.tolist()
        vs = self.speed.tolist()
        gap = [math.inf] * self.n
        lead_speed = [0.0] * self.n
        for lane in (0, 1):
            # Sorted by x, ties by index: the order of a stable argsort over the lane's members.
            order = sorted(self._lane_members[lane], key=xs.__getitem__)
            if ego is not None and ego[2][lane]:
                # The ego goes after every vehicle at its x (it was appended before the stable sort).
                order.insert(bisect.bisect_right([xs[j] for j in order], ego[0]), -1)
            for follower, leader in itertools.pairwise(order):
                if follower < 0:
                    continue
                if leader < 0:
                    gap[follower] = ego[0] - xs[follower] - VEHICLE_LENGTH
                    lead_speed[follower] = ego[1]
                else:
                    gap[follower] = xs[leader] - xs[follower] - VEHICLE_LENGTH
                    lead_speed[follower] = vs[leader]
        return gap, lead_speed

    def _leader_gaps(self, ego: EgoOccupancy | None) -> tuple[np.ndarray, np.ndarray]:
        """Bumper-to-bumper gap [m] and speed [m/s] of each vehicle's leader (inf gap if none).

        :param ego: ``(x, speed, lanes_occupied)`` of the ego, lanes_occupied a bool pair
        """
        gap, lead_speed = self._leader_lists(ego)
        return np.array(gap, dtype=float), np.array(lead_speed, dtype=float)

    def _idm_subset_acceleration(self, ego: EgoOccupancy | None) -> np.ndarray:
        """IDM acceleration of the IDM vehicles [m/s²], shape ``(n_idm,)`` (crashes not applied)."""
        target = (
            np.maximum(self._idm_targets(self.time), 1e-3) if self._idm_dynamic else self._idm_target_floor
        )
        speed = np.maximum(self.speed[self._idm_select], 0.0)
        gap_list, lead_list = self._leader_lists(ego)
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
        if len(self._idm_list):
            index = self._idm_select
            speed = self.speed[index]  # may be a view: read before self.speed is written below
            acc = self._idm_subset_acceleration(ego)
            if self.crashed.any():
                acc = np.where(self.crashed[index], -speed / dt, acc)
            self.acceleration[index] = acc
            # Euler, as highway-env's Vehicle.step: position first, then speed.
            self.x[index] = self.x[index] + speed * dt
            self.speed[index] = np.maximum(speed + acc * dt, 0.0)
        t1 = self.time + dt
        if self._profile_constant:
            self.x[self._profile_constant] = self._constant_x0 + t1 * self._constant_speed
        for i in self._profile_dynamic:
            self.x[i] = self._x0[i] + self.profiles[i].distance(0.0, t1)
            self.speed[i] = self.profiles[i].speed(t1)
        self.time = t1
        self.sensed_acceleration = (self.speed - previous_speed) / dt

    def mark_same_lane_collisions(self) -> None:
        """Vehicles whose bodies overlap in a lane are crashed (they stop)."""
        xs = self.x.tolist()
        for lane in (0, 1):
            members = self._lane_members[lane]
            if len(members) < 2:
                continue
            order = sorted(members, key=xs.__getitem__)
            for behind, ahead in itertools.pairwise(order):
                if xs[ahead] - xs[behind] < VEHICLE_LENGTH:
                    self.crashed[behind] = True
                    self.crashed[ahead] = True
