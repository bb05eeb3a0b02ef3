"""Compiled (numba) fail-safe check of :mod:`agents.planning.fail_safe`: whether a node (an ego
hypothesis row of :mod:`agents.planning.ego_kernels` at a decision instant) keeps a fallback that
no vehicle can touch while the safety assumptions hold.

``worst`` is :meth:`agents.planning.safety.WorstCase.tables`; ``f`` the worst-case driver's
constants (:mod:`agents.planning.fallback_kernels`); ``w`` the check's scalars (layout below).
A node's trajectory is on the grid k = 1..: first its plan so far as the low level executes it
at worst (the history), then the fallback simulated from it.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from agents.planning.ego_kernels import (
    ACTIVE,
    BRAKING,
    LANE,
    MODE,
    QLC,
    X,
    allowed,
    complete,
    lat,
    settle,
    switch,
)
from agents.planning.fallback_kernels import begin_period, drive_period, fallback_step

# Layout of ``w``: the margin and the strict margin (to begin a lane change) [m], the ego body's
# lateral reach (its width plus the lateral margin) [m], lane width, vehicle width [m], what
# follows the goal (0 idm, 1 terminate, 2 agent), the post-goal window [T_l steps], T_h / T_l,
# the grid's length K [T_l steps], t_qlc [s].
MARGIN, STRICT_MARGIN, BESIDE, LANE_WIDTH, VEHICLE_WIDTH, AFTER_GOAL, WINDOW_STEPS, SUBSTEPS, GRID, T_QLC = (
    range(10)
)


@njit(cache=True, inline="always")
def clear_at(k, x, y, entry_right, entry_left, margin, worst, w):
    """No vehicle beside the ego's body (widened by the lateral margin) can come within ``margin``
    of it at grid index k; a follower at its highest given when the ego entered its lane."""
    low, _, high, lanes, half_length, rank, reactive, _ = worst
    right, left = abs(y) < w[BESIDE], abs(y - w[LANE_WIDTH]) < w[BESIDE]
    for j in range(len(lanes)):
        if not (left if lanes[j] == 1 else right):
            continue
        if rank[j] >= 0:
            top = reactive[rank[j], entry_left if lanes[j] == 1 else entry_right, k]
        else:
            top = high[j, k]
        if max(low[j, k] - x, x - top) < half_length[j] + margin:
            return False
    return True


@njit(cache=True, inline="always")
def still_clear(k0, x, y, entry_right, entry_left, margin, worst, w):
    """:func:`clear_at` at every grid index from k0 to the grid's end for an ego standing at (x, y)."""
    low, _, high, lanes, half_length, rank, reactive, _ = worst
    right, left = abs(y) < w[BESIDE], abs(y - w[LANE_WIDTH]) < w[BESIDE]
    for j in range(len(lanes)):
        if not (left if lanes[j] == 1 else right):
            continue
        top = reactive[rank[j], entry_left if lanes[j] == 1 else entry_right] if rank[j] >= 0 else high[j]
        reach = half_length[j] + margin
        for k in range(k0, int(w[GRID]) + 1):
            if max(low[j, k] - x, x - top[k]) < reach:
                return False
    return True


@njit(cache=True, inline="always")
def rest_clear(x_rest, lane_rest, entry_right, entry_left, margin, worst, w):
    """The followers in the lane where the ego rests stop (as they react) clear of it."""
    _, _, _, lanes, half_length, rank, _, follower_rest = worst
    for j in range(len(lanes)):
        if rank[j] < 0 or lanes[j] != lane_rest:
            continue
        e = min(entry_left if lanes[j] == 1 else entry_right, int(w[GRID]))
        if not x_rest - follower_rest[rank[j], e] >= half_length[j] + margin:
            return False
    return True


@njit(cache=True, inline="always")
def _entered(y, right, left, i, w):
    """The entry indices after grid index i at lateral position y (see :func:`entries`)."""
    never = int(w[GRID]) + 1
    half, line = 0.5 * w[VEHICLE_WIDTH], 0.5 * w[LANE_WIDTH]
    if right == never and y - half < line:
        right = i
    if left == never and y + half > line:
        left = i
    return right, left


