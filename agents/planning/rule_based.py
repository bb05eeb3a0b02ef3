"""The rule-based lane change of the paper's comparison (Zhang et al. 2022), with the minimum
safety spacing (MSS) of Jula, Kosmatopoulos & Ioannou (IEEE TVT 2000).

If the MSS to Og, Ob and Or hold for a lane change of duration t_qlc, Initiate and never reverse;
else Wait (brake) if the ego can stop d_safe behind Or; else Speed up. The same function,
:func:`baseline_modes`, is the HMDP-MPC planner's baseline policy π̄ (batched over hypotheses).
"""

from __future__ import annotations

import functools
import time

import gymnasium as gym
import numpy as np

from agents.base import Agent
from agents.planning.abstract_model import (
    ACCELERATION,
    ALLOWED,
    BRAKING,
    CRUISE,
    QLC,
    RETURN,
    EgoBatch,
    ModelParameters,
    indices,
    parameters_from_config,
)
from agents.planning.prediction import OthersPrediction, at_step
from hmdp_gym.ego import quintic
from hmdp_gym.hmdp import Mode
from hmdp_gym.observation import decode

_S = np.linspace(0.0, 1.0, 2001)
_Q = quintic(_S)


def crossing_time(start_lat: np.ndarray, p: ModelParameters) -> np.ndarray:
    """t_c: time into a QLC from ``start_lat`` when the ego's corner crosses the lane line [s]."""
    line = 0.5 * (p.lane_width - p.vehicle_width)  # centre offset at which the corner touches it
    span = np.maximum(p.lane_width - start_lat, 1e-9)
    fraction = np.minimum(np.maximum((line - start_lat) / span, 0.0), 1.0)
    duration = p.t_qlc * span / p.lane_width
    return np.interp(fraction, _Q, _S) * duration


@functools.lru_cache(maxsize=8)
def _centre_windows(p: ModelParameters) -> tuple[float, float]:
    """(t_c, max(duration, t_c)) of a QLC from the right lane's centre [s]."""
    lat = np.zeros(1)
    duration = p.t_qlc * np.maximum(p.lane_width - lat, 0.0) / p.lane_width
    t_c = crossing_time(lat, p)
    return float(t_c[0]), float(np.maximum(duration, t_c)[0])


def mss(dv: np.ndarray, da: np.ndarray, t0: np.ndarray, t1: np.ndarray) -> np.ndarray:
    """Minimum safety spacing: max over t in [t0, t1] of dv·t + da·t²/2, at least 0 [m].

    :param dv: follower speed minus leader speed [m/s]
    :param da: follower acceleration minus leader acceleration [m/s²]
    """

    def displacement(t):
        return dv * t + 0.5 * da * t**2

    best = np.maximum(displacement(t0), displacement(t1))
    with np.errstate(divide="ignore", invalid="ignore"):
        vertex = np.where(da < 0.0, -dv / da, t0)
    inside = (vertex > t0) & (vertex < t1)
    best = np.where(inside, np.maximum(best, displacement(np.where(inside, vertex, t0))), best)
    return np.maximum(best, 0.0)


def baseline_modes(
    ego: EgoBatch, k: int, others: OthersPrediction, p: ModelParameters, respect_d_safe: bool
) -> np.ndarray:
    """π̄: the rule-based mode for each hypothesis at grid index k, shape ``(B,)``.

    ``k`` is an int, or one grid index per hypothesis ``(B,)``.

    ``respect_d_safe`` also waits while a target-lane vehicle is within d_safe (the HMDP's own
    QLC constraint), which the planner's baseline needs so that its rollouts stay feasible.
    """
    mode = ego.mode
    lat = ego.lat()
    ego.settle(p)
    at_target = ego.at_target(p)
    # Lane change done: cruise (the goal); QLC is never reversed and a Return is carried through,
    # both recovering once complete.
    result = np.where(ego.lateral_complete(), CRUISE, mode)
    need = ~at_target & (mode != QLC)  # may initiate: Return, or a longitudinal mode
    if np.count_nonzero(need):
        if np.count_nonzero(need) == len(need):
            rows, x, v, m, lat_rows = slice(None), ego.x, ego.v, mode, lat
        else:
            rows = indices(need)
            x, v, m, lat_rows = ego.x.take(rows), ego.v.take(rows), mode.take(rows), lat.take(rows)
            k = k if np.ndim(k) == 0 else k.take(rows)
        initiate, lead = _initiate(x, v, lat_rows, k, others, p, respect_d_safe)
        initiate &= ALLOWED[m, QLC]
        longitudinal = ~initiate & (m != RETURN)
        choice = np.where(initiate, QLC, result[rows])
        if np.count_nonzero(longitudinal):
            # Wait if the ego can stop d_safe behind Or, else speed up.
            stop = _can_stop(v, lead, p)
            choice = np.where(longitudinal, np.where(stop, BRAKING, ACCELERATION), choice)
        result[rows] = choice
    return np.where(at_target, CRUISE, result).astype(np.int64)


