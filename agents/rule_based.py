"""The rule-based lane change of the paper's comparison (Zhang et al. 2022), with the minimum
safety spacing (MSS) of Jula, Kosmatopoulos & Ioannou (IEEE TVT 2000).

If the MSS to Og, Ob and Or hold for a lane change of duration t_qlc, Initiate and never reverse;
else Wait (brake) if the ego can stop d_safe behind Or; else Speed up. The same function,
:func:`baseline_modes`, is the HMDP-MPC planner's baseline policy π̄ (batched over hypotheses).
"""

from __future__ import annotations

import time

import gymnasium as gym
import numpy as np

from agents.abstract_model import EgoBatch, ModelParameters, OthersPrediction, parameters_from_config
from agents.base import Agent
from hmdp_gym.ego import quintic
from hmdp_gym.hmdp import Mode
from hmdp_gym.observation import decode

LENGTH = 5.0  # vehicle length [m]
_S = np.linspace(0.0, 1.0, 2001)
_Q = quintic(_S)


def crossing_time(start_lat: np.ndarray, p: ModelParameters) -> np.ndarray:
    """t_c: time into a QLC from ``start_lat`` when the ego's corner crosses the lane line [s]."""
    line = 0.5 * (p.lane_width - p.vehicle_width)  # centre offset at which the corner touches it
    span = np.maximum(p.lane_width - start_lat, 1e-9)
    fraction = np.clip((line - start_lat) / span, 0.0, 1.0)
    duration = p.t_qlc * span / p.lane_width
    return np.interp(fraction, _Q, _S) * duration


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


def _nearest(dx: np.ndarray, in_lane: np.ndarray, ahead: bool) -> tuple[np.ndarray, np.ndarray]:
    """Index and presence of the nearest vehicle ahead/behind per row; dx ``(B, n)``."""
    side = (dx >= 0.0) if ahead else (dx < 0.0)
    candidates = in_lane[None, :] & side
    key = np.where(candidates, np.abs(dx), np.inf)
    index = np.argmin(key, axis=1)
    return index, candidates.any(axis=1)


def baseline_modes(
    ego: EgoBatch, k: int, others: OthersPrediction, p: ModelParameters, respect_d_safe: bool
) -> np.ndarray:
    """π̄: the rule-based mode for each hypothesis at grid index k, shape ``(B,)``.

    ``respect_d_safe`` also waits while a target-lane vehicle is within d_safe (the HMDP's own
    QLC constraint), which the planner's baseline needs so that its rollouts stay feasible.
    """
    b = len(ego)
    rows = np.arange(b)
    mode = ego.mode
    lat = ego.lat()
    allowed = ego.allowed(p)
    # Positions and speeds: leaders at their lowest, followers at their highest prediction.
    dx_low = others.low[k][None, :] - ego.x[:, None]
    dx_high = others.high[k][None, :] - ego.x[:, None]
    duration = p.t_qlc * np.maximum(p.lane_width - lat, 0.0) / p.lane_width
    t_c = crossing_time(lat, p)
    ok = np.ones(b, dtype=bool)
    zero = np.zeros(b)
    for lane, ahead, window in ((1, True, "change"), (1, False, "change"), (0, True, "before")):
        dx = dx_low if ahead else dx_high
        j, present = _nearest(dx, others.lane == lane, ahead)
        if not present.any():
            continue
        v_j = (others.v_low if ahead else others.v_high)[k][j]
        a_j = (others.a_low if ahead else others.a_high)[j] if others.n else zero
        gap = np.abs(dx[rows, j]) - LENGTH
        if ahead:  # ego follows j
            dv, da = ego.v - v_j, -a_j
        else:  # j follows the ego
            dv, da = v_j - ego.v, a_j
        t0, t1 = (t_c, np.maximum(duration, t_c)) if window == "change" else (zero, t_c)
        ok &= ~present | (gap >= mss(dv, da, t0, t1))
    if respect_d_safe and others.n and (others.lane == 1).any():
        dist = others.distance(k, ego.x)[:, others.lane == 1] - LENGTH
        ok &= ~(dist <= p.d_safe).any(axis=1)
    initiate = ok & allowed[:, Mode.QLC]
    # Wait if the ego can stop d_safe behind Or, else speed up.
    j, present = _nearest(dx_low, others.lane == 0, ahead=True)
    if others.n:
        gap_or = np.where(present, np.abs(dx_low[rows, j]) - LENGTH, np.inf)
        v_or = others.v_low[k][j]
        a_or = np.minimum(others.a_low[j], 0.0)
        t_stop = ego.v / -p.de
        or_travel = np.where(a_or < 0.0, np.minimum(v_or * t_stop + 0.5 * a_or * t_stop**2, v_or**2 / np.maximum(-2 * a_or, 1e-9)), v_or * t_stop)
        can_stop = gap_or + np.maximum(or_travel, 0.0) - ego.v**2 / (-2.0 * p.de) >= p.d_safe
    else:
        can_stop = np.ones(b, dtype=bool)
    longitudinal = np.where(can_stop, Mode.BRAKING, Mode.ACCELERATION)
    at_target = ego.at_target(p)
    complete = ego.lateral_complete()
    return np.select(
        [
            at_target,  # lane change done: cruise (the goal)
            mode == Mode.QLC,  # never reverse: hold the change, then recover
            (mode == Mode.RETURN) & initiate,
            mode == Mode.RETURN,  # carry the return through, then recover
            initiate,
        ],
        [
            np.full(b, Mode.CRUISE),
            np.where(complete, Mode.CRUISE, Mode.QLC),
            np.full(b, Mode.QLC),
            np.where(complete, Mode.CRUISE, Mode.RETURN),
            np.full(b, Mode.QLC),
        ],
        default=longitudinal,
    ).astype(np.int64)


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
