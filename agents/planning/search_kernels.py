"""Compiled (numba) search of the HMDP planners: the expansion of the mode sequences f allows, the
baseline rollouts that give J̄ with branch and bound, the safe stop and the clearance ranking of
the last resort. :mod:`agents.planning.hmdp_mpc` documents what they compute; here each hypothesis
is stepped on its own (rows of :mod:`agents.planning.ego_kernels`), the vehicles are the tables of
an :class:`agents.planning.prediction.OthersPrediction`, and every float64 operation is the
numpy planner's, in its order, so decisions are the same to the last bit.

``vehicles`` is the tuple (low, high, v_low, v_high, a_low, a_high, lanes, ahead, reach): the
position and speed bounds ``(n, G)`` on the T_l grid (vehicle-major), the (lower, upper)
accelerations ``(n,)`` [m/s²], the lane (0 right, 1 left), whether ahead at the decision, and the
centre distance at which bumpers touch ``(n,)`` [m]. ``c`` holds the model's scalars (layout in
:mod:`agents.planning.ego_kernels`); ``acc`` and ``cost`` ``(5,)`` the acceleration [m/s²] and the cost J of each mode.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from agents.planning.ego_kernels import (
    ACTIVE,
    BRAKING,
    D_SAFE,
    DT,
    DURATION,
    ELAPSED,
    GOAL_COST,
    LANE,
    LANE_WIDTH,
    MARGIN,
    MODE,
    PERIOD,
    QLC,
    SUBSTEPS,
    T_QLC,
    VEHICLE_WIDTH,
    X,
    advance,
    allowed,
    at_goal,
    lat,
    settled_lane,
    stop_mode,
    switch,
)
from agents.planning.gap_acceptance import gap_mode
from agents.planning.rule_based import rule_mode

RULE, GAP_ACCEPTANCE = 0, 1  # baseline policies π̄ of the rollouts


@njit(cache=True)
def qlc_blocked(k, x, vehicles, d_safe):
    """C2 at grid index k: a target-lane vehicle within d_safe (bumper to bumper) of x forbids
    s(i+1) = QLC."""
    low, high, _, _, _, _, lanes, _, reach = vehicles
    for j in range(len(lanes)):
        if lanes[j] == 1 and max(max(low[j, k] - x, x - high[j, k]), 0.0) - reach[j] <= d_safe:
            return True
    return False


@njit(cache=True)
def violated(k0, xs, lats, settled, vehicles, c):
    """C1 or C3 broken at a sub-step k0+1 .. k0+len(xs) by one hypothesis (x ``xs``, lat ``lats``
    per sub-step; ``settled``: the lane it holds without lateral motion throughout, -1 if none).

    * C1: while the ego's centre is in the original lane, the gap to every vehicle ahead in that
      lane is at least d_safe (bumper to bumper);
    * C3: in every lane the ego's body overlaps, no vehicle comes closer than the collision margin
      (at every low-level sub-step, so vehicles cannot pass through each other unseen). Vehicles
      behind in the lane the ego holds are left out: being rear-ended while wholly in one's lane
      is the follower's fault (the env's ``collision_at_fault`` uses the same rule), and no action
      of the ego could prevent it under a worst-case prediction of the follower.
    """
    low, high, _, _, _, _, lanes, ahead, reach = vehicles
    half, line = 0.5 * c[VEHICLE_WIDTH], 0.5 * c[LANE_WIDTH]
    for s in range(len(xs)):
        k, x, y = k0 + 1 + s, xs[s], lats[s]
        in_right, in_left = y - half < line, y + half > line
        for j in range(len(lanes)):
            overlapped = in_right if lanes[j] == 0 else in_left
            if overlapped and not (not ahead[j] and lanes[j] == settled):
                if max(max(low[j, k] - x, x - high[j, k]), 0.0) - reach[j] < c[MARGIN]:
                    return True
            if lanes[j] == 0 and ahead[j] and y < line and high[j, k] >= x:
                if low[j, k] - x - reach[j] < c[D_SAFE]:
                    return True
    return False


@njit(cache=True)
def clearance(k0, xs, lats, settled, vehicles, c):
    """Smallest signed bumper gap [m] to a vehicle C3 watches over sub-steps k0+1 .. k0+len(xs),
    signed by the side the vehicle was on at the decision: driving into (or through) a vehicle
    ahead makes it ever more negative, so deeper collisions rank worse."""
    low, high, _, _, _, _, lanes, ahead, reach = vehicles
    half, line = 0.5 * c[VEHICLE_WIDTH], 0.5 * c[LANE_WIDTH]
    smallest = np.inf
    for s in range(len(xs)):
        k, x, y = k0 + 1 + s, xs[s], lats[s]
        in_right, in_left = y - half < line, y + half > line
        for j in range(len(lanes)):
            overlapped = in_right if lanes[j] == 0 else in_left
            if overlapped and not (not ahead[j] and lanes[j] == settled):
                gap = (low[j, k] - x if ahead[j] else x - high[j, k]) - reach[j]
                smallest = min(smallest, gap)
    return smallest


@njit(cache=True)
def stage_cost(h, cost, c):
    return c[GOAL_COST] if at_goal(h) else cost[int(h[MODE])]


@njit(cache=True)
def expand(root, horizon, prune, vehicles, c, acc, cost, transitions, guarded):
    """The mode sequences f allows over the horizon (HMDPMPCAgent._expand); with ``prune``, only
    those that keep C1-C3, in the order of expansion (parent-major, modes ascending).

    Returns the leaves ``(L, 9)``, their sequences ``(L, N)``, running costs Σ_{i<N} J(s(i)) and
    first goal steps (inf if none) ``(L,)``; without ``prune`` also the first period with a
    predicted collision (inf if none) and the smallest clearance [m] ``(L,)``.
    """
    n, lw = int(c[SUBSTEPS]), c[LANE_WIDTH]
    level = root.reshape(1, -1).copy()
    sequences = np.zeros((1, horizon), dtype=np.int64)
    running = np.array([stage_cost(root, cost, c)])
    goal = np.array([0.0 if at_goal(root) else np.inf])
    first_bad, clear = np.full(1, np.inf), np.full(1, np.inf)
    mask = np.zeros(5, dtype=np.bool_)
    xs, lats = np.empty(n), np.empty(n)
    for i in range(horizon):
        k, size = i * n, 5 * len(level)
        children, child_sequences = (
            np.empty((size, level.shape[1])),
            np.empty((size, horizon), dtype=np.int64),
        )
        child_running, child_goal = np.empty(size), np.empty(size)
        child_bad, child_clear = np.empty(size), np.empty(size)
        count = 0
        for parent in range(len(level)):
            allowed(level[parent], transitions, guarded, lw, mask)
            if prune and mask[QLC] and qlc_blocked(k, level[parent, X], vehicles, c[D_SAFE]):
                mask[QLC] = False
            for mode in range(5):
                if not mask[mode]:
                    continue
                h = children[count]
                h[:] = level[parent]
                switch(h, mode, lw, c[T_QLC])
                settled = advance(h, n, c[DT], acc, lw, xs, lats)
                if prune:
                    if violated(k, xs, lats, settled, vehicles, c):
                        continue
                else:
                    period = clearance(k, xs, lats, settled, vehicles, c)
                    child_clear[count] = min(clear[parent], period)
                    touching = np.isinf(first_bad[parent]) and period < 0.0
                    child_bad[count] = float(i) if touching else first_bad[parent]
                child_sequences[count] = sequences[parent]
                child_sequences[count, i] = mode
                reached = np.isinf(goal[parent]) and at_goal(h)
                child_goal[count] = i + 1.0 if reached else goal[parent]
                child_running[count] = running[parent]
                if i + 1 < horizon:
                    child_running[count] = running[parent] + stage_cost(h, cost, c)
                count += 1
        level, sequences = children[:count], child_sequences[:count]
        running, goal = child_running[:count], child_goal[:count]
        first_bad, clear = child_bad[:count], child_clear[:count]
        if count == 0:
            break
    return level, sequences, running, goal, first_bad, clear


@njit(cache=True)
def cost_to_go_bound(h, cost, c):
    """Admissible lower bound on J̄ from h, this period's cost included (HMDPMPCAgent._cost_to_go_bound)."""
    mode = int(h[MODE])
    own, c3 = cost[mode], cost[QLC]
    if h[LANE] == 1.0:
        return own
    if mode == QLC and h[ACTIVE] > 0.5:
        remaining = h[DURATION] - h[ELAPSED]
    else:
        remaining = c[T_QLC] * abs(c[LANE_WIDTH] - lat(h, c[LANE_WIDTH])) / c[LANE_WIDTH]
    periods = max(np.ceil(remaining / c[PERIOD] - 1e-6), 0.0)
    return c3 * (periods + 1.0) if mode == QLC else own + c3 * periods