def _nearest(view, k, x: np.ndarray, ahead: bool):
    """The nearest vehicle of a lane ahead of (low bound >= x) or behind (high bound < x) each
    ego position x ``(B,)``: (index into the lane (B,), bumper-to-bumper gap [m] (B,), inf where
    there is none)."""
    if ahead:
        dx = at_step(view.low, k) - x[None, :]
        key = np.where(dx >= 0.0, dx, np.inf)
    else:
        dx = at_step(view.high, k) - x[None, :]
        key = np.where(dx < 0.0, -dx, np.inf)
    j = np.argmin(key, axis=0)
    return j, np.minimum.reduce(key, axis=0) - view.reach[j]


def _initiate(x, v, lat, k, others: OthersPrediction, p: ModelParameters, respect_d_safe: bool):
    """Whether the MSS to Og, Ob and Or (and with ``respect_d_safe`` the QLC constraint) allow a
    lane change now, ``(B,)``; also (bumper gap, speed, acceleration) of Or for the Wait rule."""
    if np.count_nonzero(lat):
        duration = p.t_qlc * np.maximum(p.lane_width - lat, 0.0) / p.lane_width
        t_c = crossing_time(lat, p)
        t_end = np.maximum(duration, t_c)
    else:  # all in the right lane's centre, the common case: the windows are constants
        t_c0, t_end0 = _centre_windows(p)
        t_c, t_end = np.full(len(x), t_c0), np.full(len(x), t_end0)
    left, right = others.lane_view(1), others.lane_view(0)
    dv, da, t0, t1, gaps = [], [], [], [], []
    if left.m:  # Og: the ego follows it over the change window
        j, gap_j = _nearest(left, k, x, ahead=True)
        a_j = left.a_low[j]
        dv.append(v - left.v_low[j, k]), da.append(-a_j), t0.append(t_c), t1.append(t_end), gaps.append(gap_j)
        j, gap_j = _nearest(left, k, x, ahead=False)  # Ob: follows the ego
        a_j = left.a_high[j]
        dv.append(left.v_high[j, k] - v), da.append(a_j), t0.append(t_c), t1.append(t_end), gaps.append(gap_j)
    lead = None
    if right.m:  # Or: the ego follows it until its corner crosses the line
        j, gap_j = _nearest(right, k, x, ahead=True)
        a_j = right.a_low[j]
        v_j = right.v_low[j, k]
        dv.append(v - v_j), da.append(-a_j), t0.append(np.zeros_like(t_c)), t1.append(t_c), gaps.append(gap_j)
        lead = (gap_j, v_j, a_j)
    ok = np.ones(len(x), dtype=bool)
    if gaps:
        with np.errstate(invalid="ignore"):
            gap = np.array(gaps)  # inf where there is no such vehicle
            spacing = mss(np.array(dv), np.array(da), np.array(t0), np.array(t1))
            ok = np.logical_and.reduce(~np.isfinite(gap) | (gap >= spacing), axis=0)
    if respect_d_safe and left.m:
        ok &= ~np.logical_or.reduce(left.distance(k, x) - left.reach[:, None] <= p.d_safe, axis=0)
    return ok, lead


def _can_stop(v: np.ndarray, lead, p: ModelParameters) -> np.ndarray:
    """Whether the ego can brake to a stop d_safe behind Or (True if there is no Or), ``(B,)``."""
    if lead is None:
        return np.ones(len(v), dtype=bool)
    gap_or, v_or, a_j = lead
    a_or = np.minimum(a_j, 0.0)
    t_stop = v / -p.de
    with np.errstate(divide="ignore", invalid="ignore"):
        or_travel = np.where(
            a_or < 0.0,
            np.minimum(v_or * t_stop + 0.5 * a_or * t_stop**2, v_or**2 / np.maximum(-2 * a_or, 1e-9)),
            v_or * t_stop,
        )
    return gap_or + np.maximum(or_travel, 0.0) - v**2 / (-2.0 * p.de) >= p.d_safe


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

    def act(self, obs: np.ndarray, info: dict | None = None) -> int:
        start = time.perf_counter()
        scene = decode(obs)
        ego = EgoBatch.from_scene(scene, self.params)
        others = OthersPrediction(scene, self.params, steps=0)
        mode = int(baseline_modes(ego, 0, others, self.params, respect_d_safe=False)[0])
        self.diagnostics = {"decision_time_s": time.perf_counter() - start, "mode": Mode(mode).label}
        return mode
