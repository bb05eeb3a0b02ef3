"""Compiled (numba) search of the HMDP planners: the expansion of the mode sequences f allows, the
baseline rollouts that give J̄ with branch and bound, the safe stop and the clearance ranking of
the last resort. :mod:`agents.planning.hmdp_mpc` documents what they compute; here each hypothesis
(an :data:`agents.planning.ego_kernels.EGO_STATE` record) is stepped on its own against the
vehicles' :class:`agents.planning.prediction.PredictionTables` (``others``), with the abstract
models' :class:`agents.planning.abstract_model.SearchModel` (``model``).

Python calls the kernels through entries (``*_entry``, here and in the other kernel modules):
numba's dispatcher types a NamedTuple or a record argument in Python, field by field (about 0.5
µs plus 0.15 µs a field, per call), but plain tuples, arrays and numbers in C. An entry takes the
ego as a ``(1,)`` :data:`EGO_STATE` array (:func:`agents.planning.ego_kernels.ego_row`) and each
named structure as the plain tuple of its fields (``tuple(model)``), names them again in compiled
code and calls its kernel.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numba.extending import overload

from agents.planning.abstract_model import SearchModel
from agents.planning.ego_kernels import (
    EGO_STATE,
    advance,
    allowed,
    at_goal,
    lat,
    settled_lane,
    stop_mode,
    switch,
)
from agents.planning.gap_acceptance import GapAcceptancePolicy, gap_mode
from agents.planning.prediction import PredictionTables
from agents.planning.rule_based import RulePolicy, rule_mode
from hmdp_gym.hmdp import N_MODES, Mode


@njit(cache=True)
def qlc_blocked(k, x, others, d_safe):
    """C2 at grid index k: a target-lane vehicle within d_safe [m] (bumper to bumper) of x [m]
    forbids s(i+1) = QLC."""
    low, high, lanes, reach = others.low, others.high, others.lane, others.reach
    for j in range(len(lanes)):
        if lanes[j] == 1 and max(max(low[j, k] - x, x - high[j, k]), 0.0) - reach[j] <= d_safe:
            return True
    return False


@njit(cache=True)
def violated(k0, xs, lats, settled, others, model):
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
    low, high, lanes, ahead, reach = others.low, others.high, others.lane, others.ahead, others.reach
    half, line = 0.5 * model.vehicle_width, 0.5 * model.lane_width
    for s in range(len(xs)):
        k, x, y = k0 + 1 + s, xs[s], lats[s]
        in_right, in_left = y - half < line, y + half > line
        for j in range(len(lanes)):
            overlapped = in_right if lanes[j] == 0 else in_left
            if overlapped and not (not ahead[j] and lanes[j] == settled):
                if max(max(low[j, k] - x, x - high[j, k]), 0.0) - reach[j] < model.collision_margin:
                    return True
            if lanes[j] == 0 and ahead[j] and y < line and high[j, k] >= x:
                if low[j, k] - x - reach[j] < model.d_safe:
                    return True
    return False


@njit(cache=True)
def clearance(k0, xs, lats, settled, others, model):
    """Smallest signed bumper gap [m] to a vehicle C3 watches over sub-steps k0+1 .. k0+len(xs),
    signed by the side the vehicle was on at the decision: driving into (or through) a vehicle
    ahead makes it ever more negative, so deeper collisions rank worse."""
    low, high, lanes, ahead, reach = others.low, others.high, others.lane, others.ahead, others.reach
    half, line = 0.5 * model.vehicle_width, 0.5 * model.lane_width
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
def stage_cost(h, model):
    """The cost J of h's period: c1 at the goal, else its mode's."""
    return model.goal_cost if at_goal(h) else model.cost[h.mode]


@njit(cache=True)
def expand(root, horizon, prune, others, model):
    """The mode sequences f allows over the horizon from ``root`` (an :data:`EGO_STATE` record);
    with ``prune``, only those that keep C1-C3, in the order of expansion (parent-major, modes
    ascending).

    Returns the leaves ``(L,)`` :data:`EGO_STATE`, their sequences ``(L, N)``, running costs
    Σ_{i<N} J(s(i)) and first goal steps (inf if none) ``(L,)``; without ``prune`` also the first
    period with a predicted collision (inf if none) and the smallest clearance [m] ``(L,)``.
    """
    n, lw = model.substeps, model.lane_width
    level = np.empty(1, dtype=EGO_STATE)
    level[0] = root
    sequences = np.zeros((1, horizon), dtype=np.int64)
    running = np.array([stage_cost(root, model)])
    goal = np.array([0.0 if at_goal(root) else np.inf])
    first_bad, clear = np.full(1, np.inf), np.full(1, np.inf)
    mask = np.zeros(N_MODES, dtype=np.bool_)
    xs, lats = np.empty(n), np.empty(n)
    for i in range(horizon):
        k, size = i * n, N_MODES * len(level)
        children = np.empty(size, dtype=EGO_STATE)
        child_sequences = np.empty((size, horizon), dtype=np.int64)
        child_running, child_goal = np.empty(size), np.empty(size)
        child_bad, child_clear = np.empty(size), np.empty(size)
        count = 0
        for parent in range(len(level)):
            allowed(level[parent], model.transitions, model.recover_guarded, lw, mask)
            if prune and mask[Mode.QLC] and qlc_blocked(k, level[parent].x, others, model.d_safe):
                mask[Mode.QLC] = False
            for mode in range(N_MODES):
                if not mask[mode]:
                    continue
                children[count] = level[parent]
                h = children[count]
                switch(h, mode, lw, model.t_qlc)
                settled = advance(h, n, model.dt, model.acceleration, lw, xs, lats)
                if prune:
                    if violated(k, xs, lats, settled, others, model):
                        continue
                else:
                    period = clearance(k, xs, lats, settled, others, model)
                    child_clear[count] = min(clear[parent], period)
                    touching = np.isinf(first_bad[parent]) and period < 0.0
                    child_bad[count] = float(i) if touching else first_bad[parent]
                child_sequences[count] = sequences[parent]
                child_sequences[count, i] = mode
                reached = np.isinf(goal[parent]) and at_goal(h)
                child_goal[count] = i + 1.0 if reached else goal[parent]
                child_running[count] = running[parent]
                if i + 1 < horizon:
                    child_running[count] = running[parent] + stage_cost(h, model)
                count += 1
        level, sequences = children[:count], child_sequences[:count]
        running, goal = child_running[:count], child_goal[:count]
        first_bad, clear = child_bad[:count], child_clear[:count]
        if count == 0:
            break
    return level, sequences, running, goal, first_bad, clear


@njit(cache=True)
def cost_to_go_bound(h, model):
    """Admissible lower bound on J̄ from h, this period's cost included."""
    mode = h.mode
    own, c3 = model.cost[mode], model.cost[Mode.QLC]
    if h.lane == 1:
        return own
    if mode == Mode.QLC and h.manoeuvring:
        remaining = h.duration - h.elapsed
    else:
        lw = model.lane_width
        remaining = model.t_qlc * abs(lw - lat(h, lw)) / lw
    periods = max(np.ceil(remaining / model.period - 1e-6), 0.0)
    return c3 * (periods + 1.0) if mode == Mode.QLC else own + c3 * periods


