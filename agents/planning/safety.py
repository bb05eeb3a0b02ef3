"""The worst-case safety check of ``hmdp-mpc-safe`` (and of any agent that wants a shield).

Under the :class:`SafetyAssumptions`, every observed vehicle's position is bounded on the T_l
grid: :class:`WorstCase` holds, per vehicle, the lowest and highest position it can reach, and
for a vehicle behind the ego the highest position given that it reacts to the ego once the ego's
body is in its lane. :func:`agents.planning.fail_safe_kernels.clear_at` tells whether an ego
position keeps its distance to every vehicle in every lane it overlaps, whatever the vehicles do
within those bounds (:func:`agents.planning.fail_safe_kernels.check_node` for a whole node).

The assumptions (the manual's Agents page, HMDP-MPC-safe, states and discusses them):

* others keep their lanes; their speeds stay in [0, 45] m/s and their accelerations in
  [-``max_deceleration``, ``max_acceleration``];
* bounded surprise: a vehicle's acceleration drops at most ``surprise`` below the acceleration
  the ego senses now (measured over the last T_l) and rises at most ``acceleration_surprise`` above
  it, or above 0 if it brakes (:func:`rise_bound`), never more than ``surprise``;
* a follower reacts: a vehicle behind the ego in a lane the ego's body overlaps brakes for it at
  ``response_deceleration`` at the latest ``reaction_time`` after the ego's body entered its lane
  — unless it is seen surging (accelerating harder than ``surge_acceleration``): then it may
  keep accelerating for ever.

Positions are relative to the ego's position at the decision (x = 0), as in
:mod:`agents.planning.abstract_model`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from numba import njit

from agents.planning.abstract_model import ModelParameters
from agents.planning.lateral_entry import entering_rows
from hmdp_gym.constants import IDM_MAX_ACCELERATION, LANE_WIDTH, MAX_SPEED, VEHICLE_LENGTH
from hmdp_gym.idm import JAM_DISTANCE, TIME_HEADWAY
from hmdp_gym.observation import Scene
from hmdp_gym.scenarios.vehicle_schema import MOBIL_DEFAULTS
from hmdp_gym.validation import finite_number

MOBIL_FACTOR = float(np.sqrt(1.0 + MOBIL_DEFAULTS["lane_change_max_braking"] / IDM_MAX_ACCELERATION))
"""s*/s at which the IDM brakes at MOBIL's safe limit, the free-road term aside (1.29)."""
CAR_LATERAL_ACCELERATION = 8.0
"""A car's lateral acceleration on a dry road [m/s²] (the ego's ``max_lateral_acceleration``)."""
QUINTIC_PEAK_ACCELERATION = 10.0 / np.sqrt(3.0)
"""The quintic lane change's peak lateral acceleration per lane width / duration² (5.77)."""
SHORTEST_LANE_CHANGE = float(np.sqrt(QUINTIC_PEAK_ACCELERATION * LANE_WIDTH / CAR_LATERAL_ACCELERATION))
"""The shortest lane change a car drives on a dry road [s] (1.66 s)."""


class WorstCaseTables(NamedTuple):
    """The bounds of :class:`WorstCase` as the compiled checks take them, for n vehicles of which
    F are followers trusted to react, on the grid k = 0..K."""

    low: np.ndarray
    """Lowest centre position of vehicle j at grid index k [m], ``low[j, k]`` ``(n, K + 1)``."""
    low_speed: np.ndarray
    """Its speed on the lowest path [m/s] ``(n, K + 1)``."""
    high: np.ndarray
    """Highest centre position [m] ``(n, K + 1)``."""
    lane: np.ndarray
    """0 right, 1 left ``(n,)`` int."""
    reach: np.ndarray
    """Centre distance at which its body touches the ego's [m] ``(n,)``."""
    rank: np.ndarray
    """Index among the followers, -1 if not one ``(n,)`` int."""
    reactive_high: np.ndarray
    """A follower's highest position if the ego's body entered its lane at grid index e (K + 1:
    never) [m], ``reactive_high[f, e, k]`` ``(F, K + 2, K + 1)``."""
    follower_rest: np.ndarray
    """Where that follower comes to rest [m] ``(F, K + 1)``."""
    enter: np.ndarray
    """-1 for a row whose body is in its lane now, else the first grid index at which it may be
    (a vehicle that may change into the lane, :func:`entering_rows`; it counts only while the ego
    changes lanes) ``(n,)`` int."""
    unseen: np.ndarray
    """The row is an unseen start of a lane change (see :class:`SafetyAssumptions`) ``(n,)`` bool."""


