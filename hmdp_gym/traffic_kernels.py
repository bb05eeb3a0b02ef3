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

from numba import njit

from hmdp_gym.idm import idm_acceleration
from hmdp_gym.numpy_rules import np_max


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
    """Bumper gap to each vehicle's leader in its lane [m] and the leader's speed [m/s] (inf, 0 if none).

    :param vehicles: ``(order, lane, present, x, speed, half length)`` of every vehicle [-, -, -,
        m, m/s, m]; ``order`` is re-sorted
    :param ego: ``[x, speed, half length, in lane 0, in lane 1]`` [m, m/s, m, -, -]: a leader in
        the lanes it overlaps, after every vehicle at its x. Absent vehicles are skipped.
    """
    order, lane, present, x, speed, half = vehicles
    sort_order(order, lane, x)
    gap[:] = math.inf
    lead_speed[:] = 0.0
    ego_x, ego_speed, ego_half = ego[0], ego[1], ego[2]
    for this_lane in range(2):
        ego_inserted = ego[3 + this_lane] == 0.0  # only lanes the ego overlaps hold it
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
    """One IDM step of the IDM vehicles, or (``params[3] == 0``) only their accelerations.

    :param idm: ``(index, target, acc_max, crashed, params, acceleration)``: the vehicles, their
        desired speeds [m/s] and a_max [m/s²]; every vehicle's crash flag; ``[braking limit, dt,
        crash stop, apply]`` [m/s², s, -, -] (with ``crash stop`` a crashed vehicle stops within
        the step; with ``apply`` the Euler step, position first, then speed, is applied to ``x``
        and ``speed``); out, every vehicle's acceleration [m/s²]
    :param gap, lead_speed: every vehicle's leader (:func:`leaders`)
    """
    index, target, acc_max, crashed, params, acceleration = idm
    brake_limit, dt = params[0], params[1]
    crash_stop, apply = params[2] != 0.0, params[3] != 0.0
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
def constant_profiles(index, x0, enter, constant_speed, t1, x) -> None:
    """Positions of the vehicles ``index`` that drive at constant speed, at time t1 [s]."""
    for k in range(index.shape[0]):
        x[index[k]] = x0[k] + (t1 - enter[k]) * constant_speed[k]


@njit(cache=True)
def advance(vehicles, ego, gap, lead_speed, idm, constant, t1, previous_speed):
    """The step of :class:`~hmdp_gym.traffic.Traffic` that needs no Python: keep the speeds now,
    find the leaders (:func:`leaders`), step the IDM vehicles (:func:`idm_step`) and place the
    constant-speed ones at t1 (:func:`constant_profiles`).

    :param idm: :func:`idm_step`'s first argument; ``constant``: :func:`constant_profiles`'s
        arguments before ``t1``; the others as :func:`leaders`'
    """
    x, speed = vehicles[3], vehicles[4]
    previous_speed[:] = speed
    leaders(vehicles, ego, gap, lead_speed)
    idm_step(idm, gap, lead_speed, x, speed)
    constant_index, x0, enter, constant_speed = constant
    constant_profiles(constant_index, x0, enter, constant_speed, t1, x)


@njit(cache=True)
def sensed_acceleration(speed, previous_speed, dt, out) -> None:
    """The accelerations sensed looking back over the step, ``(v - v_previous) / dt`` [m/s²]."""
    for i in range(speed.shape[0]):
        out[i] = (speed[i] - previous_speed[i]) / dt


@njit(cache=True)
def mark_collisions(vehicles, crashed) -> None:
    """Every present vehicle whose body overlaps the next one's in its lane is crashed (both).

    :param vehicles: as :func:`leaders`'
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
