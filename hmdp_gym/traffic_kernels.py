"""Compiled kernels of the traffic's step (numba, cached on disk): lanes occupied, leaders, the IDM,
MOBIL's neighbours and the collisions between surrounding vehicles.

A vehicle occupies every lane its body overlaps (one, or two while it changes lanes), for leaders,
followers and collisions alike. Each vehicle has two *slots*, one per lane it may occupy (the
second unused, lane -1, while it is in one lane); ``order`` keeps the slots sorted by (lane, x,
vehicle index) and every call re-sorts it by insertion, one pass while nothing has changed. The
ego is a leader in the lanes its body overlaps, after every vehicle at its x.

The kernels use only IEEE additions, multiplications, divisions and comparisons, with numpy's
``maximum`` / ``minimum`` rules for ties (:func:`hmdp_gym.numpy_rules.np_max`), and the one IDM
(:func:`hmdp_gym.idm.idm_acceleration`), so a step is the same on every machine.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from hmdp_gym.idm import idm_acceleration
from hmdp_gym.numpy_rules import np_max

NO_LANE = -1
"""The lane of an unused slot."""
EGO = -1
"""The ego, as a vehicle index among the traffic's."""
NOBODY = -2
"""No vehicle, as a vehicle index."""


class Bodies(NamedTuple):
    """Every surrounding vehicle, arrays ``(n,)`` updated in place."""

    x: np.ndarray
    """Centre position along the road [m]."""
    y: np.ndarray
    """Centre's lateral position [m] (lane k's centre at k lane widths)."""
    speed: np.ndarray
    """[m/s]"""
    half_length: np.ndarray
    """[m]"""
    half_width: np.ndarray
    """[m]"""
    present: np.ndarray
    """On the road now (bool)."""


class Slots(NamedTuple):
    """The lanes each vehicle occupies, two slots per vehicle: slot 2i and 2i + 1 are vehicle i's."""

    lane: np.ndarray
    """The lane of each slot, NO_LANE if unused ``(2n,)`` (int)."""
    order: np.ndarray
    """The slots sorted by (lane, x, vehicle), unused ones first ``(2n,)`` (int)."""
    start: np.ndarray
    """Where lane k's slots begin in ``order`` ``(lanes + 1,)``: lane k is start[k]..start[k+1] (int)."""


class Ego(NamedTuple):
    """The ego as the traffic sees it."""

    present: bool
    """It is on the road (before the first step it is not: nobody reacts to it)."""
    x: float
    """Centre position [m]."""
    y: float
    """Centre's lateral position [m]."""
    speed: float
    """[m/s]"""
    half_length: float
    """[m]"""
    half_width: float
    """[m]"""
    target_lane: int
    """The lane its lane change heads for while one is in progress, else NO_LANE."""


class Road(NamedTuple):
    """The road's lanes."""

    lanes: int
    """How many, numbered 0 (the rightmost) to lanes - 1."""
    lane_width: float
    """[m]"""


@njit(cache=True)
def lanes_overlapped(y, half_width, road):
    """The lowest and highest lane a body at lateral position ``y`` with ``half_width`` overlaps
    [m]; a body outside the road overlaps its nearest lane."""
    half_lane = 0.5 * road.lane_width
    low, high = -1, -1
    for k in range(road.lanes):
        centre = k * road.lane_width
        if y - half_width < centre + half_lane and y + half_width > centre - half_lane:
            low = k if low < 0 else low
            high = k
    if low < 0:
        low = high = 0 if y < 0.0 else road.lanes - 1
    return low, high