@dataclass(frozen=True)
class SafetyAssumptions:
    """What ``hmdp-mpc-safe`` assumes of the others; it is collision-free while they hold.

    :param surprise: largest drop of a vehicle's acceleration below the sensed one [m/s²]
        (highway-env's IDM drivers brake comfortably at 5 m/s²; a harder change is an emergency)
    :param acceleration_surprise: largest rise of a vehicle's acceleration above the sensed one,
        or above 0 when it brakes [m/s²] (:func:`rise_bound`): an IDM driver accelerates at most at
        its a_max (highway-env's 3 m/s², the ``surge_acceleration``); a harder rise is a surge (the
        random ``sudden`` settings' 8 m/s² breaks it, the ``moderate`` ones' 3 m/s² does not). Cars
        brake far harder than they accelerate: a rise of 5 m/s², as for braking, made every
        follower a sudden surger and asked for a 33 m gap at 20 m/s (``scripts/merge_gaps.py``)
    :param max_acceleration: hardest acceleration of any vehicle [m/s²]
    :param max_deceleration: hardest braking of any vehicle [m/s²] (the scenario schema's bound)
    :param reaction_time: a follower brakes for the ego this long after the ego's body entered
        its lane [s] (one simulation step to see it, one to act)
    :param response_deceleration: ... at least this hard [m/s²] (as hard as the ego can brake)
    :param surge_acceleration: a follower sensed accelerating harder than this is surging and is
        not trusted to react [m/s²] (highway-env's IDM drivers accelerate at up to 3 m/s²)
    :param margin: bumper gap kept to every vehicle in the worst case [m]
    :param lateral_margin: added to the ego's half width when deciding which vehicles it could touch
        [m] (its heading turns its corners outwards during a lane change)
    :param shortest_lane_change: a vehicle's lane change lasts at least this per lane width [s]:
        the quintic's peak lateral acceleration 5.77·W/T² within a car's 8 m/s² on a dry road
        (the ego's ``max_lateral_acceleration``), T = sqrt(5.77·W/8) = 1.66 s for W = 3.8 m; a
        faster change breaks the assumption (the scenario schema allows 1 s; MOBIL drivers take 3 s)
    :param lateral_speed: fastest sideways motion of a vehicle [m/s]: the quintic path's peak
        1.875 lane widths per ``shortest_lane_change``
    :param sensed_lateral_speed: a vehicle sensed moving sideways faster than this towards a lane
        has begun to change into it [m/s]
    :param tracking_lateral: with the MPC low level, the ego's body is within this of its mode's
        lateral reference when no reversal has happened [m] (measured by
        ``scripts/measure_tracking.py`` on an empty road: at most 0.026 m from 5 m/s to 33 m/s)
    :param tracking_reversal_gain: ... plus this times the reference's lateral speed at a reversal
        (a Return begun while a QLC moves sideways; the Return's quintic starts at rest, so the
        car overshoots) [s] (measured: at most 0.459 s from 8 m/s; 1.22 m at a QLC's peak at
        33 m/s). A Return begun at the decision counts at the reference's lateral speed then;
        one the check cannot date (the ego in a Return, or off its reference by more than
        ``tracking_lateral`` at the decision; a Return later in a plan) at the peak
    :param tracking_speed: below this speed the MPC does not track a lane change (measured: a
        2.4 s lane change lags 0.33 m sideways at 4 m/s, 2 m at 0.5 m/s, and the MPC speeds up, by
        up to 31 m lengthwise): no trajectory that moves sideways slower is verified [m/s]
    :param tracking_reversal_speed: below this speed a reversal is not bounded as stated
        (measured: 12 m lengthwise at 5 m/s): no trajectory that reverses slower is verified [m/s]
    :param tracking_longitudinal: with the MPC low level and no lateral motion, the ego's position
        is at most this ahead of the one its commanded accelerations give [m], plus
        ``tracking_longitudinal_gain`` per m/s it is slower than at the decision (measured: 0.41 m,
        the stop's overshoot included)
    :param tracking_longitudinal_gain: [s] (measured: 0.0425 s, a first-order speed tracker's lag)
    :param tracking_longitudinal_behind: ... and behind it by at most this plus the gain times the
        speed gained [m] (measured: 0.243 m; ``tracking_longitudinal`` is the floor ahead, which
        holds the stop's overshoot)
    :param tracking_lane_change: a lane change at speeds of at least v adds this / v either way
        [m²/s] (measured: 4.97 m²/s from 5 m/s; the path's excess length (5/7)·W²/(T·v) is
        4.3 m²/s / v, the rest the MPC's speed modulation)
    :param tracking_reversal_longitudinal: a reversal adds this either way [m] (measured: 2.2 m
        from 8 m/s)
    :param entrant_gap: the rational entrant (MOBIL's safety criterion, which highway-env's
        drivers and the ``"mobil"`` traffic obey): a vehicle not seen moving sideways does not
        begin a lane change that brings its body within this behind the ego's [m] (bodies kept
        apart) or, ahead of it, leaves the ego (its new follower) less than ``entrant_jam`` +
        ``entrant_headway`` times its speed: the IDM's gap at which, at equal speeds, the ego would
        have to brake at MOBIL's 2 m/s² (s0 = 5 m, T = 1.5 s, a = 3 m/s²: 3.87 m + 1.16 s·v) —
        while the ego's body is in that lane, or ...
    :param entrant_reaction: ... from this long after the ego began moving into it [s]; inf (the
        default) turns the rational-entrant rule off: any unseen start counts. With the followers'
        0.2 s it gained hmdp-mpc-safe nothing on the three- and four-lane settings (20% either
        way, 5 episodes each) and the shielded learner, which commits where the rule allows it,
        was hit at fault by the scripted cutters that break it (random ``3lane-medium-cutin`` #2,
        ``merge-conflict`` #0 and #1)
    :param ellipse_gap: with the MPC low level, the bumper gap kept to a vehicle ahead in the
        ego's lane once the ego is at rest [m]: the MPC's safety ellipse (semi-axis 7 m) less the
        two half lengths; closer, the MPC steers away from it and turns the ego's corner into it
    """

    surprise: float = 5.0
    acceleration_surprise: float = 3.0
    max_acceleration: float = 10.0
    max_deceleration: float = 10.0
    reaction_time: float = 0.2
    response_deceleration: float = 8.0
    surge_acceleration: float = 3.0
    margin: float = 0.5
    lateral_margin: float = 0.3
    shortest_lane_change: float = SHORTEST_LANE_CHANGE
    lateral_speed: float = 1.875 * LANE_WIDTH / SHORTEST_LANE_CHANGE
    sensed_lateral_speed: float = 0.1
    tracking_lateral: float = 0.03
    tracking_reversal_gain: float = 0.46
    tracking_speed: float = 5.0
    tracking_reversal_speed: float = 8.0
    tracking_longitudinal: float = 0.42
    tracking_longitudinal_gain: float = 0.043
    tracking_longitudinal_behind: float = 0.25
    tracking_lane_change: float = 5.0
    tracking_reversal_longitudinal: float = 2.2
    ellipse_gap: float = 2.0
    entrant_gap: float = 2.0
    entrant_jam: float = JAM_DISTANCE / MOBIL_FACTOR
    entrant_headway: float = TIME_HEADWAY / MOBIL_FACTOR
    entrant_reaction: float = math.inf

    @classmethod
    def from_kwargs(cls, values: dict) -> SafetyAssumptions:
        """Build from overrides; an unknown key or a bad value raises ValueError naming it."""
        names = {f.name for f in fields(cls)}
        for key, value in values.items():
            if key not in names:
                raise ValueError(f"assumptions.{key}: unknown assumption, expected one of {sorted(names)}")
            finite_number(f"assumptions.{key}", value, at_least=0.0)
        return cls(**{k: float(v) for k, v in values.items()})


