"""Compiled (numba) fail-safe check of :mod:`agents.planning.fail_safe`: whether a node (an ego
hypothesis, an :data:`agents.planning.ego_kernels.EGO_STATE` record, at a decision instant) keeps
a fallback that no vehicle can touch while the safety assumptions hold.

``worst`` is an :class:`agents.planning.safety.WorstCaseTables`, ``check`` a
:class:`CheckParameters` and ``driver`` the :class:`agents.planning.fallback.LowLevelModel`. A
node's trajectory is on the grid k = 1..: first its plan so far as the low level executes it at
worst (the history), then the fallback simulated from it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from agents.planning.ego_kernels import EGO_STATE, allowed, complete, lat, lat_at, settle, switch
from agents.planning.fallback import LowLevelModel
from agents.planning.fallback_kernels import FallbackRun, begin_period, drive_period, fallback_step
from agents.planning.safety import WorstCaseTables
from hmdp_gym.hmdp import N_MODES, Mode


class CheckParameters(NamedTuple):
    """The fail-safe check's constants for one decision (:meth:`agents.planning.fail_safe.FailSafeCheck.prepare`)."""

    margin: float
    """Bumper gap kept to every vehicle's worst case [m]."""
    strict_margin: float
    """The margin of a node whose last period began a lane change [m]."""
    beside: float
    """Lateral distance [m] within which a lane's vehicles can touch the ego: its width plus the
    lateral margin."""
    lane_width: float
    """[m]"""
    vehicle_width: float
    """The ego's width [m]."""
    after_goal: int
    """What follows the goal, an :class:`agents.planning.fallback.AfterGoal`."""
    window_steps: int
    """The post-goal window's length [T_l steps]."""
    substeps: int
    """T_h / T_l."""
    grid_steps: int
    """The grid's length K [T_l steps]."""
    t_qlc: float
    """Duration of a full lane change [s]."""
    rest_gap: float
    """Bumper gap kept to a vehicle ahead of the ego at rest [m]."""
    dt: float
    """T_l [s]."""
    root_speed: float
    """The ego's speed at the decision [m/s]."""
    root_reversal: float
    """Reference lateral speed [m/s] of a reversal whose tracking error may still be there at the
    decision (the peak's when the ego is in a Return or off its reference), else 0."""
    lateral_floor: float
    """The low level's lateral tracking error without a reversal [m] (0: the ideal low level)."""
    reversal_gain: float
    """... grows by this per m/s of reference lateral speed at a reversal [s]."""
    tracking_speed: float
    """Below this speed the low level's lateral motion is not bounded: no trajectory moving
    sideways slower is clear [m/s]."""
    reversal_speed: float
    """Below this speed a reversal is not bounded [m/s]."""
    longitudinal_floor: float
    """The low level's lengthwise error ahead of the model with no lateral motion, plus
    ``longitudinal_gain`` per m/s the car is slower than at the decision [m]."""
    longitudinal_gain: float
    """[s]"""
    longitudinal_behind: float
    """The floor behind the model (the car falls behind it by at most this plus the gain's lag
    when faster) [m]."""
    lane_change_longitudinal: float
    """A lane change's lengthwise error at speed v is within this / v [m²/s], either way."""
    reversal_longitudinal: float
    """A reversal's lengthwise error [m], either way."""
    root_lateral_start: float
    """Grid index (<= 0) at which the ego began moving into lane 1 if it is doing so at the
    decision, else a large number (it begins in the trajectory)."""
    root_lateral_rate: float
    """The reference's lateral speed into lane 1 at the decision [m/s] (0 if it is not moving
    into it): the rate of the reversal a Return begun there makes."""
    entrant_gap: float
    """A rational entrant does not begin a lane change that brings its body within this behind
    the ego's [m] ..."""
    entrant_jam: float
    """... or ahead of it within this [m] ..."""
    entrant_headway: float
    """... plus this times the ego's speed [s] ..."""
    entrant_reaction: float
    """... from this long after the ego began entering that lane [s]."""


