"""The rule-based lane change of the paper's comparison (Zhang et al. 2022), with the minimum
safety spacing (MSS) of Jula, Kosmatopoulos & Ioannou (IEEE TVT 2000).

If the MSS to Og, Ob and Or hold for a lane change of duration t_qlc, Initiate and never reverse;
else Wait (brake) if the ego can stop d_safe behind Or; else Speed up. The same function,
:func:`rule_mode` (compiled, on one hypothesis of :mod:`agents.planning.ego_kernels`), is the
HMDP-MPC planner's baseline policy π̄ in its rollouts.
"""

from __future__ import annotations

import time
from typing import NamedTuple

import gymnasium as gym
import numpy as np
from numba import njit

from agents.base import Agent
from agents.planning.abstract_model import SearchModel, parameters_from_config
from agents.planning.ego_kernels import EGO_STATE, at_target, complete, ego_row, lat, settle
from agents.planning.prediction import OthersPrediction, PredictionTables, nearest, within
from hmdp_gym.hmdp import Mode
from hmdp_gym.models import quintic
from hmdp_gym.observation import decode

QUINTIC_PROGRESS = np.linspace(0.0, 1.0, 2001)
"""Fractions of a lane change's duration, ``(2001,)``: where the quintic is sampled."""
QUINTIC_FRACTION = np.array([quintic(s) for s in QUINTIC_PROGRESS.tolist()])
"""The fraction of the lateral distance covered at each :data:`QUINTIC_PROGRESS` ``(2001,)``;
interpolating progress over it inverts the quintic."""


class RulePolicy(NamedTuple):
    """What :func:`rule_mode` takes as ``policy`` (:func:`rule_policy`)."""

    quintic_fraction: np.ndarray
    """:data:`QUINTIC_FRACTION`."""
    quintic_progress: np.ndarray
    """:data:`QUINTIC_PROGRESS`."""
    respect_d_safe: bool
    """Also wait while a target-lane vehicle is within d_safe (the HMDP's own QLC constraint,
    C2), which the planner's baseline needs so that its rollouts stay feasible."""


@njit(cache=True)
def mss(dv, da, t0, t1):
    """Minimum safety spacing: max over t in [t0, t1] of dv·t + da·t²/2, at least 0 [m]."""
    best = max(dv * t0 + 0.5 * da * (t0 * t0), dv * t1 + 0.5 * da * (t1 * t1))
    vertex = -dv / da if da < 0.0 else t0
    if vertex > t0 and vertex < t1:
        best = max(best, dv * vertex + 0.5 * da * (vertex * vertex))
    return max(best, 0.0)


@njit(cache=True, inline="always")
def crossing_time(start_lat, model, policy):
    """t_c: time into a QLC from ``start_lat`` [m] when the ego's corner crosses the lane line [s]."""
    line = 0.5 * (model.lane_width - model.vehicle_width)
    span = max(model.lane_width - start_lat, 1e-9)
    fraction = min(max((line - start_lat) / span, 0.0), 1.0)
    duration = model.t_qlc * span / model.lane_width
    return interpolate(fraction, policy.quintic_fraction, policy.quintic_progress) * duration


@njit(cache=True)
def interpolate(x, xp, fp):
    """``np.interp(x, xp, fp)`` for one number x, to the bit, without the arrays numba's
    ``np.interp`` allocates: xp ``(n,)`` increasing, n >= 2."""
    n = len(xp)
    if np.isnan(x):
        return x
    if x > xp[n - 1]:
        return fp[n - 1]
    if x < xp[0]:
        return fp[0]
    low, high = 0, n  # bisection for the last j with xp[j] <= x
    while low < high:
        middle = low + ((high - low) >> 1)
        if x >= xp[middle]:
            low = middle + 1
        else:
            high = middle
    j = low - 1
    if j == n - 1 or xp[j] == x:
        return fp[j]
    slope = (fp[j + 1] - fp[j]) / (xp[j + 1] - xp[j])
    value = slope * (x - xp[j]) + fp[j]
    if np.isnan(value):  # as numpy: try the other side, then the flat value
        value = slope * (x - xp[j + 1]) + fp[j + 1]
        if np.isnan(value) and fp[j] == fp[j + 1]:
            value = fp[j]
    return value


