"""Compiled (numba) low level of the fallbacks (:mod:`agents.planning.fallback`) in the worst case.

They step ego hypotheses (:data:`agents.planning.ego_kernels.EGO_STATE` records) on the T_l grid
as the env's low level would, the vehicles ahead on their lowest paths: ``worst`` is an
:class:`agents.planning.safety.WorstCaseTables` (its ``low``, ``low_speed``, ``lane`` and
``reach``), ``driver`` a :class:`agents.planning.fallback.LowLevelModel`. The decisions they lead
to are pinned by ``tests/agents/planning/test_planner_golden.py``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from agents.planning.ego_kernels import at_target, complete, lat, lateral, settle, switch
from agents.planning.fallback import AfterGoal
from hmdp_gym.hmdp import Mode
from hmdp_gym.models import (
    braking_acceleration,
    emergency_acceleration,
    idm_acceleration,
    longitudinal_step,
    manoeuvre_time,
)


class FallbackRun(NamedTuple):
    """Where a running fallback is, besides its hypothesis."""

    done: bool
    """The run is over: the goal where the episode ends there, or the post-goal window's end."""
    window_left: int
    """T_l steps of the post-goal window left, -1 before it."""
    goal_speed: float
    """The speed at the goal [m/s]: the window's IDM desired speed."""


@njit(cache=True, inline="always")
def _leader(k, x, right, left, worst):
    """Bumper gap [m] and speed [m/s] of the nearest vehicle ahead of x [m] at its lowest at grid
    index k, in the lanes marked."""
    low, low_speed, lanes, reach = worst.low, worst.low_speed, worst.lane, worst.reach
    gap, speed = np.inf, 0.0
    for j in range(len(lanes)):
        if worst.enter[j] >= 0:  # a vehicle that may enter: the low level brakes for it once there
            continue
        looked = left if lanes[j] == 1 else right
        g = low[j, k] - x - reach[j]
        if looked and low[j, k] >= x and g < gap:
            gap, speed = g, low_speed[j, k]
    return gap, speed


@njit(cache=True, inline="always")
def _acceleration(h, k, in_window, v_goal, e, worst, driver):
    """The low level's acceleration of hypothesis h at grid index k [m/s²]; ``in_window``: the
    post-goal window's IDM towards ``v_goal`` [m/s]; ``e``: the lateral tracking bound now [m]."""
    emergency, x, v, mode = driver.emergency_deceleration, h.x, h.speed, h.mode
    acc = driver.acceleration[mode]
    right, left, gap, speed = False, False, np.inf, 0.0  # the last leader looked for: lanes, gap, speed
    if mode == Mode.BRAKING and not in_window:
        right, left = h.lane == 0, h.lane == 1
        gap, speed = _leader(k, x, right, left, worst)
        acc = braking_acceleration(v, gap, speed, driver.de, emergency)
    if in_window:
        right, left = False, True
        gap, speed = _leader(k, x, right, left, worst)
        acc = idm_acceleration(v, v_goal, gap, speed, driver.idm_max_acceleration, -emergency)
    if driver.emergency_braking:
        acc = _emergency(acc, h, k, right, left, gap, speed, e, worst, driver)
    return acc


@njit(cache=True, inline="always")
def _emergency(acc, h, k, right, left, gap, speed, e, worst, driver):
    """The emergency rule on ``acc`` [m/s²] for the vehicle ahead in the lanes the ego's body
    overlaps; with a lateral tracking error ``e`` [m] (the MPC low level) the body may overlap another
    set of lanes than its reference's: the least braking of those sets (the last leader looked for:
    ``right``, ``left``, ``gap``, ``speed``)."""
    y0 = lat(h, driver.lane_width)
    half, line = 0.5 * driver.vehicle_width, 0.5 * driver.lane_width
    result, right0, left0 = np.inf, False, False
    for c in range(3 if e > 0.0 else 1):
        y = y0 if c == 0 else (y0 - e if c == 1 else y0 + e)
        in_right, in_left = y - half < line, y + half > line
        if c > 0 and in_right == right0 and in_left == left0:
            continue  # the set of lanes of the reference: done
        if in_right != right or in_left != left:  # else the same leader
            gap, speed = _leader(k, h.x, in_right, in_left, worst)
            right, left = in_right, in_left
        if c == 0:
            right0, left0 = in_right, in_left
        a = emergency_acceleration(acc, h.speed, gap, speed, driver.dt, driver.emergency_deceleration)
        result = a if c == 0 else max(result, a)
    return result