@njit(cache=True, inline="always")
def tracking(speed, dv, moved, slowest, reversal, check):
    """The low level's tracking bounds at a step: (bounded, lateral e [m], lengthwise error ahead
    and behind [m]) for an ego at ``speed`` [m/s], ``dv`` [m/s] faster than at the decision, that
    has ``moved`` sideways (at ``slowest`` [m/s] at least) with a reversal at reference lateral
    speed ``reversal`` [m/s] (0: none)."""
    ahead = check.longitudinal_floor + check.longitudinal_gain * max(-dv, 0.0)
    behind = check.longitudinal_behind + check.longitudinal_gain * max(dv, 0.0)
    e = check.lateral_floor + check.reversal_gain * reversal
    if reversal > 0.0:
        if slowest < check.reversal_speed:
            return False, e, ahead, behind
        extra = check.reversal_longitudinal
    elif moved:
        if slowest < check.tracking_speed:
            return False, e, ahead, behind
        extra = check.lane_change_longitudinal / max(slowest, 1e-9)
    else:
        extra = 0.0
    return True, e, ahead + extra, behind + extra


@njit(cache=True, inline="always")
def changing(y, check):
    """The ego at lateral position y [m] (its reference) is between the lane centres."""
    return min(abs(y), abs(y - check.lane_width)) > 1e-6


@njit(cache=True, inline="always")
def counts(j, k, moving, started, worst):
    """Row j counts at grid index k: a vehicle in its lane always; one that may enter it only
    while the ego is ``moving`` sideways (into a lane the ego keeps, the entrant is the one
    cutting in), from when it may be there — and, an unseen start, once it may have begun its
    change (``started``, :func:`entrant_starts`)."""
    if worst.enter[j] < 0:
        return True
    return moving and started[j] and k >= worst.enter[j]


@njit(cache=True, inline="always")
def entrant_starts(k, started, trace, lateral_start, worst, check):
    """Update which unseen rows may have begun their lane change by grid index k - enter (so be in
    their lane at k): the rational entrant does not begin a change where its body would come
    within ``entrant_gap`` of the ego's lengthwise while the ego's body is in that lane (lane 0),
    or from ``entrant_reaction`` after the ego began moving into it (lane 1, from grid index
    ``lateral_start``); ahead of the ego it leaves it (its new follower) MOBIL's safe gap
    ``entrant_jam + entrant_headway · v``. ``trace``: per grid index the ego's lowest and highest
    x [m], whether its body overlaps lane 0 and its speed [m/s] ``(4, K + 1)``."""
    for j in range(len(started)):
        if started[j] or not worst.unseen[j]:
            continue
        s = k - worst.enter[j]
        if s < 0:
            continue
        if worst.lane[j] == 0:
            occupied = trace[2, s] > 0.5
        else:
            occupied = s >= lateral_start + check.entrant_reaction / check.dt
        ahead = worst.low[j, s] - trace[1, s] - worst.reach[j]  # its bumper gap ahead of the ego
        behind = trace[0, s] - worst.high[j, s] - worst.reach[j]
        apart = (
            ahead >= check.entrant_jam + check.entrant_headway * trace[3, s] or behind >= check.entrant_gap
        )
        started[j] = apart or not occupied


@njit(cache=True, inline="always")
def clear_at(k, x, y, entry_right, entry_left, margin, bounds, started, worst, check):
    """No vehicle beside the ego's body at (x, y) [m] (widened by the lateral margin and the
    lateral tracking bound) can come within ``margin`` [m] of it at grid index k; a follower at
    its highest given the grid indices at which the ego entered its lane. ``bounds``: the
    tracking bounds (lateral, lengthwise ahead, behind) [m] (:func:`tracking`)."""
    low, high, lanes, reach, rank = worst.low, worst.high, worst.lane, worst.reach, worst.rank
    e, ahead, behind = bounds
    right, left = abs(y) < check.beside + e, abs(y - check.lane_width) < check.beside + e
    moving = changing(y, check)
    for j in range(len(lanes)):
        if not (left if lanes[j] == 1 else right) or not counts(j, k, moving, started, worst):
            continue
        if rank[j] >= 0:
            top = worst.reactive_high[rank[j], entry_left if lanes[j] == 1 else entry_right, k]
        else:
            top = high[j, k]
        if max(low[j, k] - x - ahead, x - behind - top) < reach[j] + margin:
            return False
    return True


