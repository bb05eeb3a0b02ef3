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

from agents.planning.ego_kernels import ACTIVE, LANE, MODE, QLC, X, allowed, complete, lat, switch
from agents.planning.fallback_kernels import drive_period, run_fallback

# Layout of ``w``: the margin and the strict margin (to begin a lane change) [m], the ego body's
# lateral reach (its width plus the lateral margin) [m], lane width, vehicle width [m], what
# follows the goal (0 idm, 1 terminate, 2 agent), the post-goal window [T_l steps], T_h / T_l,
# the grid's length K [T_l steps], t_qlc [s].
MARGIN, STRICT_MARGIN, BESIDE, LANE_WIDTH, VEHICLE_WIDTH, AFTER_GOAL, WINDOW_STEPS, SUBSTEPS, GRID, T_QLC = (
    range(10)
)


@njit(cache=True)
def entries(lat0, history, n_history, run, n_run, w):
    """First grid index at which the ego's body overlaps the right / the left lane (the lane's
    followers see it from then on; the traffic's rule, no margin), along lat0 (index 0), then
    ``history[:n_history]``, then ``run[:n_run]``; K + 1 where never."""
    half, line = 0.5 * w[VEHICLE_WIDTH], 0.5 * w[LANE_WIDTH]
    never = int(w[GRID]) + 1
    right, left = never, never
    for i in range(1 + n_history + n_run):
        y = lat0 if i == 0 else (history[i - 1] if i <= n_history else run[i - 1 - n_history])
        if right == never and y - half < line:
            right = i
        if left == never and y + half > line:
            left = i
        if right < never and left < never:
            break
    return right, left


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
def try_fallback(h, k, complete_first, history_x, history_lat, lat0, margin, worst, w, f, modes):
    """Simulate a fallback (``"complete"`` with ``complete_first``, else ``"stop"``) from node h at
    grid index k (its history ``(k,)`` before) and check the whole trajectory; the fallback's
    mode per decision period into ``modes``. Returns (clear, periods)."""
    low, low_speed, _, lanes, half_length, _, _, _ = worst
    horizon = int(w[GRID]) - k
    g = h.copy()
    xs, lats, active = np.empty(horizon), np.empty(horizon), np.empty(horizon, dtype=np.bool_)
    used, periods, rest = run_fallback(
        g, k, horizon, complete_first, int(w[AFTER_GOAL]), int(w[WINDOW_STEPS]), int(w[SUBSTEPS]),
        low, low_speed, lanes, half_length, f, xs, lats, active, modes,
    )  # fmt: skip
    right, left = entries(lat0, history_lat, k, lats, used, w)
    for i in range(k):
        if not clear_at(1 + i, history_x[i], history_lat[i], right, left, margin, worst, w):
            return False, periods
    for i in range(used):
        if active[i] and not clear_at(k + 1 + i, xs[i], lats[i], right, left, margin, worst, w):
            return False, periods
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