@njit(cache=True)
def try_fallback(h, k, complete_first, history_x, history_lat, lat0, margin, worst, w, f, modes):
    """Simulate a fallback (``"complete"`` with ``complete_first``, else ``"stop"``) from node h at
    grid index k (its history ``(k,)`` before) and check the whole trajectory; the fallback's
    mode per decision period into ``modes``. Returns (clear, periods).

    The trajectory is checked as it is driven and the run stops at the first step that is not
    clear: at grid index i a follower's path depends on the ego's entry into its lane only if
    that entry came before i, so the entries known so far decide it exactly.
    """
    low, low_speed, _, lanes, half_length, _, _, _ = worst
    never = int(w[GRID]) + 1
    right, left = _entered(lat0, never, never, 0, w)
    for i in range(k):
        right, left = _entered(history_lat[i], right, left, 1 + i, w)
        if not clear_at(1 + i, history_x[i], history_lat[i], right, left, margin, worst, w):
            return False, 0
    g = h.copy()
    run = np.array([0.0, -1.0, 0.0])  # done, window steps left, goal speed
    n, after_goal, window = int(w[SUBSTEPS]), int(w[AFTER_GOAL]), int(w[WINDOW_STEPS])
    periods, rest = 0, False
    for step in range(int(w[GRID]) - k):
        if step % n == 0:
            modes[periods] = begin_period(g, complete_first, after_goal, window, run, f)
            periods += 1
            if run[0] > 0.5:  # the goal, and the episode ends there: nothing after it matters
                break
        rest = fallback_step(g, k + step, run, rest, low, low_speed, lanes, half_length, f)
        y = lat(g, f[0])
        right, left = _entered(y, right, left, k + 1 + step, w)
        if not clear_at(k + 1 + step, g[X], y, right, left, margin, worst, w):
            return False, periods
        if run[0] > 0.5:
            break
        if rest:  # it stays, braking, to the grid's end: check that stretch vehicle by vehicle
            for later in range(step + 1, int(w[GRID]) - k):
                if later % n == 0:
                    modes[periods] = BRAKING
                    periods += 1
            if not still_clear(k + 2 + step, g[X], y, right, left, margin, worst, w):
                return False, periods
            break
    settle(g, f[0])
    if rest and not rest_clear(g[X], int(g[LANE]), right, left, margin, worst, w):
        return False, periods
    return True, periods


@njit(cache=True)
def check_node(h, k, history_x, history_lat, lat0, starting, worst, w, f, found):
    """Whether node h (grid index k) has a fallback no vehicle can touch: finish the lane change in
    progress if it can be (then it is ``finishable``), else abandon it (or, with none, brake) to
    rest. ``starting``: its last period began a lane change (the strict margin applies). The
    fallback's modes go into ``found``. Returns (safe, finishable, number of modes found)."""
    margin = w[STRICT_MARGIN] if starting else w[MARGIN]
    if int(h[MODE]) == QLC and h[ACTIVE] > 0.5 and not complete(h):
        ok, periods = try_fallback(h, k, True, history_x, history_lat, lat0, margin, worst, w, f, found)
        if ok:
            return True, True, periods
        ok, periods = try_fallback(h, k, False, history_x, history_lat, lat0, margin, worst, w, f, found)
        return ok, False, periods if ok else 0
    ok, periods = try_fallback(h, k, False, history_x, history_lat, lat0, margin, worst, w, f, found)
    return ok, True, periods if ok else 0


@njit(cache=True)
def safe_modes(root, worst, w, f, transitions, guarded):
    """The modes f allows from the root now whose first period leaves a verified fallback ``(5,)``,
    and each one's fallback modes ``(5, P)`` with their counts ``(5,)`` (0 where there is none)."""
    low, low_speed, _, lanes, half_length, _, _, _ = worst
    n, lw = int(w[SUBSTEPS]), w[LANE_WIDTH]
    mask, safe = np.zeros(5, dtype=np.bool_), np.zeros(5, dtype=np.bool_)
    found = np.zeros((5, int(w[GRID]) // n + 2), dtype=np.int64)
    counts = np.zeros(5, dtype=np.int64)
    allowed(root, transitions, guarded, lw, mask)
    lat0 = lat(root, lw)
    xs, lats = np.empty(n), np.empty(n)
    for mode in range(5):
        if not mask[mode]:
            continue
        e = root.copy()
        starting = mode == QLC and int(e[MODE]) != QLC
        switch(e, mode, lw, w[T_QLC])
        drive_period(e, 0, n, low, low_speed, lanes, half_length, f, xs, lats)
        safe[mode], _, counts[mode] = check_node(e, n, xs, lats, lat0, starting, worst, w, f, found[mode])
    return safe, found, counts
