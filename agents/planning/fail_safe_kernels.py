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

from agents.planning.ego_kernels import EGO_STATE, allowed, complete, lat, settle, switch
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
    tracking_lateral: float
    """The low level's lateral tracking error bound [m]: the body enters a lane this late."""
    rest_gap: float
    """Bumper gap kept to a vehicle ahead of the ego at rest [m]."""


@njit(cache=True, inline="always")
def changing(y, check):
    """The ego at lateral position y [m] (its reference) is between the lane centres."""
    return min(abs(y), abs(y - check.lane_width)) > 1e-6


@njit(cache=True, inline="always")
def counts(j, k, moving, worst):
    """Row j counts at grid index k: it may be in its lane by then, and the ego is ``moving``
    sideways if it counts only then."""
    return k >= worst.enter[j] and (moving or not worst.when_changing[j])


@njit(cache=True, inline="always")
def clear_at(k, x, y, entry_right, entry_left, margin, worst, check):
    """No vehicle beside the ego's body at (x, y) [m] (widened by the lateral margin) can come
    within ``margin`` [m] of it at grid index k; a follower at its highest given the grid indices
    at which the ego entered its lane."""
    low, high, lanes, reach, rank = worst.low, worst.high, worst.lane, worst.reach, worst.rank
    right, left = abs(y) < check.beside, abs(y - check.lane_width) < check.beside
    moving = changing(y, check)
    for j in range(len(lanes)):
        if not (left if lanes[j] == 1 else right) or not counts(j, k, moving, worst):
            continue
        if rank[j] >= 0:
            top = worst.reactive_high[rank[j], entry_left if lanes[j] == 1 else entry_right, k]
        else:
            top = high[j, k]
        if max(low[j, k] - x, x - top) < reach[j] + margin:
            return False
    return True


@njit(cache=True, inline="always")
def still_clear(k0, x, y, entry_right, entry_left, margin, worst, check):
    """:func:`clear_at` at every grid index from k0 to the grid's end for an ego standing at (x, y)."""
    low, high, lanes, rank = worst.low, worst.high, worst.lane, worst.rank
    right, left = abs(y) < check.beside, abs(y - check.lane_width) < check.beside
    moving = changing(y, check)
    for j in range(len(lanes)):
        if not (left if lanes[j] == 1 else right) or (worst.when_changing[j] and not moving):
            continue
        if rank[j] >= 0:
            top = worst.reactive_high[rank[j], entry_left if lanes[j] == 1 else entry_right]
        else:
            top = high[j]
        ahead, behind = worst.reach[j] + max(margin, check.rest_gap), worst.reach[j] + margin
        for k in range(max(k0, worst.enter[j]), check.grid_steps + 1):
            if low[j, k] - x < ahead and x - top[k] < behind:
                return False
    return True


@njit(cache=True, inline="always")
def rest_clear(x_rest, lane_rest, entry_right, entry_left, margin, worst, check):
    """The followers in the lane where the ego rests (at x_rest [m]) stop (as they react) clear of it."""
    lanes, rank = worst.lane, worst.rank
    for j in range(len(lanes)):
        if rank[j] < 0 or lanes[j] != lane_rest:
            continue
        e = min(entry_left if lanes[j] == 1 else entry_right, check.grid_steps)
        if not x_rest - worst.follower_rest[rank[j], e] >= worst.reach[j] + margin:
            return False
    return True


@njit(cache=True, inline="always")
def _entered(y, right, left, i, check):
    """The entry indices after grid index i at lateral position y [m] (see :func:`try_fallback`)."""
    never = check.grid_steps + 1
    half, line, e = 0.5 * check.vehicle_width, 0.5 * check.lane_width, check.tracking_lateral
    if right == never and y + e - half < line:  # the body, lagging its reference, enters late
        right = i
    if left == never and y - e + half > line:
        left = i
    return right, left


@njit(cache=True)
def try_fallback(
    node, k, complete_first, history_x, history_lat, lat0, margin, worst, check, driver, work, modes
):
    """Simulate a fallback (``"complete"`` with ``complete_first``, else ``"stop"``) from ``node``
    at grid index k (its history x, lat [m] ``(k,)`` before, its lat at the decision ``lat0``) and
    check the whole trajectory; the fallback's mode per decision period into ``modes``. ``work``
    ``(1,)`` :data:`EGO_STATE` holds the hypothesis it drives. Returns (clear, periods).

    The trajectory is checked as it is driven and the run stops at the first step that is not
    clear: at grid index i a follower's path depends on the ego's entry into its lane only if
    that entry came before i, so the entries known so far decide it exactly.
    """
    never = check.grid_steps + 1
    right, left = _entered(lat0, never, never, 0, check)
    for i in range(k):
        right, left = _entered(history_lat[i], right, left, 1 + i, check)
        if not clear_at(1 + i, history_x[i], history_lat[i], right, left, margin, worst, check):
            return False, 0
    work[0] = node
    g = work[0]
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
        rest, run = fallback_step(g, k + step, run, rest, worst, driver)
        y = lat(g, lw)
        right, left = _entered(y, right, left, k + 1 + step, check)
        if not clear_at(k + 1 + step, g.x, y, right, left, margin, worst, check):
            return False, periods
        if run.done:
            break
        if rest:  # it stays, braking, to the grid's end: check that stretch vehicle by vehicle
            for later in range(step + 1, check.grid_steps - k):
                if later % n == 0:
                    modes[periods] = Mode.BRAKING
                    periods += 1
            if not still_clear(k + 2 + step, g.x, y, right, left, margin, worst, check):
                return False, periods
            break
    settle(g, lw)
    if rest and not rest_clear(g.x, g.lane, right, left, margin, worst, check):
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
