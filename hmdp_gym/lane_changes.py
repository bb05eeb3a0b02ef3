"""The surrounding vehicles' lane changes: their lateral paths, and MOBIL drivers' decisions.

A lane change moves a vehicle's centre from where it is to the target lane's centre along the
quintic path of :mod:`hmdp_gym.lateral` (the ego's own), over ``duration`` scaled by the distance
left, as the ego's Return is. MOBIL drivers (:mod:`hmdp_gym.mobil`) consider a change every
:data:`~hmdp_gym.mobil.DECISION_PERIOD` while they keep a lane and move, into the lane to their
left, then the one to their right (the later accepted wins, as in highway-env's
``change_lane_policy``, whose side lanes come in the order of its lane numbers, 0 the leftmost),
and abort one when another vehicle heads for the same lane within their desired gap ahead.
Compiled (numba, cached).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from hmdp_gym.constants import COMPLETE_TOLERANCE
from hmdp_gym.idm import BRAKE_LIMIT, desired_gap, idm_acceleration
from hmdp_gym.lateral import lateral_position, lateral_speed, manoeuvre_duration, manoeuvre_time
from hmdp_gym.mobil import DECISION_PERIOD, MIN_SPEED_TO_CHANGE, mobil_accepts
from hmdp_gym.traffic_kernels import EGO, NO_LANE, NOBODY, follower_in_lane, leader_in_lane


class Manoeuvres(NamedTuple):
    """Each vehicle's lane change in progress, arrays ``(n,)``."""

    target_lane: np.ndarray
    """The lane it heads for, NO_LANE if none (int)."""
    start_y: np.ndarray
    """Where its path begins [m]."""
    target_y: np.ndarray
    """Where it ends: the target lane's centre [m]."""
    start_time: np.ndarray
    """When it begins [s]."""
    duration: np.ndarray
    """How long it lasts [s]."""


class Drivers(NamedTuple):
    """What MOBIL needs of every vehicle to predict its IDM acceleration, arrays ``(n,)``."""

    target_speed: np.ndarray
    """Its IDM desired speed (its speed for a vehicle that is no IDM driver) [m/s]."""
    max_acceleration: np.ndarray
    """Its IDM a_max [m/s²]."""


class MobilDrivers(NamedTuple):
    """The MOBIL drivers, a subset of k."""

    index: np.ndarray
    """Their indices ``(k,)`` (int)."""
    politeness: np.ndarray
    """[-] ``(k,)``"""
    gain: np.ndarray
    """Least acceleration gain [m/s²] ``(k,)``."""
    max_braking: np.ndarray
    """Hardest braking imposed on the new follower [m/s²] ``(k,)``."""
    duration: np.ndarray
    """Their lane changes' duration [s] ``(k,)``."""


@njit(cache=True)
def begin(i, target_lane, t, full_duration, manoeuvres, y, lane_width) -> None:
    """Vehicle i begins a lane change to ``target_lane`` at time t [s], lasting ``full_duration``
    [s] for a whole lane (scaled by the distance left)."""
    target_y = target_lane * lane_width
    manoeuvres.target_lane[i] = target_lane
    manoeuvres.start_y[i] = y[i]
    manoeuvres.target_y[i] = target_y
    manoeuvres.start_time[i] = t
    manoeuvres.duration[i] = manoeuvre_duration(y[i], target_y, lane_width, full_duration)


@njit(cache=True)
def advance_lateral(manoeuvres, t1, y) -> None:
    """Every lane change in progress at time t1 [s]: the lateral positions into ``y`` [m]; a
    completed one ends on its lane's centre."""
    for i in range(y.shape[0]):
        if manoeuvres.target_lane[i] == NO_LANE:
            continue
        elapsed = manoeuvre_time(t1, manoeuvres.start_time[i])
        duration = manoeuvres.duration[i]
        if elapsed >= duration - COMPLETE_TOLERANCE:
            y[i] = manoeuvres.target_y[i]
            manoeuvres.target_lane[i] = NO_LANE
        else:
            y[i] = lateral_position(manoeuvres.start_y[i], manoeuvres.target_y[i], elapsed, duration)


@njit(cache=True)
def path_rates(manoeuvres, t, rate) -> None:
    """The lateral speed at time t [s] of every lane change in progress, as its quintic path gives
    it, into ``rate`` [m/s] (the other vehicles' entries are left as they are)."""
    for i in range(rate.shape[0]):
        if manoeuvres.target_lane[i] != NO_LANE:
            elapsed = manoeuvre_time(t, manoeuvres.start_time[i])
            rate[i] = lateral_speed(
                manoeuvres.start_y[i], manoeuvres.target_y[i], elapsed, manoeuvres.duration[i]
            )


@njit(cache=True)
def _predicted(j, leader, bodies, ego, drivers, gap_to_leader):
    """IDM acceleration of vehicle j (or the ego) behind ``leader`` at ``gap_to_leader`` [m/s²];
    0 without a vehicle j (MOBIL's convention)."""
    if j == NOBODY:
        return 0.0
    speed = ego.speed if j == EGO else bodies.speed[j]
    target = ego.speed if j == EGO else drivers.target_speed[j]
    a_max = 3.0 if j == EGO else drivers.max_acceleration[j]
    if leader == NOBODY:
        return idm_acceleration(speed, target, np.inf, 0.0, a_max, BRAKE_LIMIT)
    lead_speed = ego.speed if leader == EGO else bodies.speed[leader]
    return idm_acceleration(speed, target, gap_to_leader, lead_speed, a_max, BRAKE_LIMIT)