@njit(cache=True, inline="always")
def still_clear(k0, x, y, entry_right, entry_left, margin, bounds, worst, check):
    """:func:`clear_at` at every grid index from k0 to the grid's end for an ego standing at (x, y);
    ahead of it at least the rest gap (Braking's stop rule brakes on the car's real gap, so the rest
    gap needs no lengthwise tracking term)."""
    low, high, lanes, rank = worst.low, worst.high, worst.lane, worst.rank
    e, ahead, behind = bounds
    right, left = abs(y) < check.beside + e, abs(y - check.lane_width) < check.beside + e
    moving = changing(y, check)
    for j in range(len(lanes)):
        if not (left if lanes[j] == 1 else right) or (worst.enter[j] >= 0 and not moving):
            continue
        if rank[j] >= 0:
            top = worst.reactive_high[rank[j], entry_left if lanes[j] == 1 else entry_right]
        else:
            top = high[j]
        front = worst.reach[j] + max(margin + ahead, check.rest_gap)  # the stop rule acts on the real gap
        back = worst.reach[j] + margin + behind
        for k in range(max(k0, worst.enter[j]), check.grid_steps + 1):
            if low[j, k] - x < front and x - top[k] < back:
                return False
    return True


@njit(cache=True, inline="always")
def rest_clear(x_rest, lane_rest, entry_right, entry_left, margin, worst, check):
    """The followers in the lane where the ego rests (at x_rest [m], ``margin`` including the
    tracking bound behind) stop (as they react) clear of it."""
    lanes, rank = worst.lane, worst.rank
    for j in range(len(lanes)):
        if rank[j] < 0 or lanes[j] != lane_rest:
            continue
        e = min(entry_left if lanes[j] == 1 else entry_right, check.grid_steps)
        if not x_rest - worst.follower_rest[rank[j], e] >= worst.reach[j] + margin:
            return False
    return True


@njit(cache=True, inline="always")
def _entered(y, right, left, i, e, check):
    """The entry indices after grid index i at lateral position y [m], the body within e [m] of
    it (see :func:`try_fallback`)."""
    never = check.grid_steps + 1
    half, line = 0.5 * check.vehicle_width, 0.5 * check.lane_width
    if right == never and y + e - half < line:  # the body, lagging its reference, enters late
        right = i
    if left == never and y - e + half > line:
        left = i
    return right, left


@njit(cache=True, inline="always")
def lateral_rate(h, lane_width):
    """The reference's lateral speed of h now [m/s]."""
    return abs(lat_at(h, h.elapsed + 1e-3, lane_width) - lat(h, lane_width)) / 1e-3


@njit(cache=True, inline="always")
def _moves(y_before, y, slowest, direction, reversal, speed, check):
    """Track the lateral motion of a trajectory: from y_before to y [m] in a step at ``speed``
    [m/s]; returns (slowest speed while moving, direction, reversal rate) (:func:`tracking`)."""
    d = y - y_before
    if abs(d) > 1e-9:
        slowest = min(slowest, speed)
        if direction * d < 0.0 and reversal == 0.0:  # a reversal of unknown rate: the peak's
            reversal = 1.875 * check.lane_width / check.t_qlc
        direction = 1.0 if d > 0.0 else -1.0
    return slowest, direction, reversal


@njit(cache=True, inline="always")
def _record(trace, k, x, y, speed, bounds, check):
    """The ego at grid index k into ``trace`` (:func:`entrant_starts`)."""
    e, ahead, behind = bounds
    trace[3, k] = speed
    trace[0, k], trace[1, k] = x - behind, x + ahead
    trace[2, k] = 1.0 if y - e - 0.5 * check.vehicle_width < 0.5 * check.lane_width else 0.0


