"""Recorded traffic from CommonRoad scenario files: one scenario of our schema per lane change.

:func:`from_commonroad` reads a file with commonroad-io (the ``commonroad`` extra, imported only
here and only when called) and returns a lane-change situation for each planning problem whose
goal lies in a lane next to its initial one and each recorded vehicle that moves into a
neighbouring lane (that vehicle becomes the ego and leaves the traffic). The mapping (the manual's
Scenarios page, Real traffic):

* lanes are lanelets chained by their successors; two lanes are neighbours where a lanelet of one
  has a lanelet of the other as its left or right neighbour (same direction);
* the ego's lane becomes ``"right"`` and the target lane ``"left"`` (a change to the right is
  mirrored); positions are arc length along the ego's lane's centre line (each position projected
  onto it) [m], speeds the recorded ones (clipped to the schema's 0-45 m/s);
* a vehicle is in the lane whose lanelets contain its centre; every vehicle in either lane at any
  time of the window is kept, as ``"replay"`` vehicles with its recorded samples, length and width,
  one per stay in a lane (``enter`` and ``exit``); a vehicle that crosses between the two lanes is
  two of them;
* the recorded driver's lane change (``reference``): it starts at the last sample before its centre
  crosses the lane line that is within a quarter lane of its lane's centre line and ends at the
  first sample after it within a quarter lane of the target lane's; a vehicle already past the
  quarter at its first sample began its change before the recording and gives no situation;
* the ego starts 2 s before the recorded change starts (or where the recording starts, if later);
  a situation ends where the recording ends (its ``duration``). A planning problem's ego starts at
  its initial state; its ``reference`` holds the goal's time interval.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hmdp_gym import elementary
from hmdp_gym.constants import MAX_SPEED
from hmdp_gym.scenarios.schema import parse_scenario

DATA_DIR = Path(__file__).resolve().parent / "data" / "commonroad-ngsim-us101"
"""The shipped recordings: NGSIM US-101 as CommonRoad files, with their licences and provenance."""
LEAD_TIME = 2.0  # the ego starts this long before the recorded lane change begins [s]
BAND = 0.25  # the change starts / ends within this fraction of a lane of a lane centre line []


class NoLaneChangeError(ValueError):
    """A CommonRoad file holds no lane-change situation."""


def shipped_files() -> list[Path]:
    """The shipped CommonRoad files, by name."""
    return sorted(DATA_DIR.glob("*.xml"))


def real_situations() -> list[dict]:
    """Every lane-change situation of the shipped files (the benchmark's ``real`` suite)."""
    situations = []
    for file in shipped_files():
        try:
            situations += from_commonroad(file)
        except NoLaneChangeError:
            continue
    return situations


def from_commonroad(path: str | Path) -> list[dict]:
    """The lane-change situations of a CommonRoad file, as scenario dicts of our schema.

    :raises ValueError: naming the file (and the vehicle): not a CommonRoad file, lanes that cannot
        be mapped to two neighbouring lanes; :class:`NoLaneChangeError` if there is no lane change
    """
    path = Path(path)
    recording = _Recording.read(path)
    situations = [s for p in recording.problems() if (s := recording.problem_situation(p)) is not None]
    for obstacle in recording.scenario.dynamic_obstacles:
        situation = recording.vehicle_situation(obstacle)
        if situation is not None:
            situations.append(situation)
    if not situations:
        raise NoLaneChangeError(
            f"{path}: no lane change in it: no planning problem has its goal in a lane next to its "
            f"initial one, and none of its {len(recording.scenario.dynamic_obstacles)} recorded vehicles "
            "moves into a neighbouring lane with its change begun inside the recording"
        )
    for situation in situations:
        parse_scenario(situation, path=f"{path}: {situation['name']}")
    return situations


@dataclass
class RecordedRoad:
    """Where a situation of :func:`from_commonroad` lies in its file: the file's scenario and
    planning problems, the centre lines of the ego's lane and of the target lane ``(points, 2)`` [m],
    the target lane's lanelets, and the recording step at which the situation starts."""

    scenario: object
    problems: object
    lane_centre: np.ndarray
    target_centre: np.ndarray
    target_lanelets: list[int]
    start_step: int


def recorded_road(path: str | Path, name: str) -> RecordedRoad:
    """The road of situation ``name`` (``<file stem>/<id>``) of the CommonRoad file ``path``.

    :raises ValueError: the file has no such situation
    """
    recording = _Recording.read(Path(path))
    for problem in recording.problems():
        recording.problem_situation(problem)
    for obstacle in recording.scenario.dynamic_obstacles:
        recording.vehicle_situation(obstacle)
    if name not in recording.placed:
        raise ValueError(f"{path}: no situation {name!r}, expected one of {sorted(recording.placed)}")
    lane, target, start = recording.placed[name]
    lanes = recording.lanes
    return RecordedRoad(
        recording.scenario,
        recording._problems,
        lanes.centres[lane],
        lanes.centres[target],
        lanes.ids[target],
        start,
    )


@dataclass
class _Lanes:
    """Lanelets chained by successors: ``of[lanelet id]`` is its lane, ``ids[lane]`` its lanelets."""

    ids: list[list[int]]
    of: dict[int, int]
    centres: list[np.ndarray]  # each lane's centre line, (points, 2) [m]
    neighbours: set[tuple[int, int]]  # ordered pairs of neighbouring lanes

    @classmethod
    def build(cls, network) -> _Lanes:
        ids, of = [], {}
        for head in sorted((x for x in network.lanelets if not x.predecessor), key=lambda x: x.lanelet_id):
            chain, lanelet = [], head
            while lanelet is not None and lanelet.lanelet_id not in of:
                of[lanelet.lanelet_id] = len(ids)
                chain.append(lanelet)
                lanelet = network.find_lanelet_by_id(lanelet.successor[0]) if lanelet.successor else None
            ids.append([x.lanelet_id for x in chain])
        centres = [
            np.vstack([network.find_lanelet_by_id(chain[0]).center_vertices]
                      + [network.find_lanelet_by_id(i).center_vertices[1:] for i in chain[1:]])
            for chain in ids
        ]  # fmt: skip
        neighbours = set()
        for lanelet in network.lanelets:
            for adjacent, same in ((lanelet.adj_left, lanelet.adj_left_same_direction),
                                   (lanelet.adj_right, lanelet.adj_right_same_direction)):  # fmt: skip
                if adjacent is not None and same and adjacent in of and lanelet.lanelet_id in of:
                    a, b = of[lanelet.lanelet_id], of[adjacent]
                    neighbours |= {(a, b), (b, a)}
        return cls(ids, of, centres, neighbours)


class _Recording:
    """One CommonRoad file: its scenario, planning problems and lanes."""

    def __init__(self, path: Path, scenario, problems) -> None:
        self.path = path
        self.scenario = scenario
        self._problems = problems
        self.lanes = _Lanes.build(scenario.lanelet_network)
        self.dt = float(scenario.dt)
        self.placed: dict[str, tuple[int, int, int]] = {}  # situation name -> (lane, target, start step)
        self.end_step = (
            max(_final_step(o) for o in scenario.dynamic_obstacles) if scenario.dynamic_obstacles else 0
        )

    @classmethod
    def read(cls, path: Path) -> _Recording:
        if not path.is_file():
            raise ValueError(f"{path}: no such CommonRoad file")
        from commonroad.common.file_reader import CommonRoadFileReader

        try:
            scenario, problems = CommonRoadFileReader(str(path)).open()
        except Exception as error:  # the reader raises whatever its XML parser met
            raise ValueError(
                f"{path}: not a CommonRoad scenario file ({type(error).__name__}: {error})"
            ) from None
        _check_finite(path, scenario, problems)
        return cls(path, scenario, problems)

    def problems(self) -> list:
        return list(self._problems.planning_problem_dict.values())

    # ------------------------------------------------------------------ where vehicles are
    def lane_at(self, position: np.ndarray) -> int | None:
        """The lane whose lanelets hold a centre point, or None (nearest centre line if two do)."""
        found = self.scenario.lanelet_network.find_lanelet_by_position([np.asarray(position, dtype=float)])[0]
        lanes = sorted({self.lanes.of[i] for i in found if i in self.lanes.of})
        if len(lanes) <= 1:
            return lanes[0] if lanes else None
        return min(lanes, key=lambda lane: abs(project_on(self.lanes.centres[lane], position)[1]))

    def _check_neighbours(self, a: int, b: int, who: str) -> None:
        if (a, b) not in self.lanes.neighbours:
            raise ValueError(
                f"{self.path}: {who} moves from lanelets {self.lanes.ids[a]} to lanelets {self.lanes.ids[b]}, "
                "which are not neighbouring lanes: they cannot be mapped to our two lanes"
            )

    # ------------------------------------------------------------------ situations
    def problem_situation(self, problem) -> dict | None:
        """The situation of a planning problem whose goal lies in a lane next to its initial one."""
        who = f"planning problem {problem.planning_problem_id}"
        state = problem.initial_state
        lane = self.lane_at(state.position)
        goal = problem.goal.state_list[0]
        center = getattr(getattr(goal, "position", None), "center", None)
        target = None if center is None else self.lane_at(_point(center))
        if lane is None or target is None or target == lane:
            return None
        self._check_neighbours(lane, target, who)
        steps = goal.time_step
        start = int(state.time_step)
        reference = {
            "recording_start": round(start * self.dt, 10),
            "goal_time": [
                round((steps.start - start) * self.dt, 10),
                round((steps.end - start) * self.dt, 10),
            ],
        }
        ego = {"x": project_on(self.lanes.centres[lane], state.position)[0], "speed": _speed(state.velocity)}
        return self._situation(
            str(problem.planning_problem_id), who, ego, lane, target, start, None, reference
        )

    def vehicle_situation(self, obstacle) -> dict | None:
        """The situation of a recorded vehicle's first move into a neighbouring lane, or None."""
        states = _states(obstacle)
        lanes = [self.lane_at(s.position) for s in states]
        crossing = next(
            (
                k
                for k in range(1, len(states))
                if None not in (lanes[k - 1], lanes[k]) and lanes[k - 1] != lanes[k]
            ),
            None,
        )
        if crossing is None:
            return None
        who = f"vehicle {obstacle.obstacle_id}"
        lane, target = lanes[crossing - 1], lanes[crossing]
        self._check_neighbours(lane, target, who)
        change = self._change(states, lane, target, crossing)
        if change is None:  # begun before the recording
            return None
        start_k = max(0, change[0] - int(round(LEAD_TIME / self.dt)))
        start, state = int(states[start_k].time_step), states[start_k]
        reference = {
            key: None if k is None else round((int(states[k].time_step) - start) * self.dt, 10)
            for key, k in zip(("start", "crossing", "end"), (change[0], crossing, change[1]), strict=True)
        }
        reference["recording_start"] = round(start * self.dt, 10)
        ego = {"x": project_on(self.lanes.centres[lane], state.position)[0], "speed": _speed(state.velocity)}
        return self._situation(
            str(obstacle.obstacle_id), who, ego, lane, target, start, obstacle.obstacle_id, reference
        )

    def _change(self, states, lane: int, target: int, crossing: int) -> tuple[int, int | None] | None:
        """(start, end) sample indices of the lane change (end None if after the recording), or None
        if it began before the recording."""
        centre = self.lanes.centres[lane]
        offsets = np.array([project_on(centre, s.position)[1] for s in states])
        toward = math.copysign(1.0, offsets[crossing])  # the side the target lane lies on
        d = offsets * toward
        width = d[crossing] + abs(project_on(self.lanes.centres[target], states[crossing].position)[1])
        if d[0] > BAND * width:
            return None
        before = [k for k in range(crossing) if d[k] <= BAND * width]
        after = [k for k in range(crossing, len(states)) if d[k] >= (1.0 - BAND) * width]
        return before[-1], after[0] if after else None

    def _situation(self, ident, who, ego, lane, target, start, skip, reference) -> dict:
        """The scenario dict of a situation from recording step ``start`` to the recording's end."""
        self.placed[f"{self.path.stem}/{ident}"] = (lane, target, start)
        vehicles = []
        for obstacle in self.scenario.dynamic_obstacles:
            if obstacle.obstacle_id != skip:
                vehicles += self._replayed(obstacle, lane, target, start)
        side = "left" if self._side(lane, target) > 0 else "right"
        return {
            "name": f"{self.path.stem}/{ident}",
            "description": (
                f"NGSIM US-101 recording {self.path.stem}: {who} changes from lanelets {self.lanes.ids[lane]} "
                f"to lanelets {self.lanes.ids[target]} (to the {side}"
                f"{'' if side == 'left' else ', mirrored'}), from recording step {start}"
            ),
            "ego": {"lane": "right", **ego},
            "vehicles": vehicles,
            "duration": round((self.end_step - start) * self.dt, 10),
            "reference": reference,
        }

    def _side(self, lane: int, target: int) -> float:
        """> 0 if ``target`` lies to the left of ``lane``."""
        centre = self.lanes.centres[lane]
        return project_on(centre, self.lanes.centres[target][len(self.lanes.centres[target]) // 2])[1]

    def _replayed(self, obstacle, lane: int, target: int, start: int) -> list[dict]:
        """The obstacle's stays in the two lanes from step ``start`` on, as replay vehicles."""
        states = [s for s in _states(obstacle) if int(s.time_step) >= start]
        kept = {lane: "right", target: "left"}
        lanes = [self.lane_at(s.position) for s in states]
        centre = self.lanes.centres[lane]
        samples = [
            [
                round((int(s.time_step) - start) * self.dt, 10),
                project_on(centre, s.position)[0],
                _speed(s.velocity),
            ]
            for s in states
        ]
        shape = obstacle.obstacle_shape
        stays, k = [], 0
        while k < len(states):
            end = k
            while end + 1 < len(states) and lanes[end + 1] == lanes[k]:
                end += 1
            if lanes[k] in kept:
                last = min(end + 1, len(states) - 1)  # through the sample where it has left
                if last > k:
                    stays.append(
                        {"name": str(obstacle.obstacle_id), "lane": kept[lanes[k]], "behavior": "replay",
                         "trajectory": samples[k : last + 1], "length": float(shape.length),
                         "width": float(shape.width)}
                    )  # fmt: skip
            k = end + 1
        return stays


def _check_finite(path: Path, scenario, problems) -> None:
    """Every lanelet vertex, recorded position and speed must be a finite number (shapely's
    queries fail on a NaN with an empty message): a ValueError naming the file and what holds it."""
    for lanelet in scenario.lanelet_network.lanelets:
        for side in ("left_vertices", "right_vertices", "center_vertices"):
            if not np.isfinite(getattr(lanelet, side)).all():
                raise ValueError(
                    f"{path}: lanelet {lanelet.lanelet_id}: a {side.split('_')[0]} bound vertex is not a finite number"
                )
    owners = [(f"vehicle {o.obstacle_id}", _states(o)) for o in scenario.dynamic_obstacles]
    owners += [
        (f"planning problem {p.planning_problem_id}", [p.initial_state])
        for p in problems.planning_problem_dict.values()
    ]
    for who, states in owners:
        for state in states:
            values = np.append(
                np.asarray(state.position, dtype=float).ravel(), float(getattr(state, "velocity", 0.0))
            )
            if not np.isfinite(values).all():
                raise ValueError(
                    f"{path}: {who}: its state at time step {state.time_step} is not finite "
                    f"(position {np.asarray(state.position).tolist()}, velocity {getattr(state, 'velocity', None)})"
                )


def _states(obstacle) -> list:
    """An obstacle's recorded states, the initial one first."""
    prediction = obstacle.prediction
    return [obstacle.initial_state] + (
        list(prediction.trajectory.state_list) if prediction is not None else []
    )


def _final_step(obstacle) -> int:
    prediction = obstacle.prediction
    return int(prediction.final_time_step if prediction is not None else obstacle.initial_state.time_step)


def project_on(centre: np.ndarray, point) -> tuple[float, float]:
    """(arc length [m], signed lateral offset [m], > 0 to the left) of a point on a centre line.

    Written out segment by segment, in order, so the result is the same on every machine.
    """
    px, py = (float(v) for v in point)
    nearest, side, arc, travelled = math.inf, 0.0, 0.0, 0.0
    for (x0, y0), (x1, y1) in zip(centre[:-1].tolist(), centre[1:].tolist(), strict=True):
        sx, sy = x1 - x0, y1 - y0
        length = elementary.hypot(sx, sy)
        rx, ry = px - x0, py - y0
        s = min(max((rx * sx + ry * sy) / max(length * length, 1e-12), 0.0), 1.0)
        distance = elementary.hypot(px - (x0 + s * sx), py - (y0 + s * sy))
        if distance < nearest:  # the first nearest segment
            nearest, side, arc = distance, sx * ry - sy * rx, travelled + s * length
        travelled += length
    return arc, math.copysign(nearest, side)


def _point(centre) -> np.ndarray:
    """A shape's centre as ``[x, y]``: commonroad-io 2025+ gives a point object, 2024 an array."""
    return np.array([centre.x, centre.y]) if hasattr(centre, "x") else np.asarray(centre, dtype=float)


def _speed(velocity: float) -> float:
    """A recorded speed within the schema's range [m/s]."""
    return float(min(max(float(velocity), 0.0), MAX_SPEED))