@njit(cache=True, inline="always")
def _step(h, k, in_window, v_goal, e, worst, driver):
    """One T_l step of hypothesis h (moving), ``e`` [m] the lateral tracking bound."""
    acc = _acceleration(h, k, in_window, v_goal, e, worst, driver)
    h.x, h.speed, _ = longitudinal_step(h.x, h.speed, acc, driver.dt)
    if h.manoeuvring:
        h.elapsed = manoeuvre_time(h.elapsed + driver.dt, 0.0)


@njit(cache=True, inline="always")
def drive_period(h, k0, substeps, worst, driver, xs, lats):
    """One decision period of h's mode from grid index k0 as the low level runs it at worst; the x
    and lat [m] of each step into ``xs``, ``lats`` ``(substeps,)``; h is advanced (and settled) in
    place."""
    for step in range(substeps):
        _step(h, k0 + step, False, h.speed, driver.tracking_lateral, worst, driver)
        xs[step] = h.x
        lats[step] = lat(h, driver.lane_width)
    settle(h, driver.lane_width)


@njit(cache=True, inline="always")
def _policy(h, complete_first):
    """The ``"stop"`` (or with ``complete_first`` the ``"complete"``) fallback's mode for h."""
    mode, done = h.mode, complete(h)
    if complete_first and mode == Mode.QLC and not done:
        return Mode.QLC
    if lateral(mode) and not done:
        return Mode.RETURN
    return Mode.CRUISE if lateral(mode) else Mode.BRAKING


@njit(cache=True, inline="always")
def begin_period(h, complete_first, after_goal, window_steps, run, driver):
    """At a decision instant of a running fallback: start the post-goal window (or end the run)
    once at the goal, else apply the fallback's policy. Returns the mode of the period and the
    run (a :class:`FallbackRun`) after it.

    :param after_goal: an :class:`agents.planning.fallback.AfterGoal`; ``window_steps``: the
        post-goal window's length [T_l steps]
    """
    lw = driver.lane_width
    settle(h, lw)
    done, window_left, goal_speed = run.done, run.window_left, run.goal_speed
    if h.mode == Mode.CRUISE and at_target(h) and window_left < 0 and not done:
        if after_goal == AfterGoal.IDM:
            window_left, goal_speed = window_steps, h.speed
        elif after_goal == AfterGoal.TERMINATE:
            done = True
    choice = h.mode if (window_left >= 0 or done) else _policy(h, complete_first)
    switch(h, choice, lw, driver.t_qlc)
    return choice, FallbackRun(done, window_left, goal_speed)


@njit(cache=True, inline="always")
def fallback_step(h, k, run, rest, e, worst, driver):
    """One T_l step of a running fallback from grid index k (``run`` as :func:`begin_period`'s,
    ``e`` [m] the lateral tracking bound now); returns whether h is at rest (it stays there) and the run after the step."""
    done, window_left = run.done, run.window_left
    if not done and not rest:
        _step(h, k, window_left > 0, run.goal_speed, e, worst, driver)
    if window_left > 0:
        window_left = window_left - 1
    done = done or window_left == 0
    resting = rest or (h.mode == Mode.BRAKING and h.speed <= 0.0 and not h.manoeuvring and not done)
    return resting, FallbackRun(done, window_left, run.goal_speed)