def baseline_mode(h, k, others, model, policy):
    """π̄'s mode for h at grid index k, by the type of ``policy``: a
    :class:`agents.planning.gap_acceptance.GapAcceptancePolicy` runs
    :func:`agents.planning.gap_acceptance.gap_mode`, a
    :class:`agents.planning.rule_based.RulePolicy` :func:`agents.planning.rule_based.rule_mode`
    (compiled code only). Both are inlined into the rollouts' loop with it: a call of a compiled
    function increfs and decrefs every array of its arguments (15 here) on entry and exit."""
    raise NotImplementedError("baseline_mode is compiled into the kernels that call it")


@overload(baseline_mode, inline="always")
def _baseline_mode(h, k, others, model, policy):
    if policy.instance_class is GapAcceptancePolicy:
        return lambda h, k, others, model, policy: gap_mode(h, k, others, model, policy)
    return lambda h, k, others, model, policy: rule_mode(h, k, others, model, policy)


@njit(cache=True)
def rollouts(leaves, running, horizon, steps, others, model, policy):
    """Value running + J̄ of each leaf ``(L,)`` by rolling out π̄ (:func:`baseline_mode` with
    ``policy``) until the goal, inf if unsafe, past ``steps`` decisions or pruned: a rollout stops
    once its cost so far plus :func:`cost_to_go_bound` exceeds the best value found (branch and
    bound, exact). Also the step of the goal ``(L,)`` and how many were pruned."""
    n, lw = model.substeps, model.lane_width
    count = len(leaves)
    values, goal_at = np.full(count, np.inf), np.full(count, np.inf)
    best, pruned = np.inf, 0
    for leaf in range(count):
        if at_goal(leaves[leaf]):
            values[leaf], goal_at[leaf] = running[leaf] + 0.0, float(horizon)
            best = min(best, running[leaf])
    xs, lats = np.empty(n), np.empty(n)
    store = np.empty(1, dtype=EGO_STATE)  # the hypothesis rolled out
    for leaf in range(count):
        if at_goal(leaves[leaf]):
            continue
        store[0] = leaves[leaf]
        h = store[0]
        total, base, k = 0.0, running[leaf], horizon * n
        for step in range(steps):
            if best < np.inf and base + cost_to_go_bound(h, model) > best + 1e-9 * max(1.0, abs(best)):
                pruned += 1
                break
            mode_cost = model.cost[h.mode]
            total += mode_cost
            base = base + mode_cost
            mode = baseline_mode(h, k, others, model, policy)
            unsafe = mode == Mode.QLC and qlc_blocked(k, h.x, others, model.d_safe)
            switch(h, mode, lw, model.t_qlc)
            settled = advance(h, n, model.dt, model.acceleration, lw, xs, lats)
            if unsafe or violated(k, xs, lats, settled, others, model):
                break
            if at_goal(h):
                values[leaf], goal_at[leaf] = running[leaf] + total, float(horizon + step + 1)
                best = min(best, values[leaf])
                break
            k += n
    return values, goal_at, pruned


