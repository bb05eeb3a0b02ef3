"""Compiled kernels of the traffic's step (numba, cached on disk): the leader search, the IDM and
the same-lane collision check of :class:`hmdp_gym.traffic.Traffic`.

The kernels use only IEEE additions, multiplications, divisions and comparisons, with numpy's
``maximum`` / ``minimum`` rules for ties (:func:`hmdp_gym.numpy_rules.np_max`), and the one IDM
(:func:`hmdp_gym.idm.idm_acceleration`), so a step is the same on every machine
(``tests/hmdp_gym/test_env_golden.py`` pins whole episodes).

Vehicles are kept in ``order``, a permutation of their indices sorted by (lane, x, index); every
call re-sorts it by insertion, which costs one pass while the order has not changed (vehicles keep
their lanes, so it changes only when one passes another).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from hmdp_gym.idm import idm_acceleration
from hmdp_gym.numpy_rules import np_max


class Vehicles(NamedTuple):
    """Every vehicle of the traffic, arrays ``(n,)`` updated in place."""

    order: np.ndarray
    """The vehicles' indices sorted by (lane, x, index), re-sorted by the kernels (int)."""
    lane: np.ndarray
    """0 right, 1 left (int)."""
    present: np.ndarray
    """In its lane now (bool)."""
    x: np.ndarray
    """Centre position [m]."""
    speed: np.ndarray
    """[m/s]"""
    half_length: np.ndarray
    """Half its length [m]."""


class Ego(NamedTuple):
    """The ego as the traffic sees it: a leader in the lanes its body overlaps."""

    x: float
    """Centre position [m]."""
    speed: float
    """[m/s]"""
    half_length: float
    """Half its length [m]."""
    in_right: bool
    """Its body overlaps lane 0."""
    in_left: bool
    """Its body overlaps lane 1."""


class IDMStep(NamedTuple):
    """How :func:`idm_step` steps."""

    brake_limit: float
    """The IDM's hardest braking [m/s²]."""
    dt: float
    """[s]"""
    crash_stop: bool
    """A crashed vehicle stops within the step."""
    apply: bool
    """The Euler step (position first, then speed) is applied to ``x`` and ``speed``; else only
    the accelerations are computed."""


class IDMVehicles(NamedTuple):
    """The IDM vehicles, a subset of k of the traffic's n."""

    index: np.ndarray
    """Their indices in the traffic ``(k,)`` (int)."""
    target_speed: np.ndarray
    """Their desired speeds [m/s] ``(k,)``."""
    max_acceleration: np.ndarray
    """Their a_max [m/s²] ``(k,)``."""
    crashed: np.ndarray
    """Every vehicle's crash flag ``(n,)`` (bool)."""
    step: IDMStep
    """How they are stepped."""
    acceleration: np.ndarray
    """Out: every vehicle's acceleration [m/s²] ``(n,)`` (only the IDM vehicles' are written)."""


class ConstantSpeed(NamedTuple):
    """The vehicles that drive at constant speed, a subset of m."""

    index: np.ndarray
    """Their indices in the traffic ``(m,)`` (int)."""
    x0: np.ndarray
    """Their position when they enter [m] ``(m,)``."""
    enter: np.ndarray
    """When they enter [s] ``(m,)``."""
    speed: np.ndarray
    """[m/s] ``(m,)``."""


@njit(cache=True)
def _before(a, b, lane, x) -> bool:
    """Whether vehicle a comes before vehicle b in (lane, x, index) order."""
    if lane[a] != lane[b]:
        return lane[a] < lane[b]
    if x[a] != x[b]:
        return x[a] < x[b]
    return a < b


@njit(cache=True)
def sort_order(order, lane, x) -> None:
    """Insertion sort of ``order`` (vehicle indices) by (lane, x, index), in place."""
    for k in range(1, order.shape[0]):
        item = order[k]
        j = k - 1
        while j >= 0 and _before(item, order[j], lane, x):
            order[j + 1] = order[j]
            j -= 1
        order[j + 1] = item


