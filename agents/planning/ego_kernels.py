"""Compiled (numba) primitives of one ego hypothesis, shared by the planners' kernels.

A hypothesis is a record of :data:`EGO_STATE` (a row of a structured array; the kernels take
``rows[i]`` and change it in place). The abstract ego model of the paper (eqs. exaegomodel,
accupdate, yupdate): a longitudinal double integrator with the mode's acceleration — the env's
ideal low level, :func:`hmdp_gym.models.longitudinal_step` — and the quintic lateral reference of
:class:`hmdp_gym.ego.ModeReference` (:func:`hmdp_gym.models.lateral_position`), stepped at the
low-level period T_l.

A record lives in the array it was taken from: a kernel that needs a copy writes it into an array
it keeps (``store[0] = h; g = store[0]``), never into one that dies before the copy is used.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numba import njit

from agents.planning.abstract_model import ModelParameters
from hmdp_gym.constants import COMPLETE_TOLERANCE
from hmdp_gym.hmdp import N_MODES, Mode
from hmdp_gym.models import (
    drop_stale_caches_of,
    lateral_position,
    longitudinal_step,
    manoeuvre_duration,
    manoeuvre_time,
)
from hmdp_gym.observation import Scene

drop_stale_caches_of(Path(__file__).resolve().parent)

EGO_STATE = np.dtype(
    [
        ("x", np.float64),
        ("speed", np.float64),
        ("mode", np.int64),
        ("lane", np.int64),
        ("manoeuvring", np.bool_),
        ("start_lat", np.float64),
        ("target_lat", np.float64),
        ("elapsed", np.float64),
        ("duration", np.float64),
    ],
    align=True,
)
"""One ego hypothesis: ``x`` [m] (relative to the ego at the decision), ``speed`` [m/s], ``mode``
(a :class:`hmdp_gym.hmdp.Mode`), ``lane`` (0 right, 1 left: the lane centre the reference holds),
``manoeuvring`` (a lateral manoeuvre is in progress), its lateral reference's ``start_lat`` and
``target_lat`` [m], its ``elapsed`` time and its ``duration`` [s]."""


def ego_row(scene: Scene, p: ModelParameters, out: np.ndarray | None = None) -> np.ndarray:
    """The ego's hypothesis now, from a decoded observation, as a ``(1,)`` :data:`EGO_STATE`
    array (``out``, overwritten, if given): what the kernels' entries take from Python
    (``*_entry`` in the kernel modules)."""
    mode = int(scene.mode)
    if mode in (Mode.QLC, Mode.RETURN) and scene.lc_duration > 0.0:  # a manoeuvre in progress
        target = p.lane_width if mode == Mode.QLC else 0.0
        manoeuvre = (True, scene.lc_start_lat, target, scene.lc_elapsed, scene.lc_duration)
    else:
        manoeuvre = (False, 0.0, 0.0, 0.0, 0.0)
    row = np.empty(1, dtype=EGO_STATE) if out is None else out
    row[0] = (0.0, scene.speed, mode, scene.ref_lane, *manoeuvre)
    return row


def from_scene(scene: Scene, p: ModelParameters) -> np.void:
    """The ego's hypothesis now (an :data:`EGO_STATE` record), from a decoded observation."""
    return ego_row(scene, p)[0]


@njit(cache=True)
def lat_at(h, elapsed, lane_width):
    """Reference lateral position [m] of h at manoeuvre time ``elapsed`` [s]."""
    if not h.manoeuvring:
        return h.lane * lane_width
    return lateral_position(h.start_lat, h.target_lat, manoeuvre_time(elapsed, 0.0), h.duration)


@njit(cache=True)
def lat(h, lane_width):
    """Reference lateral position [m] now."""
    return lat_at(h, h.elapsed, lane_width)


@njit(cache=True)
def complete(h):
    """The lateral manoeuvre in progress is complete."""
    return h.manoeuvring and h.elapsed >= h.duration - COMPLETE_TOLERANCE


@njit(cache=True)
def lateral(mode):
    """A mode that moves the ego sideways: QLC or Return."""
    return mode == Mode.QLC or mode == Mode.RETURN


@njit(cache=True)
def settle(h, lane_width):
    """A completed manoeuvre sets the held lane; it is dropped once the mode leaves it."""
    if complete(h):
        h.lane = 1 if h.target_lat > 0.5 * lane_width else 0
        h.manoeuvring = lateral(h.mode)


@njit(cache=True)
def settled_lane(h):
    """The lane held with no lateral motion pending, or -1 during a lane change."""
    return h.lane if not h.manoeuvring or complete(h) else -1


@njit(cache=True)
def at_target(h):
    """In the left lane, or on the way there."""
    return h.lane == 1 and (not h.manoeuvring or h.target_lat > 0.0)


@njit(cache=True)
def at_goal(h):
    """Cruise in the left lane: the goal."""
    return h.mode == Mode.CRUISE and at_target(h)


@njit(cache=True)
def switch(h, new, lane_width, t_qlc):
    """Enter mode ``new`` now: a QLC or Return starts a quintic from the reference.

    :param lane_width: [m]; ``t_qlc``: a full lane change's duration [s]
    """
    settle(h, lane_width)
    if lateral(new) and new != h.mode:
        now = lat(h, lane_width)
        target = lane_width if new == Mode.QLC else 0.0
        h.start_lat, h.target_lat, h.elapsed = now, target, 0.0
        h.duration = manoeuvre_duration(now, target, lane_width, t_qlc)
        h.manoeuvring = True
    h.mode = new


@njit(cache=True)
def allowed(h, transitions, recover_guarded, lane_width, out):
    """The modes f allows next into ``out`` ``(5,)`` bool (settles h).

    :param transitions: f as a table ``(5, 5)`` bool; ``recover_guarded``: the modes whose
        Recover waits for the manoeuvre to complete ``(5,)`` bool
    """
    settle(h, lane_width)
    mode = h.mode
    for m in range(N_MODES):
        out[m] = transitions[mode, m]
    if recover_guarded[mode] and not complete(h):
        out[Mode.CRUISE] = False
    if at_target(h) and mode != Mode.QLC:
        out[Mode.QLC] = False


@njit(cache=True)
def advance(h, substeps, dt, acceleration, lane_width, xs, lats):
    """One decision period of the current mode: the x and lat [m] of each sub-step into ``xs``,
    ``lats`` ``(substeps,)``; returns the lane held without lateral motion throughout (-1 if none).

    :param dt: T_l [s]; ``acceleration``: per mode [m/s²] ``(5,)``
    """
    before = settled_lane(h)
    active = h.manoeuvring
    acc = acceleration[h.mode]
    clock = h.elapsed
    elapsed = clock
    for j in range(substeps):
        h.x, h.speed, _ = longitudinal_step(h.x, h.speed, acc, dt)
        xs[j] = h.x
        if active:
            clock = clock + dt  # summed unrounded within the period, rounded at each step
            elapsed = manoeuvre_time(clock, 0.0)
            lats[j] = lat_at(h, elapsed, lane_width)
        else:
            lats[j] = h.lane * lane_width
    if active:
        h.elapsed = elapsed
    settle(h, lane_width)
    after = settled_lane(h)
    return before if before == after else -1


@njit(cache=True)
def stop_mode(h):
    """The ``"stop"`` fallback policy (:mod:`agents.planning.fallback`): abandon or finish the
    lateral motion, then brake to a standstill."""
    if lateral(h.mode):
        return Mode.CRUISE if complete(h) else Mode.RETURN
    return Mode.BRAKING
