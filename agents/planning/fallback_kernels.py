"""Compiled kernels of :class:`agents.planning.fallback.WorstCaseDriver` (numba).

They step ego hypotheses on the T_l grid exactly as the numpy code did — the same operations in
the same order on float64 (numpy's ``x**2`` is ``x*x``, its ``x**4.0`` libm's ``pow``;
``np.round(x, 9)`` is ``rint(x * 1e9) / 1e9``), so decisions are reproduced bit for bit (a golden
log of decisions checks it, ``tests/agents/planning/test_planner_golden.py``). Every constant comes
in as an argument, so numba's on-disk cache cannot go stale when a module changes one.

Ego hypothesis state (arrays of shape ``(B,)``, changed in place): x [m], v [m/s], mode, lane
(0 right, 1 left, held by the reference), m_active, m_start [m], m_target [m], m_elapsed [s],
m_duration [s]. Vehicles: ``low`` and ``low_speed`` ``(n, steps + 1)`` (their lowest path),
``lanes`` ``(n,)``, ``reach`` ``(n,)`` (centre distance at which bumpers touch [m]).
"""

from __future__ import annotations

import numpy as np
from numba import njit

CRUISE, BRAKING, QLC, ACCELERATION, RETURN = 0, 1, 2, 3, 4
COMPLETE_TOLERANCE = 1e-9  # as hmdp_gym.constants [s]


@njit(cache=True)
def _round9(x):
    return np.rint(x * 1e9) / 1e9


@njit(cache=True)
def _quintic(s):
    s = min(max(s, 0.0), 1.0)
    return s**3.0 * (10.0 - 15.0 * s + 6.0 * (s * s))


@njit(cache=True)
def _lat(i, lane, m_active, m_start, m_target, m_elapsed, m_duration, lane_width):
    """Reference lateral position of hypothesis i [m] (EgoBatch.lat)."""
    held = lane[i] * lane_width
    if not m_active[i]:
        return held * 1.0
    duration = m_duration[i] if m_duration[i] > 0.0 else 1.0
    s = _round9(m_elapsed[i]) / duration if m_duration[i] > 0.0 else 1.0
    return m_start[i] + (m_target[i] - m_start[i]) * _quintic(s)


@njit(cache=True)
def _complete(i, m_active, m_elapsed, m_duration):
    return m_active[i] and m_elapsed[i] >= m_duration[i] - COMPLETE_TOLERANCE


@njit(cache=True)
def _settle(i, mode, lane, m_active, m_target, m_elapsed, m_duration, lane_width):
    """A completed manoeuvre sets the held lane; it is dropped once the mode leaves it."""
    if _complete(i, m_active, m_elapsed, m_duration):
        lane[i] = 1 if m_target[i] > 0.5 * lane_width else 0
        m_active[i] = mode[i] == QLC or mode[i] == RETURN


@njit(cache=True)
def _switch(i, new, mode, lane, m_active, m_start, m_target, m_elapsed, m_duration, lane_width, t_qlc):
    """Enter mode ``new`` now: a QLC or Return starts a quintic from the reference (EgoBatch.switch)."""
    _settle(i, mode, lane, m_active, m_target, m_elapsed, m_duration, lane_width)
    if (new == QLC or new == RETURN) and new != mode[i]:
        now = _lat(i, lane, m_active, m_start, m_target, m_elapsed, m_duration, lane_width)
        target = lane_width if new == QLC else 0.0
        m_start[i], m_target[i], m_elapsed[i] = now, target, 0.0
        m_duration[i] = t_qlc * abs(target - now) / lane_width
        m_active[i] = True
    mode[i] = new


@njit(cache=True)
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


@njit(cache=True)
def _braking(speed, gap, leader_speed, de, emergency, stop_margin, leader_max):
    """hmdp_gym.braking.braking_acceleration for one hypothesis."""
    room = gap - stop_margin + (leader_speed * leader_speed) / (2.0 * leader_max)
    needed = -(speed * speed) / (2.0 * room) if room > 0.0 else emergency
    return max(emergency, min(de, needed))