@njit(cache=True)
def rise_bound(sensed, surprise, acceleration_surprise):
    """The highest acceleration [m/s²] of a vehicle sensed at ``sensed`` [m/s²] (a number or an
    array): ``acceleration_surprise`` above the sensed one, or above 0 if it brakes, and at most
    ``surprise`` above it (compiled: the gap acceptance calls it too)."""
    return np.minimum(sensed + surprise, np.maximum(sensed, 0.0) + acceleration_surprise)


class WorstCase:
    """Position bounds of the observed vehicles on the grid k = 0..steps (k·T_l after the decision),
    one row per vehicle and lane of the ego's two it occupies (:meth:`Scene.in_lanes`).

    ``low[j, k]`` / ``high[j, k]``: lowest / highest centre position of vehicle j [m];
    ``low_speed[j, k]``: its speed on the lowest path [m/s]. For a vehicle behind the ego,
    ``reactive_high[f, e, k]`` is its highest position if the ego's body entered its lane at grid
    index e (it reacts ``reaction_time`` later); ``e = steps + 1`` stands for "never";
    ``follower_rest[f, e]`` is where it comes to rest then. The checks that use them are compiled
    (:mod:`agents.planning.fail_safe_kernels`).

    :param scene: the decoded observation
    :param p: model parameters (lane width, T_l, ...)
    :param steps: grid length K
    :param assumptions: the bounds
    """

    def __init__(self, scene: Scene, p: ModelParameters, steps: int, assumptions: SafetyAssumptions) -> None:
        s = assumptions
        self.p, self.assumptions, self.steps = p, s, steps
        present = scene.in_lanes(p.lane_width)
        which, lanes, first, unseen = entering_rows(scene, p.lane_width, s, p.dt)
        m = len(present.dx)
        self.n = m + len(which)
        self.lane = np.ascontiguousarray(np.concatenate([present.lanes(p.lane_width), lanes]), dtype=np.int64)
        self.enter = np.concatenate([np.full(m, -1, dtype=np.int64), first])
        self.unseen = np.concatenate([np.zeros(m, dtype=np.bool_), unseen])
        dx = np.concatenate([present.dx, scene.dx[which]])
        speed = np.concatenate([present.others_speed, scene.others_speed[which]])
        sensed = np.concatenate([present.others_acceleration, scene.others_acceleration[which]])
        length = np.concatenate([present.others_length, scene.others_length[which]])
        self.reach = np.ascontiguousarray(0.5 * (VEHICLE_LENGTH + length), dtype=np.float64)  # touching [m]
        a_low = np.clip(sensed - s.surprise, -s.max_deceleration, s.max_acceleration)
        a_high = np.clip(
            rise_bound(sensed, s.surprise, s.acceleration_surprise), -s.max_deceleration, s.max_acceleration
        )
        behind = (dx < 0.0) & (self.enter < 0)  # a vehicle that enters is not trusted to react
        surging = sensed > s.surge_acceleration
        self.followers = np.flatnonzero(behind & ~surging)  # those trusted to react
        self.rank = np.full(self.n, -1, dtype=np.int64)  # index among the followers, -1 if none
        self.rank[self.followers] = np.arange(len(self.followers))
        f8 = np.float64
        self.low, self.low_speed, self.high, self.reactive_high, self.follower_rest = _bounds(
            np.ascontiguousarray(dx, dtype=f8), np.ascontiguousarray(speed, dtype=f8),
            np.ascontiguousarray(a_low, dtype=f8), np.ascontiguousarray(a_high, dtype=f8),
            self.followers.astype(np.int64), p.dt, steps, s.reaction_time, s.response_deceleration, MAX_SPEED,
        )  # fmt: skip

    def tables(self) -> WorstCaseTables:
        """The bounds as the compiled checks take them."""
        return WorstCaseTables(
            low=self.low,
            low_speed=self.low_speed,
            high=self.high,
            lane=self.lane,
            reach=self.reach,
            rank=self.rank,
            reactive_high=self.reactive_high,
            follower_rest=self.follower_rest,
            enter=self.enter,
            unseen=self.unseen,
        )