@njit(cache=True)
def rollouts(leaves, running, horizon, steps, vehicles, c, acc, cost, transitions, baseline, policy):
    """Value running + J̄ of each leaf ``(L,)`` by rolling out π̄ (``baseline``: RULE or
    GAP_ACCEPTANCE; ``policy``: :func:`agents.planning.rule_based.rule_policy` or
    :meth:`agents.planning.gap_acceptance.GapAcceptance.kernel_policy`) until the goal, inf if unsafe, past ``steps`` decisions or
    pruned: a rollout stops once its cost so far plus :func:`cost_to_go_bound` exceeds the best value
    found (branch and bound, exact). Also the step of the goal ``(L,)`` and how many were pruned."""
    n, lw = int(c[SUBSTEPS]), c[LANE_WIDTH]
    count = len(leaves)
    values, goal_at = np.full(count, np.inf), np.full(count, np.inf)
    best, pruned = np.inf, 0
    for leaf in range(count):
        if at_goal(leaves[leaf]):
            values[leaf], goal_at[leaf] = running[leaf] + 0.0, float(horizon)
            best = min(best, running[leaf])
    xs, lats = np.empty(n), np.empty(n)
    for leaf in range(count):
        if at_goal(leaves[leaf]):
            continue
        h = leaves[leaf].copy()
        total, base, k = 0.0, running[leaf], horizon * n
        for step in range(steps):
            if best < np.inf and base + cost_to_go_bound(h, cost, c) > best + 1e-9 * max(1.0, abs(best)):
                pruned += 1
                break
            mode_cost = cost[int(h[MODE])]
            total += mode_cost
            base = base + mode_cost
            if baseline == RULE:
                mode = rule_mode(h, k, vehicles, c, transitions, True, policy)
            else:
                mode = gap_mode(h, k, vehicles, c, transitions, policy)
            unsafe = mode == QLC and qlc_blocked(k, h[X], vehicles, c[D_SAFE])
            switch(h, mode, lw, c[T_QLC])
            settled = advance(h, n, c[DT], acc, lw, xs, lats)
            if unsafe or violated(k, xs, lats, settled, vehicles, c):
                break
            if at_goal(h):
                values[leaf], goal_at[leaf] = running[leaf] + total, float(horizon + step + 1)
                best = min(best, values[leaf])
                break
            k += n
    return values, goal_at, pruned


@njit(cache=True)
def safe_stops(leaves, horizon, steps, vehicles, c, acc):
    """Which leaves can brake to a standstill in a lane (abandoning a lane change in progress)
    keeping C1 and C3 within ``steps`` decisions (HMDPMPCAgent._safe_stop), ``(L,)``."""
    n, lw = int(c[SUBSTEPS]), c[LANE_WIDTH]
    safe = np.zeros(len(leaves), dtype=np.bool_)
    xs, lats = np.empty(n), np.empty(n)
    for leaf in range(len(leaves)):
        h, k = leaves[leaf].copy(), horizon * n
        for _ in range(steps):
            if h[1] <= 0.0 and settled_lane(h) >= 0 and int(h[MODE]) == BRAKING:
                safe[leaf] = True
                break
            switch(h, stop_mode(h), lw, c[T_QLC])
            settled = advance(h, n, c[DT], acc, lw, xs, lats)
            if violated(k, xs, lats, settled, vehicles, c):
                break
            k += n
    return safe