@njit(cache=True, inline="always")
def _visit(k, x, y, speed, motion, right, left, started, trace, margin, worst, check):
    """Track the ego's motion to grid index k (at (x, y) [m], ``speed`` [m/s]; ``motion`` = (y
    before, slowest, direction, reversal, lateral start), :func:`_moves`) and check it there.
    Returns (clear, motion, entries, tracking bounds)."""
    y_before, slowest, direction, reversal, lateral_start = motion
    slowest, direction, reversal = _moves(y_before, y, slowest, direction, reversal, speed, check)
    if y > y_before + 1e-9 and lateral_start > k:  # it begins moving into lane 1
        lateral_start = k - 1.0
    bounded, e, ahead, behind = tracking(
        speed, speed - check.root_speed, slowest < np.inf, slowest, reversal, check
    )
    bounds = (e, ahead, behind)
    right, left = _entered(y, right, left, k, e, check)
    if trace.shape[1] > 0:  # unseen starts to follow
        _record(trace, k, x, y, speed, bounds, check)
        entrant_starts(k, started, trace, lateral_start, worst, check)
    ok = bounded and clear_at(k, x, y, right, left, margin, bounds, started, worst, check)
    return ok, (y, slowest, direction, reversal, lateral_start), right, left, bounds


@njit(cache=True)
def try_fallback(
    node, k, complete_first, history_x, history_lat, lat0, margin, worst, check, driver, work, modes
):
    """Simulate a fallback (``"complete"`` with ``complete_first``, else ``"stop"``) from ``node``
    at grid index k (its history x, lat [m] ``(k,)`` before, its lat at the decision ``lat0``) and
    check the whole trajectory, the low level's tracking bounds (:func:`tracking`) as they are at
    each step; the fallback's mode per decision period into ``modes``. ``work`` ``(1,)``
    :data:`EGO_STATE` holds the hypothesis it drives. Returns (clear, periods).

    The trajectory is checked as it is driven and the run stops at the first step that is not
    clear: at grid index i a follower's path depends on the ego's entry into its lane only if
    that entry came before i, so the entries known so far decide it exactly.
    """
    never, v0, reversal = check.grid_steps + 1, check.root_speed, check.root_reversal
    unseen = np.any(worst.unseen) and check.entrant_reaction < np.inf  # the rule applies
    trace = np.empty((4, never if unseen else 0))  # the ego's trace, for unseen starts only
    started = ~worst.unseen if unseen else np.ones(len(worst.lane), dtype=np.bool_)
    bounds = tracking(v0, 0.0, reversal > 0.0, np.inf if reversal == 0.0 else v0, reversal, check)[1:]
    if k > 0 and check.root_lateral_rate > 0.0 and history_lat[0] < lat0 - 1e-9:
        reversal = max(reversal, check.root_lateral_rate)  # a Return begun at the decision
    motion = (lat0, v0 if reversal > 0.0 else np.inf, 0.0, reversal, check.root_lateral_start)
    right, left = _entered(lat0, never, never, 0, bounds[0], check)
    if unseen:
        _record(trace, 0, 0.0, lat0, v0, bounds, check)
    x_before = 0.0
    for i in range(k):
        x, y = history_x[i], history_lat[i]
        speed = (x - x_before) / check.dt  # the mean speed over the step
        ok, motion, right, left, bounds = _visit(1 + i, x, y, speed, motion, right, left, started, trace, margin, worst, check)  # fmt: skip
        if not ok:
            return False, 0
        x_before = x
    work[0] = node
    g = work[0]
    if not complete_first and g.mode == Mode.QLC and g.manoeuvring and not complete(g):
        rate = max(motion[3], lateral_rate(g, driver.lane_width))  # the fallback reverses it
        motion = (motion[0], motion[1], motion[2], rate, motion[4])
    run = FallbackRun(False, -1, 0.0)
    n, lw = check.substeps, driver.lane_width
    periods, rest = 0, False
    for step in range(check.grid_steps - k):
        if step % n == 0:
            modes[periods], run = begin_period(
                g, complete_first, check.after_goal, check.window_steps, run, driver
            )
            periods += 1
            if run.done:  # the goal, and the episode ends there: nothing after it matters
                break
        rest, run = fallback_step(g, k + step, run, rest, bounds[0], worst, driver)
        y = lat(g, lw)
        ok, motion, right, left, bounds = _visit(k + 1 + step, g.x, y, g.speed, motion, right, left, started, trace, margin, worst, check)  # fmt: skip
        if not ok:
            return False, periods
        if run.done:
            break
        if rest:  # it stays, braking, to the grid's end: check that stretch vehicle by vehicle
            for later in range(step + 1, check.grid_steps - k):
                if later % n == 0:
                    modes[periods] = Mode.BRAKING
                    periods += 1
            if not still_clear(k + 2 + step, g.x, y, right, left, margin, bounds, worst, check):
                return False, periods
            break
    settle(g, lw)
    if rest and not rest_clear(g.x, g.lane, right, left, margin + bounds[2], worst, check):
        return False, periods
    return True, periods