@njit(cache=True)
def safe_stops(leaves, horizon, steps, others, model):
    """Which leaves can brake to a standstill in a lane (abandoning a lane change in progress)
    keeping C1 and C3 within ``steps`` decisions, ``(L,)``."""
    n, lw = model.substeps, model.lane_width
    safe = np.zeros(len(leaves), dtype=np.bool_)
    xs, lats = np.empty(n), np.empty(n)
    store = np.empty(1, dtype=EGO_STATE)  # the hypothesis braking
    for leaf in range(len(leaves)):
        store[0] = leaves[leaf]
        h, k = store[0], horizon * n
        for _ in range(steps):
            if h.speed <= 0.0 and settled_lane(h) >= 0 and h.mode == Mode.BRAKING:
                safe[leaf] = True
                break
            switch(h, stop_mode(h), lw, model.t_qlc)
            settled = advance(h, n, model.dt, model.acceleration, lw, xs, lats)
            if violated(k, xs, lats, settled, others, model):
                break
            k += n
    return safe


# ---------------------------------------------------------------------------- entries from Python


@njit(cache=True)
def expand_entry(ego, horizon, prune, others, model):
    """:func:`expand` from ``ego[0]``; ``others`` and ``model``: the fields of a
    :class:`~agents.planning.prediction.PredictionTables` and a
    :class:`~agents.planning.abstract_model.SearchModel`."""
    return expand(ego[0], horizon, prune, PredictionTables(*others), SearchModel(*model))


@njit(cache=True)
def rule_rollouts_entry(leaves, running, horizon, steps, others, model, policy):
    """:func:`rollouts` with the fields of a :class:`~agents.planning.rule_based.RulePolicy`
    (``others``, ``model`` as :func:`expand_entry`'s)."""
    tables, search = PredictionTables(*others), SearchModel(*model)
    return rollouts(leaves, running, horizon, steps, tables, search, RulePolicy(*policy))


@njit(cache=True)
def gap_rollouts_entry(leaves, running, horizon, steps, others, model, policy):
    """:func:`rollouts` with the fields of a
    :class:`~agents.planning.gap_acceptance.GapAcceptancePolicy`."""
    tables, search = PredictionTables(*others), SearchModel(*model)
    return rollouts(leaves, running, horizon, steps, tables, search, GapAcceptancePolicy(*policy))


@njit(cache=True)
def safe_stops_entry(leaves, horizon, steps, others, model):
    """:func:`safe_stops` (``others``, ``model`` as :func:`expand_entry`'s)."""
    return safe_stops(leaves, horizon, steps, PredictionTables(*others), SearchModel(*model))
