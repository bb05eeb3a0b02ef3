"""The lane-change situations of one CommonRoad file, as scenario dicts of our schema.

A situation is a planning problem whose goal lies in a lane next to its initial one, or one lane
change of a recorded vehicle (:mod:`hmdp_gym.scenarios.commonroad_tracks`; that vehicle becomes
the ego and leaves the traffic). For each:

* **lanes**: the ego's lane and its neighbours chained outwards, up to five, centred on the ego's
  lane as far as the road's edges allow (:meth:`~hmdp_gym.scenarios.commonroad_road.Lanes.window`); numbered 0, the rightmost kept,
  upwards; the ego's ``lane`` and ``target_lane`` as recorded, to the left or to the right;
* **vehicles**: every recorded vehicle in the kept lanes, one ``"replay"`` vehicle per stay in
  them (normally one: a vehicle changing lanes within them stays one vehicle), samples
  ``[t, x, v, y]``: x arc length along the ego's lane's centre line [m], v the recorded speed
  (clipped to 0-45 m/s), y the lateral position ``(Y - Y of the rightmost kept lane) * LANE_WIDTH``
  [m]; ``enter`` at its first sample in the kept lanes, ``exit`` at its last one, none if that is
  the recording's end (it goes on past it);
* **time**: the ego starts :data:`LEAD_TIME` before a recorded change starts (where the vehicle
  settled in its lane, if later), a planning problem's ego at its initial state; the situation
  lasts ``max(recording_end, horizon)`` [s], ``recording_end`` where the recording ends.

Past the recording's end the env drives on the vehicles still recorded there. A situation that
must be extended is left out (with a note) if one of them is in a lane that ends more than
:data:`END_MARGIN` before the ego's lane and would reach that end within the extension at its last
speed: it would have to leave the road, which the env's lanes cannot show.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmdp_gym.constants import LANE_WIDTH, MAX_SPEED
from hmdp_gym.scenarios.commonroad_road import Lanes, lane_end, lanes_at, project_points
from hmdp_gym.scenarios.commonroad_tracks import Change, Track, lane_changes, read_tracks
from hmdp_gym.scenarios.schema import parse_scenario
from hmdp_gym.scenarios.vehicle_schema import SchemaError

LEAD_TIME = 2.0  # the ego starts this long before the recorded lane change begins [s]
HORIZON = 10.0  # a situation lasts at least this long from the ego's start [s]
END_MARGIN = 10.0  # a lane that ends this much before the ego's lane ends before the road [m]
SAME_POSITION = 0.01  # a track this close (in x and y) to a planning problem's start is its ego [m]


@dataclass(frozen=True)
class Placed:
    """Where a situation lies in its file: its kept lanes (rightmost first), the ego's and the
    target lane, and the recording step at which it starts."""

    kept: tuple[int, ...]
    lane: int
    target: int
    start: int


class Recording:
    """One CommonRoad file's lanes, vehicles and situations.

    :param notes: :class:`~hmdp_gym.scenarios.commonroad_notes.Notes` of the file
    :param horizon: the least duration of a situation [s]
    """

    def __init__(self, path, scenario, problems, notes, horizon: float = HORIZON) -> None:
        self.path, self.scenario, self.problems, self.notes = path, scenario, problems, notes
        self.stem = shipped_stem(path)
        self.horizon = float(horizon)
        self.lanes = Lanes.build(scenario.lanelet_network)
        self.tracks = read_tracks(scenario, self.lanes, notes.add)
        self.dt = float(scenario.dt)
        self.end_step = max((t.steps[-1] for t in self.tracks), default=0)
        self.placed: dict[str, Placed] = {}  # situation name -> where it lies
        self._arcs: dict[int, dict[int, list[float]]] = {}  # lane -> track -> arc lengths [m]
        self.found: list[dict] = []  # the situations, once made

    def situations(self) -> list[dict]:
        """Every situation that can be mapped, planning problems first, then vehicles by id."""
        found = []
        for problem in self.problems.planning_problem_dict.values():
            found.append(self.problem_situation(problem))
        for track in self.tracks:
            changes = lane_changes(track, self.lanes, self.notes.add)
            for n, change in enumerate(changes):
                found.append(
                    self.change_situation(change, str(track.ident) if n == 0 else f"{track.ident}-{n + 1}")
                )
        return [s for s in found if s is not None]

    # ------------------------------------------------------------------ the two kinds
    def problem_situation(self, problem) -> dict | None:
        """The situation of a planning problem whose goal lies in a lane next to its initial one."""
        who = f"planning problem {problem.planning_problem_id}"
        state = problem.initial_state
        position = np.asarray(state.position, dtype=float).reshape(1, 2)
        if not np.isfinite(position).all() or not np.isfinite(float(state.velocity)):
            self.notes.add(
                who, f"its initial state is not finite (position {position[0].tolist()}): left out"
            )
            return None
        (lane,) = lanes_at(self.scenario.lanelet_network, self.lanes, position)
        targets = sorted({x for x in self._goal_lanes(problem) if x != lane})
        if lane is None or not targets:
            return None  # off the road, or no goal in another lane: not a lane change
        near = [x for x in targets if (lane, x) in self.lanes.neighbours]
        if len(near) != 1:
            goal = " or ".join(str(self.lanes.ids[x]) for x in targets)
            why = "which are not neighbouring lanes" if not near else "more than one neighbouring lane"
            self.notes.add(
                who, f"moves from lanelets {self.lanes.ids[lane]} to lanelets {goal}, {why}: left out"
            )
            return None
        start = int(state.time_step)
        steps = problem.goal.state_list[0].time_step
        reference = {
            "recording_start": round(start * self.dt, 10),
            "goal_time": [
                round((steps.start - start) * self.dt, 10),
                round((steps.end - start) * self.dt, 10),
            ],
        }
        arc = project_points(self.lanes.centres[lane], position)[0][0]
        ego = {"x": float(arc), "speed": _speed(state.velocity)}
        return self._situation(
            str(problem.planning_problem_id),
            who,
            ego,
            lane,
            near[0],
            start,
            self._own(start, position[0]),
            reference,
        )

    def _own(self, step: int, position: np.ndarray) -> Track | None:
        """The track recorded at the planning problem's initial state (an exported episode's ego is
        both), which is the ego, not traffic; None if no track is there."""
        for track in self.tracks:
            if step in track.steps:
                k = track.steps.index(step)
                if float(np.abs(track.positions[k] - position).max()) < SAME_POSITION:
                    return track
        return None

    def _goal_lanes(self, problem) -> list[int]:
        """The lanes that hold a goal state's position (each shape's centre) or goal lanelets."""
        points = []
        for goal in problem.goal.state_list:
            shape = getattr(goal, "position", None)
            for part in getattr(shape, "shapes", None) or ([shape] if shape is not None else []):
                center = getattr(part, "center", None)
                if center is not None:
                    points.append(_point(center))
        lanes = lanes_at(self.scenario.lanelet_network, self.lanes, np.array(points)) if points else []
        named = problem.goal.lanelets_of_goal_position or {}
        lanes += [self.lanes.of.get(i) for ids in named.values() for i in ids]
        return [x for x in lanes if x is not None]

    def change_situation(self, change: Change, ident: str) -> dict | None:
        """The situation of a recorded vehicle's lane change: from LEAD_TIME before it starts."""
        track = change.track
        lead = int(round(LEAD_TIME / self.dt))
        k0 = max(change.start - lead, change.settled_from)
        start = track.steps[k0]
        reference = {
            key: None if k is None else round((track.steps[k] - start) * self.dt, 10)
            for key, k in zip(
                ("start", "crossing", "end"), (change.start, change.crossing, change.end), strict=True
            )
        }
        reference["recording_start"] = round(start * self.dt, 10)
        ego = {"x": self._arc(change.origin, track)[k0], "speed": _speed(track.speeds[k0])}
        who = f"vehicle {track.ident}"
        return self._situation(ident, who, ego, change.origin, change.target, start, track, reference)

    # ------------------------------------------------------------------ the scenario dict
    def _situation(self, ident, who, ego, lane, target, start, skip, reference) -> dict | None:
        """The scenario dict of a situation from recording step ``start`` on, or None (noted)."""
        name = f"{self.stem}/{ident}"
        kept = self.lanes.window(lane)
        if target not in kept:
            self.notes.add(
                f"situation {name}", f"{who}'s target lane is not on its lane's strip of lanes: left out"
            )
            return None
        vehicles = []
        for track in self.tracks:
            if track is not skip:
                vehicles += self._replayed(track, kept, lane, start, name)
        recording_end = round((self.end_step - start) * self.dt, 10)
        if recording_end < self.horizon and (why := self._cannot_extend(vehicles, kept, lane, recording_end)):
            self.notes.add(
                f"situation {name}", f"the recording ends {recording_end} s in and cannot be extended: {why}"
            )
            return None
        number, goal = kept.index(lane), kept.index(target)
        situation = {
            "name": name,
            "description": (
                f"NGSIM US-101 recording {self.stem}: {who} changes from lanelets {self.lanes.ids[lane]} "
                f"to lanelets {self.lanes.ids[target]} (lane {number} to {goal}, to the "
                f"{'left' if goal > number else 'right'}, of {len(kept)} kept), from recording step {start}"
            ),
            "lanes_count": len(kept),
            "ego": {"lane": number, "target_lane": goal, **ego},
            "vehicles": vehicles,
            "duration": max(recording_end, self.horizon),
            "recording_end": recording_end,
            "reference": reference,
        }
        if not vehicles:
            self.notes.add(f"situation {name}", "none of its traffic could be replayed: left out")
            return None
        try:
            parse_scenario(situation, path=name)
        except SchemaError as error:
            self.notes.add(f"situation {name}", f"not a valid scenario ({error}): left out")
            return None
        self.placed[name] = Placed(tuple(kept), lane, target, start)
        return situation

    def _replayed(self, track: Track, kept: list[int], lane: int, start: int, name: str) -> list[dict]:
        """The track's stays in the kept lanes from step ``start`` on, as replay vehicles."""
        arcs, base = self._arc(lane, track), self.lanes.place[kept[0]][1]
        inside = [k for k, step in enumerate(track.steps) if step >= start and track.lanes[k] in kept]
        runs: list[list[int]] = []
        for k in inside:
            if runs and k == runs[-1][-1] + 1:
                runs[-1].append(k)
            else:
                runs.append([k])
        vehicles = []
        for run in runs:
            if len(run) < 2:
                continue  # a single sample in the kept lanes: crossing their edge, nothing to replay
            vehicle = {
                "name": str(track.ident) if not vehicles else f"{track.ident}#{len(vehicles)}",
                "lane": kept.index(track.lanes[run[0]]),
                "behavior": "replay",
                "trajectory": [
                    [round((track.steps[k] - start) * self.dt, 10), arcs[k], _speed(track.speeds[k]),
                     round((track.lateral[k] - base) * LANE_WIDTH, 6)]
                    for k in run
                ],
                "length": track.length,
                "width": track.width,
            }  # fmt: skip
            if track.steps[run[-1]] == self.end_step:
                vehicle["exit"] = None  # recorded to the end: it goes on past it
            vehicles.append(vehicle)
        return vehicles

    def _cannot_extend(self, vehicles: list[dict], kept: list[int], lane: int, recording_end: float) -> str:
        """Why the vehicles going on past the recording's end cannot (a vehicle whose lane ends
        before the ego's reaches that end), or ``""``."""
        road_end = lane_end(self.lanes, lane, lane)
        for vehicle in vehicles:
            if "exit" not in vehicle:
                continue
            t, x, v, y = vehicle["trajectory"][-1]
            own = kept[min(max(int(round(y / LANE_WIDTH)), 0), len(kept) - 1)]
            end = lane_end(self.lanes, own, lane)
            if end < road_end - END_MARGIN and x + v * (self.horizon - t) + 0.5 * vehicle["length"] > end:
                return (
                    f"vehicle {vehicle['name']} would drive off the end of lanelets {self.lanes.ids[own]} "
                    f"({end - x:.1f} m ahead of it, {road_end - end:.1f} m before the ego's lane ends)"
                )
        return ""

    def _arc(self, lane: int, track: Track) -> list[float]:
        """Arc lengths of a track's samples along ``lane``'s centre line [m] (every track at once)."""
        if lane not in self._arcs:
            points = np.vstack([t.positions for t in self.tracks])
            arcs = project_points(self.lanes.centres[lane], points)[0].tolist()
            self._arcs[lane], k = {}, 0
            for t in self.tracks:
                self._arcs[lane][t.ident] = arcs[k : k + len(t.steps)]
                k += len(t.steps)
        return self._arcs[lane][track.ident]


def shipped_stem(path) -> str:
    """A file's name without ``.gz``, ``.xml`` and ``.cr`` (``USA_US101-13_5_I-1-1.cr.xml.gz`` ->
    ``USA_US101-13_5_I-1-1``): the first part of its situations' names."""
    name = path.name
    for suffix in (".gz", ".xml", ".cr"):
        name = name.removesuffix(suffix)
    return name


def _point(centre) -> np.ndarray:
    """A shape's centre as ``[x, y]``: commonroad-io 2025+ gives a point object, 2024 an array."""
    return np.array([centre.x, centre.y]) if hasattr(centre, "x") else np.asarray(centre, dtype=float)


def _speed(velocity: float) -> float:
    """A recorded speed within the schema's range [m/s]."""
    return float(min(max(float(velocity), 0.0), MAX_SPEED))