@njit(cache=True, inline="always")
def rule_mode(h, k, others, model, policy):
    """The rule's mode for hypothesis h at grid index k (settles h).

    :param others: :class:`agents.planning.prediction.PredictionTables`
    :param model: :class:`agents.planning.abstract_model.SearchModel`
    :param policy: :class:`RulePolicy`
    """
    low_speed, high_speed = others.low_speed, others.high_speed
    low_acceleration, high_acceleration = others.low_acceleration, others.high_acceleration
    mode = h.mode
    y = lat(h, model.lane_width)
    settle(h, model.lane_width)
    target = at_target(h)
    result = Mode.CRUISE if complete(h) else mode
    if target or mode == Mode.QLC:
        return Mode.CRUISE if target else result
    x, v = h.x, h.speed
    duration = model.t_qlc * max(model.lane_width - y, 0.0) / model.lane_width
    t_c = crossing_time(y, model, policy)
    t_end = max(duration, t_c)
    ok = True
    j, gap = nearest(k, x, 1, True, others)  # Og: the ego follows it over the change window
    if j >= 0:
        ok &= not np.isfinite(gap) or gap >= mss(v - low_speed[j, k], -low_acceleration[j], t_c, t_end)
        j, gap = nearest(k, x, 1, False, others)  # Ob: follows the ego
        ok &= not np.isfinite(gap) or gap >= mss(high_speed[j, k] - v, high_acceleration[j], t_c, t_end)
    lead, gap_or, v_or, a_or = False, 0.0, 0.0, 0.0
    j, gap = nearest(k, x, 0, True, others)  # Or: the ego follows it until its corner crosses
    if j >= 0:
        lead, gap_or, v_or, a_or = True, gap, low_speed[j, k], low_acceleration[j]
        ok &= not np.isfinite(gap) or gap >= mss(v - v_or, -a_or, 0.0, t_c)
    if policy.respect_d_safe and within(k, x, 1, model.d_safe, others):
        ok = False
    if ok and model.transitions[mode, Mode.QLC]:
        return Mode.QLC
    if mode == Mode.RETURN:
        return result
    return Mode.BRAKING if can_stop(v, lead, gap_or, v_or, a_or, model) else Mode.ACCELERATION


@njit(cache=True)
def rule_mode_entry(ego, k, others, model, policy):
    """:func:`rule_mode` as Python calls it (:mod:`agents.planning.search_kernels`):
    for ``ego[0]``, with the fields of a PredictionTables, a SearchModel and a :class:`RulePolicy`."""
    return rule_mode(ego[0], k, PredictionTables(*others), SearchModel(*model), RulePolicy(*policy))


@njit(cache=True, inline="always")
def can_stop(v, lead, gap_or, v_or, a_j, model):
    """The ego (speed v [m/s]) can brake to a stop d_safe behind Or (gap [m], speed [m/s] and
    acceleration [m/s²]; True if there is none)."""
    if not lead:
        return True
    de = model.de
    a_or = min(a_j, 0.0)
    t_stop = v / -de
    if a_or < 0.0:
        travel = min(v_or * t_stop + 0.5 * a_or * (t_stop * t_stop), (v_or * v_or) / max(-2.0 * a_or, 1e-9))
    else:
        travel = v_or * t_stop
    return gap_or + max(travel, 0.0) - (v * v) / (-2.0 * de) >= model.d_safe


class RuleBasedAgent(Agent):
    """Zhang's rule with Jula's MSS, deciding from the observation.

    :param env: the env (static config only)
    :param t_qlc: lane-change duration the rule plans with [s] (default: the env's)
    :param d_safe: safety distance for the Wait rule [m] (default: the env's)
    """

    name = "rule-based"

    def __init__(self, env: gym.Env, t_qlc: float | None = None, d_safe: float | None = None) -> None:
        super().__init__(env)
        overrides = {key: value for key, value in (("t_qlc", t_qlc), ("d_safe", d_safe)) if value is not None}
        self.params = parameters_from_config(self.config, **overrides)
        self._model = tuple(self.params.search_model())  # the fields rule_mode_entry takes
        self._policy = tuple(rule_policy(respect_d_safe=False))
        self._ego = np.empty(1, dtype=EGO_STATE)  # the ego, rewritten at each decision

    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        start = time.perf_counter()
        scene = decode(self.checked(obs))
        ego = ego_row(scene, self.params, self._ego)
        others = OthersPrediction(scene, self.params, steps=0).tables()
        mode = int(rule_mode_entry(ego, 0, tuple(others), self._model, self._policy))
        self.diagnostics = {"decision_time_s": time.perf_counter() - start, "mode": Mode(mode).label}
        return mode


def rule_policy(respect_d_safe: bool) -> RulePolicy:
    """The rule as :func:`rule_mode` takes it; ``respect_d_safe`` as :class:`RulePolicy`'s."""
    return RulePolicy(QUINTIC_FRACTION, QUINTIC_PROGRESS, bool(respect_d_safe))