@njit(cache=True)
def check_node(node, k, history_x, history_lat, lat0, starting, worst, check, driver, found):
    """Whether ``node`` (grid index k) has a fallback no vehicle can touch: finish the lane change
    in progress if it can be (then it is ``finishable``), else abandon it (or, with none, brake)
    to rest. ``starting``: its last period began a lane change (the strict margin applies). The
    fallback's modes go into ``found``. Returns (safe, finishable, number of modes found)."""
    margin = check.strict_margin if starting else check.margin
    work = np.empty(1, dtype=EGO_STATE)
    trajectory = (history_x, history_lat, lat0, margin, worst, check, driver, work, found)
    if node.mode == Mode.QLC and node.manoeuvring and not complete(node):
        ok, periods = try_fallback(node, k, True, *trajectory)
        if ok:
            return True, True, periods
        ok, periods = try_fallback(node, k, False, *trajectory)
        return ok, False, periods if ok else 0
    ok, periods = try_fallback(node, k, False, *trajectory)
    return ok, True, periods if ok else 0


@njit(cache=True)
def safe_modes(root, worst, check, driver, transitions, recover_guarded):
    """The modes f allows from ``root`` now whose first period leaves a verified fallback ``(5,)``,
    and each one's fallback modes ``(5, P)`` with their counts ``(5,)`` (0 where there is none).

    :param transitions, recover_guarded: f as :func:`agents.planning.ego_kernels.allowed` takes it
    """
    n, lw = check.substeps, check.lane_width
    mask, safe = np.zeros(N_MODES, dtype=np.bool_), np.zeros(N_MODES, dtype=np.bool_)
    found = np.zeros((N_MODES, check.grid_steps // n + 2), dtype=np.int64)
    counts = np.zeros(N_MODES, dtype=np.int64)
    allowed(root, transitions, recover_guarded, lw, mask)
    lat0 = lat(root, lw)
    first = np.empty(1, dtype=EGO_STATE)  # the root after each first period
    xs, lats = np.empty(n), np.empty(n)
    for mode in range(N_MODES):
        if not mask[mode]:
            continue
        first[0] = root
        e = first[0]
        starting = mode == Mode.QLC and e.mode != Mode.QLC
        switch(e, mode, lw, check.t_qlc)
        drive_period(e, 0, n, worst, driver, xs, lats)
        safe[mode], _, counts[mode] = check_node(
            e, n, xs, lats, lat0, starting, worst, check, driver, found[mode]
        )
    return safe, found, counts


@njit(cache=True)
def safe_modes_entry(ego, worst, check, driver, transitions, recover_guarded):
    """:func:`safe_modes` as Python calls it (:mod:`agents.planning.search_kernels`):
    from ``ego[0]``, with the fields of a WorstCaseTables, a CheckParameters and a LowLevelModel."""
    bounds, low_level = WorstCaseTables(*worst), LowLevelModel(*driver)
    return safe_modes(ego[0], bounds, CheckParameters(*check), low_level, transitions, recover_guarded)
