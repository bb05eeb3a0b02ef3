"""Compiled (numba) expansion of ``hmdp-mpc-safe``: the mode sequences f allows whose every period
leaves a verified fallback (:mod:`agents.planning.hmdp_mpc_safe` documents it).

Each plan is followed twice: on the nominal model (its cost and the nominal constraints, as the
paper planner's expansion, :func:`agents.planning.search_kernels.expand`) and as the low level
executes it with the vehicles ahead at their worst (the history the fail-safe check of each node
continues, :func:`agents.planning.fail_safe_kernels.check_node`). Arguments as in those modules.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from agents.planning.abstract_model import SearchModel
from agents.planning.ego_kernels import EGO_STATE, advance, allowed, at_goal, lat, switch
from agents.planning.fail_safe_kernels import CheckParameters, check_node
from agents.planning.fallback import LowLevelModel
from agents.planning.fallback_kernels import drive_period
from agents.planning.gap_acceptance import comfortable
from agents.planning.prediction import PredictionTables
from agents.planning.safety import WorstCaseTables
from agents.planning.search_kernels import stage_cost, violated
from hmdp_gym.hmdp import N_MODES, Mode


@njit(cache=True)
def _buffers(size, horizon, steps, periods):
    """Room for ``size`` children of a level: their hypotheses (nominal, executed), sequences
    ``(size, horizon)``, running costs, goal steps, histories x and lat ``(size, steps)``, fallback
    modes ``(size, periods)`` and counts, whether finishable, whether easy."""
    hypotheses, executed = np.empty(size, dtype=EGO_STATE), np.empty(size, dtype=EGO_STATE)
    sequences = np.empty((size, horizon), dtype=np.int64)
    history_x, history_lat = np.empty((size, steps)), np.empty((size, steps))
    fallbacks, counts = np.empty((size, periods), dtype=np.int64), np.empty(size, dtype=np.int64)
    finishable, easy = np.empty(size, dtype=np.bool_), np.empty(size, dtype=np.bool_)
    return (hypotheses, executed, sequences, np.empty(size), np.empty(size), history_x, history_lat,
            fallbacks, counts, finishable, easy)  # fmt: skip


@njit(cache=True)
def expand_safe(root, horizon, handover, others, model, worst, check, driver):
    """The safe leaves after the horizon from ``root``, in the order of expansion (parent-major,
    modes ascending).

    ``handover``: after the goal the env decides (the post-goal window, or the episode's end), so a
    plan that reached it only cruises on and needs no fallback. Returns the leaves ``(L,)``
    :data:`EGO_STATE`, their sequences ``(L, N)``, running costs and first goal steps ``(L,)``, the
    fallback's modes verified after each leaf's first period ``(L, P)`` and their counts ``(L,)``,
    whether the lane change in progress may be finished (else abandoned: its J̄ is not the
    baseline's) and whether the plan never needs emergency braking nominally ``(L,)``.
    """
    n, lw = model.substeps, model.lane_width
    periods = check.grid_steps // n + 2
    lat0 = lat(root, lw)
    level, executed = np.empty(1, dtype=EGO_STATE), np.empty(1, dtype=EGO_STATE)
    level[0], executed[0] = root, root
    sequences = np.zeros((1, horizon), dtype=np.int64)
    running = np.array([stage_cost(root, model)])
    goal = np.array([0.0 if at_goal(root) else np.inf])
    history_x, history_lat = np.zeros((1, horizon * n)), np.zeros((1, horizon * n))
    fallbacks, counts = np.zeros((1, periods), dtype=np.int64), np.zeros(1, dtype=np.int64)
    viable, easy = np.ones(1, dtype=np.bool_), np.ones(1, dtype=np.bool_)
    mask = np.zeros(N_MODES, dtype=np.bool_)
    xs, lats, xs_w, lats_w = np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for i in range(horizon):
        k, size = i * n, N_MODES * len(level)
        (children, child_executed, child_sequences, child_running, child_goal, child_x, child_lat,
         child_fallbacks, child_counts, child_viable, child_easy) = _buffers(size, horizon, horizon * n, periods)  # fmt: skip
        count = 0
        for parent in range(len(level)):
            allowed(level[parent], model.transitions, model.recover_guarded, lw, mask)
            handed = handover and np.isfinite(goal[parent])
            if handed:
                mask[:] = False
                mask[Mode.CRUISE] = True
            for mode in range(N_MODES):
                if not mask[mode]:
                    continue
                children[count] = level[parent]
                h = children[count]
                starting = mode == Mode.QLC and h.mode != Mode.QLC
                switch(h, mode, lw, model.t_qlc)
                settled = advance(h, n, model.dt, model.acceleration, lw, xs, lats)
                if violated(k, xs, lats, settled, others, model):
                    continue
                child_executed[count] = executed[parent]
                e = child_executed[count]
                switch(e, mode, lw, model.t_qlc)
                drive_period(e, k, n, worst, driver, xs_w, lats_w)
                hx, hl = child_x[count], child_lat[count]
                hx[:k], hl[:k] = history_x[parent, :k], history_lat[parent, :k]
                hx[k : k + n], hl[k : k + n] = xs_w, lats_w
                safe, finishable, found = check_node(e, k + n, hx, hl, lat0, starting, worst, check, driver,
                                                     child_fallbacks[count])  # fmt: skip
                if not (safe or handed):
                    continue
                if i == 0:
                    child_counts[count] = found
                else:
                    child_fallbacks[count], child_counts[count] = fallbacks[parent], counts[parent]
                child_viable[count] = finishable
                child_easy[count] = easy[parent] and comfortable(h, k + n, others, model)
                child_sequences[count] = sequences[parent]
                child_sequences[count, i] = mode
                child_goal[count] = i + 1.0 if np.isinf(goal[parent]) and at_goal(h) else goal[parent]
                child_running[count] = running[parent]
                if i + 1 < horizon:
                    child_running[count] = running[parent] + stage_cost(h, model)
                count += 1
        level, executed, sequences = children[:count], child_executed[:count], child_sequences[:count]
        running, goal = child_running[:count], child_goal[:count]
        history_x, history_lat = child_x[:count], child_lat[:count]
        fallbacks, counts = child_fallbacks[:count], child_counts[:count]
        viable, easy = child_viable[:count], child_easy[:count]
        if count == 0:
            break
    return level, sequences, running, goal, fallbacks, counts, viable, easy


@njit(cache=True)
def expand_safe_entry(ego, horizon, handover, others, model, worst, check, driver):
    """:func:`expand_safe` as Python calls it (:mod:`agents.planning.search_kernels`):
    from ``ego[0]``, with the fields of a PredictionTables, a SearchModel, a
    :class:`~agents.planning.safety.WorstCaseTables`, a
    :class:`~agents.planning.fail_safe_kernels.CheckParameters` and a
    :class:`~agents.planning.fallback.LowLevelModel`."""
    tables, search = PredictionTables(*others), SearchModel(*model)
    bounds, parameters, low_level = WorstCaseTables(*worst), CheckParameters(*check), LowLevelModel(*driver)
    return expand_safe(ego[0], horizon, handover, tables, search, bounds, parameters, low_level)