@njit(cache=True)
def _gap(behind, ahead, bodies, ego) -> float:
    """Bumper gap from vehicle ``behind`` to vehicle ``ahead`` (either may be the ego) [m]."""
    if behind == NOBODY or ahead == NOBODY:
        return np.inf
    x_b = ego.x if behind == EGO else bodies.x[behind]
    x_a = ego.x if ahead == EGO else bodies.x[ahead]
    h_b = ego.half_length if behind == EGO else bodies.half_length[behind]
    h_a = ego.half_length if ahead == EGO else bodies.half_length[ahead]
    return x_a - x_b - (h_a + h_b)


@njit(cache=True)
def mobil_choice(k, mobil, drivers, bodies, slots, ego, road) -> int:
    """The lane MOBIL driver ``mobil.index[k]`` changes into now, or NO_LANE."""
    i = mobil.index[k]
    own = slots.lane[2 * i]
    own_ahead, own_gap, _ = leader_in_lane(i, own, bodies, slots, ego, road)
    old_behind, _ = follower_in_lane(i, own, bodies, slots, ego, road)
    own_now = _predicted(i, own_ahead, bodies, ego, drivers, own_gap)
    old_now = _predicted(old_behind, i, bodies, ego, drivers, _gap(old_behind, i, bodies, ego))
    old_after = _predicted(
        old_behind, own_ahead, bodies, ego, drivers, _gap(old_behind, own_ahead, bodies, ego)
    )
    chosen = NO_LANE
    for candidate in (own + 1, own - 1):  # left, then right: a driver that gains on both goes right
        if candidate < 0 or candidate >= road.lanes:
            continue
        new_ahead, new_gap, _ = leader_in_lane(i, candidate, bodies, slots, ego, road)
        new_behind, behind_gap = follower_in_lane(i, candidate, bodies, slots, ego, road)
        own_after = _predicted(i, new_ahead, bodies, ego, drivers, new_gap)
        new_now = _predicted(
            new_behind, new_ahead, bodies, ego, drivers, _gap(new_behind, new_ahead, bodies, ego)
        )
        new_after = _predicted(new_behind, i, bodies, ego, drivers, behind_gap)
        accepted = mobil_accepts(
            own_now, own_after, new_now, new_after, old_now, old_after,
            mobil.politeness[k], mobil.gain[k], mobil.max_braking[k],
        )  # fmt: skip
        if accepted:
            chosen = candidate
    return chosen


@njit(cache=True)
def mobil_step(mobil, timer, dt, t, drivers, bodies, slots, ego, road, manoeuvres, crashed) -> None:
    """One step of ``dt`` [s] at time t [s] of every MOBIL driver: its decision timer [s], a new lane
    change where MOBIL recommends one, an abort where another vehicle heads for its target lane
    within its desired gap ahead."""
    for k in range(mobil.index.shape[0]):
        i = mobil.index[k]
        timer[k] += dt
        if not bodies.present[i] or crashed[i]:
            continue
        if manoeuvres.target_lane[i] != NO_LANE:
            _maybe_abort(k, mobil, t, drivers, bodies, slots, ego, road, manoeuvres)
            continue
        if timer[k] <= DECISION_PERIOD or bodies.speed[i] < MIN_SPEED_TO_CHANGE:
            continue
        timer[k] = 0.0
        lane = mobil_choice(k, mobil, drivers, bodies, slots, ego, road)
        if lane != NO_LANE:
            begin(i, lane, t, mobil.duration[k], manoeuvres, bodies.y, road.lane_width)


@njit(cache=True)
def _maybe_abort(k, mobil, t, drivers, bodies, slots, ego, road, manoeuvres) -> None:
    """Abort driver ``mobil.index[k]``'s change when another vehicle (the ego included) that is
    not yet in the same target lane heads for it within the driver's desired gap ahead."""
    i = mobil.index[k]
    target = manoeuvres.target_lane[i]
    origin = int(np.rint(manoeuvres.start_y[i] / road.lane_width))
    for j in range(-1, bodies.x.shape[0]):
        if j == i:
            continue
        if j == EGO:
            heading, x_j, y_j, speed_j = ego.target_lane, ego.x, ego.y, ego.speed
        else:
            if not bodies.present[j]:
                continue
            heading, x_j, y_j, speed_j = manoeuvres.target_lane[j], bodies.x[j], bodies.y[j], bodies.speed[j]
        if heading != target or int(np.rint(y_j / road.lane_width)) == target:
            continue
        d = (
            x_j
            - bodies.x[i]
            - (bodies.half_length[i] + (ego.half_length if j == EGO else bodies.half_length[j]))
        )
        if 0.0 < d < desired_gap(bodies.speed[i], speed_j, drivers.max_acceleration[i]):
            begin(i, origin, t, mobil.duration[k], manoeuvres, bodies.y, road.lane_width)
            return