@njit(cache=True)
def _emergency(acceleration, speed, gap, leader_speed, dt, emergency, stop_margin, leader_max):
    """hmdp_gym.braking.emergency_acceleration for one hypothesis."""
    after = max(speed + acceleration * dt, 0.0)
    room = gap - stop_margin + (leader_speed * leader_speed) / (2.0 * leader_max) - 0.5 * (speed + after) * dt
    late = room <= 0.0 or after * after > 2.0 * abs(emergency) * room
    return min(acceleration, emergency) if late and speed > 0.0 else acceleration


@njit(cache=True)
def _idm(v, v0, gap, leader_speed, a_max, denominator, brake_max, s0, headway, delta):
    """hmdp_gym.traffic.idm_acceleration for one vehicle."""
    speed, target = max(v, 0.0), max(v0, 1e-3)
    acc = a_max * (1.0 - (speed / target) ** delta)
    desired = s0 + speed * headway + speed * (speed - leader_speed) / denominator
    ratio = desired / max(gap, 1e-2)
    acc = acc - a_max * (ratio * ratio)
    return min(max(acc, -brake_max), a_max)


@njit(cache=True)
def _longitudinal(x, v, acc, dt, max_speed):
    """hmdp_gym.ego.longitudinal_step for one hypothesis: (x, v)."""
    if acc > 0.0:
        acc = min(acc, (max_speed - v) / dt)
    if acc < 0.0 and v + acc * dt < 0.0:
        t_move = v / -acc
        return x + v * t_move + 0.5 * acc * (t_move * t_move), 0.0
    return x + v * dt + 0.5 * acc * (dt * dt), v + acc * dt


@njit(cache=True)
def _acceleration(i, k, in_window, v_goal, x, v, mode, lane, m_active, m_start, m_target, m_elapsed, m_duration,
                  low, low_speed, lanes, reach, c):  # fmt: skip
    """WorstCaseDriver.acceleration of hypothesis i at grid index k [m/s²]; ``c`` the constants."""
    lane_width, vehicle_width, dt, de, emergency, emergency_braking = c[0], c[1], c[2], c[4], c[5], c[6]
    stop_margin, leader_max = c[7], c[8]
    acc = c[10 + mode[i]]
    if mode[i] == BRAKING and not in_window:
        gap, speed = _leader(k, x[i], lane[i] == 0, lane[i] == 1, low, low_speed, lanes, reach)
        acc = _braking(v[i], gap, speed, de, emergency, stop_margin, leader_max)
    if in_window:
        gap, speed = _leader(k, x[i], False, True, low, low_speed, lanes, reach)
        acc = _idm(v[i], v_goal, gap, speed, c[15], c[16], -emergency, c[17], c[18], c[19])
    if emergency_braking > 0.5:
        lat = _lat(i, lane, m_active, m_start, m_target, m_elapsed, m_duration, lane_width)
        half, line = 0.5 * vehicle_width, 0.5 * lane_width
        gap, speed = _leader(k, x[i], lat - half < line, lat + half > line, low, low_speed, lanes, reach)
        acc = _emergency(acc, v[i], gap, speed, dt, emergency, stop_margin, leader_max)
    return acc


@njit(cache=True)
def _step(i, k, in_window, v_goal, x, v, mode, lane, m_active, m_start, m_target, m_elapsed, m_duration,
          low, low_speed, lanes, reach, c):  # fmt: skip
    """WorstCaseDriver.step for hypothesis i (moving)."""
    acc = _acceleration(i, k, in_window, v_goal, x, v, mode, lane, m_active, m_start, m_target, m_elapsed,
                        m_duration, low, low_speed, lanes, reach, c)  # fmt: skip
    x[i], v[i] = _longitudinal(x[i], v[i], acc, c[2], c[9])
    if m_active[i]:
        m_elapsed[i] = _round9(m_elapsed[i] + c[2])