@njit(cache=True)
def _integrate(x0, v0, a, t, max_speed):
    """Position [m] and speed [m/s] after ``t`` [s] at acceleration ``a``, speed kept in [0, MAX_SPEED]."""
    limit = v0 / -a if a < 0.0 else ((max_speed - v0) / a if a > 0.0 else np.inf)
    t_move = min(t, max(limit, 0.0))
    v_end = v0 + a * t_move
    return x0 + v0 * t_move + 0.5 * a * (t_move * t_move) + v_end * (t - t_move), v_end


@njit(cache=True)
def _bounds(x0, v0, a_low, a_high, followers, dt, steps, reaction_time, response, max_speed):
    """The tables of :class:`WorstCase`: low, low_speed, high ``(n, steps + 1)``; for each
    follower the highest path per entry index ``(F, steps + 2, steps + 1)`` and where it rests
    ``(F, steps + 1)``: it accelerates at its highest until it reacts, then brakes at
    ``response`` [m/s²]."""
    n = len(x0)
    low, low_speed, high = np.empty((n, steps + 1)), np.empty((n, steps + 1)), np.empty((n, steps + 1))
    for j in range(n):
        for k in range(steps + 1):
            low[j, k], low_speed[j, k] = _integrate(x0[j], v0[j], a_low[j], dt * k, max_speed)
            high[j, k] = _integrate(x0[j], v0[j], a_high[j], dt * k, max_speed)[0]
    reactive = np.empty((len(followers), steps + 2, steps + 1))
    rest = np.empty((len(followers), steps + 1))
    for r in range(len(followers)):
        j = followers[r]
        a1 = a_high[j]
        a2 = min(a1, -response)
        for e in range(steps + 1):
            t_r = min(e * dt + reaction_time, dt * steps)  # the reaction, for an entry at grid index e
            x1, v1 = _integrate(x0[j], v0[j], a1, t_r, max_speed)
            rest[r, e] = x1 + v1 * v1 / (2.0 * max(response, 1e-9))
            for k in range(steps + 1):
                t = dt * k
                reactive[r, e, k] = (
                    high[j, k] if t <= t_r else _integrate(x1, v1, a2, max(t - t_r, 0.0), max_speed)[0]
                )
        reactive[r, steps + 1] = high[j]  # never entered: never reacts
    return low, low_speed, high, reactive, rest