@njit(cache=True)
def _before(a, b, slot_lane, x) -> bool:
    """Whether slot a comes before slot b in (lane, x, vehicle) order."""
    if slot_lane[a] != slot_lane[b]:
        return slot_lane[a] < slot_lane[b]
    if x[a // 2] != x[b // 2]:
        return x[a // 2] < x[b // 2]
    return a < b


@njit(cache=True)
def occupy(bodies, road, slots) -> None:
    """Fill the slots' lanes from the bodies, re-sort ``order`` and find each lane's range."""
    lane, order, start = slots
    for i in range(bodies.x.shape[0]):
        if bodies.present[i]:
            low, high = lanes_overlapped(bodies.y[i], bodies.half_width[i], road)
            lane[2 * i], lane[2 * i + 1] = low, (high if high != low else NO_LANE)
        else:
            lane[2 * i], lane[2 * i + 1] = NO_LANE, NO_LANE
    for k in range(1, order.shape[0]):  # insertion sort: one pass while nothing changed
        item, j = order[k], k - 1
        while j >= 0 and _before(item, order[j], lane, bodies.x):
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = item
    k = 0
    for lane_index in range(road.lanes + 1):
        while k < order.shape[0] and lane[order[k]] < lane_index:
            k += 1
        start[lane_index] = k


@njit(cache=True)
def ego_in_lane(ego, road, lane_index) -> bool:
    if not ego.present:
        return False
    low, high = lanes_overlapped(ego.y, ego.half_width, road)
    return low <= lane_index <= high


@njit(cache=True)
def leader_in_lane(i, lane_index, bodies, slots, ego, road):
    """The nearest vehicle ahead of vehicle i (or of the ego, i = EGO) among those occupying
    ``lane_index``: (its index, EGO or NOBODY; bumper gap [m]; its speed [m/s])."""
    lane, order, start = slots
    x_i = ego.x if i == EGO else bodies.x[i]
    half_i = ego.half_length if i == EGO else bodies.half_length[i]
    best, best_x, best_half, best_speed = NOBODY, math.inf, 0.0, 0.0
    for k in range(start[lane_index], start[lane_index + 1]):
        j = order[k] // 2
        if j == i:
            continue
        ahead = bodies.x[j] > x_i or (bodies.x[j] == x_i and i != EGO and j > i)
        if ahead:
            best, best_x, best_half, best_speed = j, bodies.x[j], bodies.half_length[j], bodies.speed[j]
            break  # the slots are sorted by x: the first ahead is the nearest
    if i != EGO and ego_in_lane(ego, road, lane_index) and ego.x >= x_i and ego.x < best_x:
        best, best_x, best_half, best_speed = EGO, ego.x, ego.half_length, ego.speed
    if best == NOBODY:
        return NOBODY, math.inf, 0.0
    return best, best_x - x_i - (best_half + half_i), best_speed


@njit(cache=True)
def follower_in_lane(i, lane_index, bodies, slots, ego, road):
    """The nearest vehicle behind vehicle i (or the ego, i = EGO) among those occupying
    ``lane_index``: (its index, EGO or NOBODY; bumper gap [m])."""
    lane, order, start = slots
    x_i = ego.x if i == EGO else bodies.x[i]
    half_i = ego.half_length if i == EGO else bodies.half_length[i]
    best, best_x, best_half = NOBODY, -math.inf, 0.0
    for k in range(start[lane_index + 1] - 1, start[lane_index] - 1, -1):
        j = order[k] // 2
        if j == i:
            continue
        behind = bodies.x[j] < x_i or (bodies.x[j] == x_i and (i == EGO or j < i))
        if behind:
            best, best_x, best_half = j, bodies.x[j], bodies.half_length[j]
            break
    if i != EGO and ego_in_lane(ego, road, lane_index) and ego.x < x_i and ego.x > best_x:
        best, best_x, best_half = EGO, ego.x, ego.half_length
    if best == NOBODY:
        return NOBODY, math.inf
    return best, x_i - best_x - (best_half + half_i)


class IDMDrivers(NamedTuple):
    """The IDM drivers (``"idm"``, ``"mobil"``, recorded vehicles off their recording)."""

    index: np.ndarray
    """Their indices ``(k,)`` (int)."""
    target_speed: np.ndarray
    """Their desired speeds [m/s] ``(k,)``."""
    max_acceleration: np.ndarray
    """Their a_max [m/s²] ``(k,)``."""
    target_lane: np.ndarray
    """Every vehicle's lane change's target lane, NO_LANE if none ``(n,)`` (int)."""
    crashed: np.ndarray
    """Every vehicle's crash flag ``(n,)`` (bool)."""


@njit(cache=True)
def driver_acceleration(
    i, target_speed, max_acceleration, brake_limit, target_lane, bodies, slots, ego, road
):
    """The IDM acceleration of vehicle i [m/s²]: the least over the lanes it occupies and the lane
    its lane change heads for, each behind that lane's leader (highway-env's ``IDMVehicle.act``)."""
    acc = math.inf
    leader = NOBODY
    for s in range(2):
        lane_index = slots.lane[2 * i + s]
        if lane_index == NO_LANE:
            continue
        j, gap, lead_speed = leader_in_lane(i, lane_index, bodies, slots, ego, road)
        a = idm_acceleration(bodies.speed[i], target_speed, gap, lead_speed, max_acceleration, brake_limit)
        if a < acc:
            acc, leader = a, j
    target = target_lane[i]
    if target != NO_LANE and target != slots.lane[2 * i] and target != slots.lane[2 * i + 1]:
        j, gap, lead_speed = leader_in_lane(i, target, bodies, slots, ego, road)
        a = idm_acceleration(bodies.speed[i], target_speed, gap, lead_speed, max_acceleration, brake_limit)
        if a < acc:
            acc, leader = a, j
    if acc == math.inf:  # off the road (before it enters or after it left): a free road
        acc = idm_acceleration(bodies.speed[i], target_speed, math.inf, 0.0, max_acceleration, brake_limit)
    return acc, leader


@njit(cache=True)
def idm_step(drivers, bodies, slots, ego, road, brake_limit, dt, apply, acceleration, leader):
    """The IDM drivers' accelerations into ``acceleration`` and their leaders into ``leader``
    ``(n,)``, all from the state now; with ``apply``, then one Euler step of ``dt`` [s] each
    (position first, then speed; a crashed vehicle stops within the step)."""
    for k in range(drivers.index.shape[0]):
        i = drivers.index[k]
        acc, lead = driver_acceleration(
            i, drivers.target_speed[k], drivers.max_acceleration[k], brake_limit, drivers.target_lane,
            bodies, slots, ego, road,
        )  # fmt: skip
        if apply and drivers.crashed[i]:
            acc = -bodies.speed[i] / dt
        acceleration[i], leader[i] = acc, lead
    if apply:
        for k in range(drivers.index.shape[0]):
            i = drivers.index[k]
            bodies.x[i] = bodies.x[i] + bodies.speed[i] * dt
            bodies.speed[i] = np_max(bodies.speed[i] + acceleration[i] * dt, 0.0)


@njit(cache=True)
def mark_collisions(bodies, slots, crashed) -> None:
    """Every two vehicles whose bodies overlap (along the road and across it) in a lane they both
    occupy are crashed; ``crashed`` ``(n,)``."""
    lane, order, start = slots
    for lane_index in range(start.shape[0] - 1):
        for k in range(start[lane_index] + 1, start[lane_index + 1]):
            i, j = order[k - 1] // 2, order[k] // 2
            along = bodies.x[j] - bodies.x[i] < bodies.half_length[i] + bodies.half_length[j]
            across = abs(bodies.y[j] - bodies.y[i]) < bodies.half_width[i] + bodies.half_width[j]
            if along and across:
                crashed[i] = True
                crashed[j] = True


@njit(cache=True)
def sensed_rates(now, before, dt, out) -> None:
    """The rates sensed looking back over the step, ``(now - before) / dt`` ``(n,)``."""
    for i in range(now.shape[0]):
        out[i] = (now[i] - before[i]) / dt