@njit(cache=True)
def drive_period(k0, substeps, x, v, mode, lane, m_active, m_start, m_target, m_elapsed, m_duration,
                 low, low_speed, lanes, reach, c):  # fmt: skip
    """WorstCaseDriver.period: one decision period of the current modes from grid index k0; the x
    and lat of each step, ``(substeps, B)``; the state is advanced (and settled) in place."""
    b = len(x)
    xs, lats = np.empty((substeps, b)), np.empty((substeps, b))
    for i in range(b):
        for step in range(substeps):
            _step(i, k0 + step, False, v[i], x, v, mode, lane, m_active, m_start, m_target, m_elapsed,
                  m_duration, low, low_speed, lanes, reach, c)  # fmt: skip
            xs[step, i] = x[i]
            lats[step, i] = _lat(i, lane, m_active, m_start, m_target, m_elapsed, m_duration, c[0])
        _settle(i, mode, lane, m_active, m_target, m_elapsed, m_duration, c[0])
    return xs, lats


@njit(cache=True)
def _policy(i, complete_first, mode, m_active, m_elapsed, m_duration):
    """stop_modes / complete_modes for hypothesis i."""
    complete = _complete(i, m_active, m_elapsed, m_duration)
    if complete_first and mode[i] == QLC and not complete:
        return QLC
    lateral = mode[i] == QLC or mode[i] == RETURN
    if lateral and not complete:
        return RETURN
    return CRUISE if lateral else BRAKING


@njit(cache=True)
def drive_fallback(k0, horizon, complete_first, after_goal, window_steps, substeps,
                   x, v, mode, lane, m_active, m_start, m_target, m_elapsed, m_duration,
                   low, low_speed, lanes, reach, c):  # fmt: skip
    """WorstCaseDriver.fallback: run a fallback from a decision instant (grid index k0).

    ``after_goal``: 0 idm (the post-goal window of ``window_steps``), 1 terminate, 2 agent.
    Returns xs, lats, active ``(H, B)``, at rest ``(B,)`` and the mode of each decision period
    ``(P, B)``; the state is advanced in place (x and lane at the end are where it rests).
    """
    b = len(x)
    xs, lats = np.empty((horizon, b)), np.empty((horizon, b))
    active = np.zeros((horizon, b), dtype=np.bool_)
    done, rest = np.zeros(b, dtype=np.bool_), np.zeros(b, dtype=np.bool_)
    window_left = np.full(b, -1, dtype=np.int64)
    v_goal = np.zeros(b)
    modes = np.zeros(((horizon + substeps - 1) // substeps, b), dtype=np.int64)
    used, periods = horizon, 0
    for step in range(horizon):
        if step % substeps == 0:
            for i in range(b):
                _settle(i, mode, lane, m_active, m_target, m_elapsed, m_duration, c[0])
                at_target = lane[i] == 1 and (not m_active[i] or m_target[i] > 0.0)
                if mode[i] == CRUISE and at_target and window_left[i] < 0 and not done[i]:
                    if after_goal == 0:
                        window_left[i] = window_steps
                        v_goal[i] = v[i]
                    elif after_goal == 1:
                        done[i] = True
                choice = (
                    mode[i]
                    if (window_left[i] >= 0 or done[i])
                    else _policy(i, complete_first, mode, m_active, m_elapsed, m_duration)
                )
                _switch(i, choice, mode, lane, m_active, m_start, m_target, m_elapsed, m_duration, c[0], c[3])
                modes[periods, i] = choice
            periods += 1
        finished = True
        for i in range(b):
            in_window = window_left[i] > 0
            if not done[i] and not rest[i]:
                _step(i, k0 + step, in_window, v_goal[i], x, v, mode, lane, m_active, m_start, m_target,
                      m_elapsed, m_duration, low, low_speed, lanes, reach, c)  # fmt: skip
            xs[step, i] = x[i]
            lats[step, i] = _lat(i, lane, m_active, m_start, m_target, m_elapsed, m_duration, c[0])
            active[step, i] = not done[i]
            if in_window:
                window_left[i] -= 1
            if window_left[i] == 0:
                done[i] = True
            if mode[i] == BRAKING and v[i] <= 0.0 and not m_active[i] and not done[i]:
                rest[i] = True
            finished = finished and (done[i] or rest[i])
        if finished:
            used = step + 1
            break
    for i in range(b):
        _settle(i, mode, lane, m_active, m_target, m_elapsed, m_duration, c[0])
    return xs[:used], lats[:used], active[:used], rest, modes[:periods]
