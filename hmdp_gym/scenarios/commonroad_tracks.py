"""The recorded vehicles of a CommonRoad file: their samples on the road, and their lane changes.

* A vehicle's **samples** are its recorded states: time step, centre position [m], speed [m/s],
  the lane holding its centre (None off the road) and its lateral position ``Y`` [lanes]
  (:mod:`hmdp_gym.scenarios.commonroad_road`). A vehicle with a set-based prediction (occupancy
  sets, no trajectory), a single recorded state or a state that is not a finite number is left out.
* It is **settled** in a lane while its centre is within a quarter lane of the lane's centre line
  (``|Y - lane number| <= BAND``). A **lane change** goes from a lane it is settled in to the
  neighbouring lane it settles in next: it starts at the last sample settled in the first lane,
  crosses at the first sample after that in the second, and ends at the first sample settled there
  (none if the recording ends first, the vehicle's centre then in the second lane). A return to
  the lane it left, without settling elsewhere, is no change.
* A vehicle whose first sample is in a lane other than the one it first settles in began that
  change before the recording; one that settles next in a lane that is not a neighbour of the
  lane it left (crossing two lanes at once): neither change is mapped.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmdp_gym.scenarios.commonroad_road import Lanes, lanes_at

BAND = 0.25
"""A vehicle is settled in a lane within this fraction of a lane of its centre line []."""


@dataclass
class Track:
    """One recorded vehicle's samples on the road, arrays of one entry per recorded state."""

    ident: int
    length: float  # [m]
    width: float  # [m]
    steps: list[int]  # recording time steps
    positions: np.ndarray  # (n, 2) centre positions [m]
    speeds: list[float]  # [m/s]
    lanes: list[int | None]  # the lane holding the centre, None off the road
    lateral: list[float]  # Y [lanes] (NaN off the road)

    def settled(self, k: int, lanes: Lanes) -> int | None:
        """The lane sample k is settled in, or None."""
        lane = self.lanes[k]
        if lane is None or abs(self.lateral[k] - lanes.place[lane][1]) > BAND:
            return None
        return lane


@dataclass
class Change:
    """A recorded lane change: from lane ``origin`` to ``target``, sample indices of its start,
    crossing and end (None: after the recording), and where its vehicle settled in ``origin``."""

    track: Track
    origin: int
    target: int
    start: int
    crossing: int
    end: int | None
    settled_from: int  # first sample of the stay settled in ``origin``


def read_tracks(scenario, lanes: Lanes, note) -> list[Track]:
    """Every recorded vehicle that can be replayed; ``note(who, why)`` for each one left out."""
    network = scenario.lanelet_network
    tracks = []
    for obstacle in scenario.dynamic_obstacles:
        who = f"vehicle {obstacle.obstacle_id}"
        prediction = obstacle.prediction
        if prediction is not None and not hasattr(prediction, "trajectory"):
            note(who, "a set-based prediction (occupancy sets, no recorded trajectory): left out")
            continue
        states = [obstacle.initial_state] + (list(prediction.trajectory.state_list) if prediction else [])
        bad = next((s for s in states if not _finite(s)), None)
        if bad is not None:
            note(who, f"its state at time step {bad.time_step} is not finite (position "
                      f"{np.asarray(bad.position).tolist()}, velocity {getattr(bad, 'velocity', None)}): left out")  # fmt: skip
            continue
        if len(states) < 2:
            note(
                who, f"a single recorded state (time step {states[0].time_step}), nothing to replay: left out"
            )
            continue
        positions = np.array([np.asarray(s.position, dtype=float) for s in states])
        held = lanes_at(network, lanes, positions)
        lateral = [np.nan] * len(states)
        for lane in {x for x in held if x is not None}:
            rows = [k for k, x in enumerate(held) if x == lane]
            for k, y in zip(rows, lanes.lateral(lane, positions[rows]).tolist(), strict=True):
                lateral[k] = y
        shape = obstacle.obstacle_shape
        tracks.append(
            Track(obstacle.obstacle_id, float(shape.length), float(shape.width),
                  [int(s.time_step) for s in states], positions, [float(s.velocity) for s in states],
                  held, lateral)
        )  # fmt: skip
    return tracks


def _finite(state) -> bool:
    values = np.append(
        np.asarray(state.position, dtype=float).ravel(), float(getattr(state, "velocity", 0.0))
    )
    return bool(np.isfinite(values).all())


def lane_changes(track: Track, lanes: Lanes, note) -> list[Change]:
    """The track's lane changes, in order; ``note(who, why)`` for each one that cannot be mapped."""
    stays: list[list[int]] = []  # [lane, first settled sample, last settled sample]
    for k in range(len(track.steps)):
        lane = track.settled(k, lanes)
        if lane is None:
            continue
        if stays and stays[-1][0] == lane:
            stays[-1][2] = k
        else:
            stays.append([lane, k, k])
    who = f"vehicle {track.ident}"
    first = track.lanes[0]
    settles = stays[0][0] if stays else track.lanes[-1]  # where its first change goes
    if first is not None and settles is not None and first != settles and track.settled(0, lanes) is None:
        note(who, f"its change from lanelets {lanes.ids[first]} to lanelets {lanes.ids[settles]} "
                  "began before the recording: left out")  # fmt: skip
    changes = []
    for (origin, since, start), (target, end, _) in zip(stays, stays[1:], strict=False):
        if (origin, target) not in lanes.neighbours:
            note(who, f"moves from lanelets {lanes.ids[origin]} to lanelets {lanes.ids[target]}, which are not "
                      "neighbouring lanes (it settles in no lane between): left out")  # fmt: skip
            continue
        crossing = next(k for k in range(start + 1, end + 1) if track.lanes[k] == target)
        changes.append(Change(track, origin, target, start, crossing, end, since))
    last = track.lanes[-1]
    if stays and last is not None and last != stays[-1][0]:
        origin, since, start = stays[-1]
        if (origin, last) in lanes.neighbours:
            crossing = next(k for k in range(start + 1, len(track.steps)) if track.lanes[k] == last)
            changes.append(Change(track, origin, last, start, crossing, None, since))
    return changes