@njit(cache=True)
def leaders(vehicles, ego, gap, lead_speed) -> None:
    """Bumper gap to each vehicle's leader in its lane [m] and the leader's speed [m/s] (inf, 0 if
    none), into ``gap`` and ``lead_speed`` ``(n,)``.

    :param vehicles: :class:`Vehicles` (``order`` is re-sorted); absent vehicles are skipped
    :param ego: :class:`Ego`: a leader in the lanes it overlaps, after every vehicle at its x
    """
    order, lane, present, x, speed, half = vehicles
    sort_order(order, lane, x)
    gap[:] = math.inf
    lead_speed[:] = 0.0
    ego_x, ego_speed, ego_half = ego.x, ego.speed, ego.half_length
    for this_lane in range(2):
        ego_inserted = not (ego.in_left if this_lane == 1 else ego.in_right)  # only lanes it overlaps hold it
        follower = -2  # none yet; -1 is the ego
        for k in range(order.shape[0]):
            i = order[k]
            if lane[i] != this_lane or not present[i]:
                continue
            if not ego_inserted and x[i] > ego_x:
                ego_inserted = True
                if follower >= 0:
                    gap[follower] = ego_x - x[follower] - (ego_half + half[follower])
                    lead_speed[follower] = ego_speed
                follower = -1
            if follower >= 0:
                gap[follower] = x[i] - x[follower] - (half[i] + half[follower])
                lead_speed[follower] = speed[i]
            follower = i
        if not ego_inserted and follower >= 0:
            gap[follower] = ego_x - x[follower] - (ego_half + half[follower])
            lead_speed[follower] = ego_speed


@njit(cache=True)
def idm_step(idm, gap, lead_speed, x, speed) -> None:
    """One IDM step of the IDM vehicles, or (without ``idm.step.apply``) only their accelerations.

    :param idm: :class:`IDMVehicles`
    :param gap, lead_speed: every vehicle's leader (:func:`leaders`)
    :param x, speed: every vehicle's position [m] and speed [m/s] ``(n,)``
    """
    index, target, acc_max, crashed, step, acceleration = idm
    brake_limit, dt, crash_stop, apply = step
    for k in range(index.shape[0]):
        i = index[k]
        acc = idm_acceleration(speed[i], target[k], gap[i], lead_speed[i], acc_max[k], brake_limit)
        if crash_stop and crashed[i]:
            acc = -speed[i] / dt
        acceleration[i] = acc
        if apply:
            x[i] = x[i] + speed[i] * dt
            speed[i] = np_max(speed[i] + acc * dt, 0.0)


@njit(cache=True)
def constant_profiles(constant, t1, x) -> None:
    """Positions [m] into ``x`` of the vehicles that drive at constant speed (:class:`ConstantSpeed`),
    at time t1 [s]."""
    index, x0, enter, constant_speed = constant
    for k in range(index.shape[0]):
        x[index[k]] = x0[k] + (t1 - enter[k]) * constant_speed[k]


@njit(cache=True)
def advance(vehicles, ego, gap, lead_speed, idm, constant, t1, previous_speed):
    """The step of :class:`~hmdp_gym.traffic.Traffic` that needs no Python: keep the speeds now,
    find the leaders (:func:`leaders`), step the IDM vehicles (:func:`idm_step`) and place the
    constant-speed ones at t1 (:func:`constant_profiles`).

    :param idm: :class:`IDMVehicles`; ``constant``: :class:`ConstantSpeed`; the others as
        :func:`leaders`'; ``previous_speed``: out, the speeds before the step [m/s] ``(n,)``
    """
    x, speed = vehicles.x, vehicles.speed
    previous_speed[:] = speed
    leaders(vehicles, ego, gap, lead_speed)
    idm_step(idm, gap, lead_speed, x, speed)
    constant_profiles(constant, t1, x)


@njit(cache=True)
def sensed_acceleration(speed, previous_speed, dt, out) -> None:
    """The accelerations sensed looking back over the step, ``(v - v_previous) / dt`` [m/s²]."""
    for i in range(speed.shape[0]):
        out[i] = (speed[i] - previous_speed[i]) / dt


@njit(cache=True)
def mark_collisions(vehicles, crashed) -> None:
    """Every present vehicle whose body overlaps the next one's in its lane is crashed (both).

    :param vehicles: :class:`Vehicles`; ``crashed``: every vehicle's crash flag ``(n,)``
    """
    order, lane, present, x, _, half = vehicles
    sort_order(order, lane, x)
    behind = -1
    for k in range(order.shape[0]):
        i = order[k]
        if not present[i]:
            continue
        if behind >= 0 and lane[behind] == lane[i] and x[i] - x[behind] < half[i] + half[behind]:
            crashed[behind] = True
            crashed[i] = True
        behind = i
