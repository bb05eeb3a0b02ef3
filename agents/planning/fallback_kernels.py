"""Compiled (numba) worst-case driver of the fallbacks (:mod:`agents.planning.fallback`).

They step ego hypotheses (rows of :mod:`agents.planning.ego_kernels`) on the T_l grid as the env's
low level would, the vehicles ahead at their worst — the same operations in the same order on
float64 as the numpy code they replaced, so decisions are reproduced bit for bit (a golden log of
decisions checks it, ``tests/agents/planning/test_planner_golden.py``). Vehicles: ``low`` and
``low_speed`` ``(n, steps + 1)`` (their lowest path), ``lanes`` ``(n,)``, ``reach`` ``(n,)``
(centre distance at which bumpers touch [m]). ``c``: the driver's constants, laid out as
:func:`agents.planning.fallback.driver_constants` builds them.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from agents.planning.ego_kernels import (
    ACTIVE,
    BRAKING,
    CRUISE,
    ELAPSED,
    LANE,
    MODE,
    QLC,
    RETURN,
    V,
    X,
    at_target,
    complete,
    lat,
    lateral,
    settle,
    switch,
)
from hmdp_gym.models import (
    braking_acceleration,
    emergency_acceleration,
    idm_acceleration,
    longitudinal_step,
    manoeuvre_time,
)

# Layout of ``c``: lane width, vehicle width [m], T_l, t_qlc [s], de, the emergency limit [m/s²],
# emergency braking (0/1), STOP_MARGIN [m], LEADER_MAX_DECELERATION [m/s²], MAX_SPEED [m/s], the
# modes' accelerations (5) [m/s²], the IDM's a_max [m/s²].
LANE_WIDTH, VEHICLE_WIDTH, DT, T_QLC, DE, EMERGENCY, EMERGENCY_BRAKING, STOP_MARGIN = range(8)
LEADER_MAX, MAX_SPEED, ACCELERATION0 = 8, 9, 10
IDM_A = 15


@njit(cache=True, inline="always")
def _leader(k, x, right, left, low, low_speed, lanes, reach):
    """Bumper gap [m] and speed [m/s] of the nearest vehicle ahead at its lowest, in the lanes
    marked (WorstCase.leader)."""
    gap, speed = np.inf, 0.0
    for j in range(len(lanes)):
        looked = left if lanes[j] == 1 else right
        g = low[j, k] - x - reach[j]
        if looked and low[j, k] >= x and g < gap:
            gap, speed = g, low_speed[j, k]
    return gap, speed


@njit(cache=True, inline="always")
def _acceleration(h, k, in_window, v_goal, low, low_speed, lanes, reach, c):
    """WorstCaseDriver's acceleration of hypothesis h at grid index k [m/s²]."""
    emergency, x, v, mode = c[EMERGENCY], h[X], h[V], int(h[MODE])
    acc = c[ACCELERATION0 + mode]
    right, left, gap, speed = False, False, np.inf, 0.0  # the last leader looked for: lanes, gap, speed
    if mode == BRAKING and not in_window:
        right, left = h[LANE] == 0.0, h[LANE] == 1.0
        gap, speed = _leader(k, x, right, left, low, low_speed, lanes, reach)
        acc = braking_acceleration(v, gap, speed, c[DE], emergency)
    if in_window:
        right, left = False, True
        gap, speed = _leader(k, x, right, left, low, low_speed, lanes, reach)
        acc = idm_acceleration(v, v_goal, gap, speed, c[IDM_A], -emergency)
    if c[EMERGENCY_BRAKING] > 0.5:
        y = lat(h, c[LANE_WIDTH])
        half, line = 0.5 * c[VEHICLE_WIDTH], 0.5 * c[LANE_WIDTH]
        in_right, in_left = y - half < line, y + half > line
        if in_right != right or in_left != left:  # else the same leader
            gap, speed = _leader(k, x, in_right, in_left, low, low_speed, lanes, reach)
        acc = emergency_acceleration(acc, v, gap, speed, c[DT], emergency)
    return acc


@njit(cache=True, inline="always")
def _step(h, k, in_window, v_goal, low, low_speed, lanes, reach, c):
    """One T_l step of hypothesis h (moving)."""
    acc = _acceleration(h, k, in_window, v_goal, low, low_speed, lanes, reach, c)
    h[X], h[V], _ = longitudinal_step(h[X], h[V], acc, c[DT])
    if h[ACTIVE] > 0.5:
        h[ELAPSED] = manoeuvre_time(h[ELAPSED] + c[DT], 0.0)


@njit(cache=True, inline="always")
def drive_period(h, k0, substeps, low, low_speed, lanes, reach, c, xs, lats):
    """One decision period of h's mode from grid index k0 as the low level runs it at worst; the x
    and lat of each step into ``xs``, ``lats`` (substeps,); h is advanced (and settled) in place."""
    for step in range(substeps):
        _step(h, k0 + step, False, h[V], low, low_speed, lanes, reach, c)
        xs[step] = h[X]
        lats[step] = lat(h, c[LANE_WIDTH])
    settle(h, c[LANE_WIDTH])


@njit(cache=True, inline="always")
def _policy(h, complete_first):
    """The ``"stop"`` (or with ``complete_first`` the ``"complete"``) fallback's mode for h."""
    mode, done = int(h[MODE]), complete(h)
    if complete_first and mode == QLC and not done:
        return QLC
    if lateral(mode) and not done:
        return RETURN
    return CRUISE if lateral(mode) else BRAKING


@njit(cache=True, inline="always")
def begin_period(h, complete_first, after_goal, window_steps, run, c):
    """At a decision instant of a running fallback: start the post-goal window (or end the run)
    once at the goal, else apply the fallback's policy; returns the mode of the period.

    ``run`` holds the run's state: [done (0/1), window steps left (-1 before it), goal speed [m/s]].
    ``after_goal``: 0 idm (the post-goal window of ``window_steps``), 1 terminate, 2 agent.
    """
    lw = c[LANE_WIDTH]
    settle(h, lw)
    done, window_left = run[0] > 0.5, int(run[1])
    if int(h[MODE]) == CRUISE and at_target(h) and window_left < 0 and not done:
        if after_goal == 0:
            run[1], run[2], window_left = window_steps, h[V], window_steps
        elif after_goal == 1:
            run[0], done = 1.0, True
    choice = int(h[MODE]) if (window_left >= 0 or done) else _policy(h, complete_first)
    switch(h, choice, lw, c[T_QLC])
    return choice


@njit(cache=True, inline="always")
def fallback_step(h, k, run, rest, low, low_speed, lanes, reach, c):
    """One T_l step of a running fallback from grid index k (``run`` as :func:`begin_period`);
    returns whether h is at rest (it stays there). The run is done when ``run[0]`` is set."""
    window_left = int(run[1])
    if run[0] < 0.5 and not rest:
        _step(h, k, window_left > 0, run[2], low, low_speed, lanes, reach, c)
    if window_left > 0:
        run[1] = window_left - 1
    if int(run[1]) == 0:
        run[0] = 1.0
    return rest or (int(h[MODE]) == BRAKING and h[V] <= 0.0 and h[ACTIVE] < 0.5 and run[0] < 0.5)
