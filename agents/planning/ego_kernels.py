"""Compiled (numba) primitives of one ego hypothesis, shared by the planners' kernels.

A hypothesis is a row of 9 float64 (``STATE`` fields, in this order): x [m] (relative to the ego
at the decision), v [m/s], mode (0..4), lane (0 right, 1 left: the lane centre the reference
holds), active (1.0 while a lateral manoeuvre is in progress), start and target of the
manoeuvre's lateral reference [m], its elapsed time and its duration [s].

The abstract ego model of the paper (eqs. exaegomodel, accupdate, yupdate): a longitudinal double
integrator with the mode's acceleration — the env's ideal low level,
:func:`hmdp_gym.models.longitudinal_step` — and the quintic lateral reference of
:class:`hmdp_gym.ego.ModeReference` (:func:`hmdp_gym.models.lateral_position`), stepped at the
low-level period T_l.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numba import njit

from agents.planning.abstract_model import ModelParameters
from hmdp_gym.models import (
    drop_stale_caches_of,
    lateral_position,
    longitudinal_step,
    manoeuvre_duration,
    manoeuvre_time,
)
from hmdp_gym.observation import Scene

drop_stale_caches_of(Path(__file__).resolve().parent)

STATE = ("x", "v", "mode", "lane", "m_active", "m_start", "m_target", "m_elapsed", "m_duration")
X, V, MODE, LANE, ACTIVE, START, TARGET, ELAPSED, DURATION = range(len(STATE))
CRUISE, BRAKING, QLC, ACCELERATION, RETURN = 0, 1, 2, 3, 4
COMPLETE_TOLERANCE = 1e-9  # as hmdp_gym.constants [s]
# Layout of the model's scalars ``c`` the kernels take: lane width, vehicle width [m], t_qlc [s],
# de [m/s²], d_safe [m], T_l [s], collision margin [m], MAX_SPEED [m/s], T_h [s], T_h / T_l, c1
# (the goal's cost).
LANE_WIDTH, VEHICLE_WIDTH, T_QLC, DE, D_SAFE, DT, MARGIN, MAX_SPEED, PERIOD, SUBSTEPS, GOAL_COST = range(11)


def from_scene(scene: Scene, p: ModelParameters) -> np.ndarray:
    """The ego's row now, from a decoded observation, ``(9,)``."""
    row = np.zeros(len(STATE))
    row[V], row[MODE], row[LANE] = scene.speed, int(scene.mode), scene.ref_lane
    if scene.mode in (QLC, RETURN) and scene.lc_duration > 0.0:  # a manoeuvre in progress
        row[ACTIVE], row[START] = 1.0, scene.lc_start_lat
        row[TARGET] = p.lane_width if scene.mode == QLC else 0.0
        row[ELAPSED], row[DURATION] = scene.lc_elapsed, scene.lc_duration
    return row


@njit(cache=True)
def lat_at(h, elapsed, lane_width):
    """Reference lateral position [m] of row h at manoeuvre time ``elapsed`` [s]."""
    if h[ACTIVE] < 0.5:
        return h[LANE] * lane_width * 1.0
    return lateral_position(h[START], h[TARGET], manoeuvre_time(elapsed, 0.0), h[DURATION])


@njit(cache=True)
def lat(h, lane_width):
    """Reference lateral position [m] now (EgoBatch.lat)."""
    return lat_at(h, h[ELAPSED], lane_width)


@njit(cache=True)
def complete(h):
    """The lateral manoeuvre in progress is complete (EgoBatch.lateral_complete)."""
    return h[ACTIVE] > 0.5 and h[ELAPSED] >= h[DURATION] - COMPLETE_TOLERANCE


@njit(cache=True)
def lateral(mode):
    return mode == QLC or mode == RETURN


@njit(cache=True)
def settle(h, lane_width):
    """A completed manoeuvre sets the held lane; it is dropped once the mode leaves it."""
    if complete(h):
        h[LANE] = 1.0 if h[TARGET] > 0.5 * lane_width else 0.0
        h[ACTIVE] = 1.0 if lateral(int(h[MODE])) else 0.0


@njit(cache=True)
def settled_lane(h):
    """The lane held with no lateral motion pending, or -1 during a lane change."""
    return int(h[LANE]) if h[ACTIVE] < 0.5 or complete(h) else -1


@njit(cache=True)
def at_target(h):
    return h[LANE] == 1.0 and (h[ACTIVE] < 0.5 or h[TARGET] > 0.0)


@njit(cache=True)
def at_goal(h):
    """Cruise in the left lane: the goal."""
    return int(h[MODE]) == CRUISE and at_target(h)


@njit(cache=True)
def switch(h, new, lane_width, t_qlc):
    """Enter mode ``new`` now: a QLC or Return starts a quintic from the reference (EgoBatch.switch)."""
    settle(h, lane_width)
    if lateral(new) and new != int(h[MODE]):
        now = lat(h, lane_width)
        target = lane_width if new == QLC else 0.0
        h[START], h[TARGET], h[ELAPSED] = now, target, 0.0
        h[DURATION] = manoeuvre_duration(now, target, lane_width, t_qlc)
        h[ACTIVE] = 1.0
    h[MODE] = new


@njit(cache=True)
def allowed(h, transitions, recover_guarded, lane_width, out):
    """The modes f allows next into ``out`` (5,) bool (EgoBatch.allowed; settles h)."""
    settle(h, lane_width)
    mode = int(h[MODE])
    for m in range(5):
        out[m] = transitions[mode, m]
    if recover_guarded[mode] and not complete(h):
        out[CRUISE] = False
    if at_target(h) and mode != QLC:
        out[QLC] = False


@njit(cache=True)
def advance(h, substeps, dt, acceleration, lane_width, xs, lats):
    """One decision period of the current mode (EgoBatch.advance): the x and lat of each sub-step
    into ``xs``, ``lats`` (substeps,); returns the lane held without lateral motion throughout
    (-1 if none)."""
    before = settled_lane(h)
    active = h[ACTIVE] > 0.5
    acc = acceleration[int(h[MODE])]
    clock = h[ELAPSED]
    elapsed = clock
    for j in range(substeps):
        h[X], h[V], _ = longitudinal_step(h[X], h[V], acc, dt)
        xs[j] = h[X]
        if active:
            clock = clock + dt  # summed unrounded within the period, rounded at each step
            elapsed = manoeuvre_time(clock, 0.0)
            lats[j] = lat_at(h, elapsed, lane_width)
        else:
            lats[j] = h[LANE] * lane_width * 1.0
    if active:
        h[ELAPSED] = elapsed
    settle(h, lane_width)
    after = settled_lane(h)
    return before if before == after else -1


@njit(cache=True)
def stop_mode(h):
    """The ``"stop"`` fallback policy (fallback.stop_modes): abandon or finish the lateral motion,
    then brake to a standstill."""
    mode = int(h[MODE])
    if lateral(mode):
        return CRUISE if complete(h) else RETURN
    return BRAKING
