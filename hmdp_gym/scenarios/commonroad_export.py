"""An episode as a CommonRoad scenario file: the road, every vehicle's trajectory, the ego as a
dynamic obstacle, and the planning problem of the lane change (needs commonroad-io; nothing
imports this module until an export is asked for).

:func:`to_commonroad` writes a :class:`~hmdp_gym.recording.Recording`:

* **generated scenarios**: a straight road of the scenario's lanes (lanelet k + 1 is lane k, 0 the
  rightmost, its centre at y = k ``lane_width``, long enough for every position); x along it, every
  vehicle's lateral position y and heading as the world had them;
* **recorded situations** (``recorded_from`` the CommonRoad file they came from): the file's own
  road, obstacle ids and time steps; the ego's and the vehicles' positions mapped back from arc
  length along the ego's lane and the lateral position, the importer's rule backwards (the
  fraction across the kept lane between its bounds, :meth:`RecordedRoad.point
  <hmdp_gym.scenarios.commonroad.RecordedRoad.point>`), their headings turned by the direction of
  the ego's lane there.

The ego is a dynamic obstacle (a recorded vehicle's situation keeps that vehicle's id); the
planning problem starts at the ego's first state and its goal is the target lane (a recorded
planning problem keeps its own). A vehicle that leaves and comes back is one obstacle per stay.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile
from commonroad.common.util import FileFormat, Interval
from commonroad.geometry.shape import Rectangle, ShapeGroup
from commonroad.planning.goal import GoalRegion
from commonroad.planning.planning_problem import PlanningProblem, PlanningProblemSet
from commonroad.prediction.prediction import TrajectoryPrediction
from commonroad.scenario.lanelet import Lanelet
from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType
from commonroad.scenario.scenario import Scenario, ScenarioID
from commonroad.scenario.state import CustomState, InitialState
from commonroad.scenario.trajectory import Trajectory

from hmdp_gym.recording import Recording
from hmdp_gym.scenarios.commonroad import recorded_road
from hmdp_gym.scenarios.commonroad_road import point_at

EGO_ID_SYNTHETIC = 1000  # [-]: the ego's obstacle id on a generated road (the vehicles follow it)
ROAD_MARGIN = 50.0  # [m] of road before the first and after the last position


class _Placement:
    """Where the env's road coordinates (x [m], lateral [m]) lie on a CommonRoad road."""

    def __init__(self, lane_width: float, road=None) -> None:
        self.lane_width, self.road = lane_width, road

    def point(self, x: float, y: float) -> tuple[np.ndarray, float]:
        """Position ``[x, y]`` [m] and the road's direction there [rad]."""
        if self.road is None:
            return np.array([x, y]), 0.0
        return self.road.point(x, y)

    def heading(self, x: float, heading: float) -> float:
        """A heading relative to the env's road as an orientation on this road [rad]."""
        if self.road is None:
            return heading
        _, angle = point_at(self.road.lane_centre, x)
        return angle + heading


def _straight_road(recording: Recording) -> list[Lanelet]:
    """A straight lanelet per lane (lanelet k + 1 is lane k, its centre at y = k lane widths)
    covering every recorded position."""
    xs = [e[0] for e in recording.ego] + [
        v[0] for stays in recording.vehicles.values() for v in stays.values()
    ]
    start, end = min(xs) - ROAD_MARGIN, max(xs) + ROAD_MARGIN
    w, lanes = recording.lane_width, recording.lanes_count
    lanelets = []
    for lane in range(lanes):
        centre_y = lane * w
        left = lane + 2 if lane + 1 < lanes else None
        right = lane if lane > 0 else None
        line = lambda y: np.array([[start, y], [end, y]])  # noqa: E731
        lanelets.append(
            Lanelet(
                line(centre_y + 0.5 * w), line(centre_y), line(centre_y - 0.5 * w), lane + 1,
                adjacent_left=left, adjacent_left_same_direction=True if left else None,
                adjacent_right=right, adjacent_right_same_direction=True if right else None,
            )
        )  # fmt: skip
    return lanelets


def _segments(steps: dict[int, tuple]) -> list[list[int]]:
    """The runs of consecutive steps of a vehicle's stays."""
    runs: list[list[int]] = []
    for k in sorted(steps):
        if runs and k == runs[-1][-1] + 1:
            runs[-1].append(k)
        else:
            runs.append([k])
    return runs


def _obstacle(obstacle_id: int, states: list, length: float, width: float):
    shape = Rectangle(length, width)
    initial = InitialState(**states[0], yaw_rate=0.0, slip_angle=0.0)
    rest = [CustomState(**state) for state in states[1:]]
    prediction = None
    if rest:
        prediction = TrajectoryPrediction(Trajectory(rest[0].time_step, rest), shape)
    return DynamicObstacle(obstacle_id, ObstacleType.CAR, shape, initial, prediction)


def _state(
    placement: _Placement, k0: int, k: int, x: float, y: float, heading: float, speed: float, acc: float
) -> dict:
    """A CommonRoad state at step ``k0 + k`` of road coordinates ``x``, ``y`` [m], ``heading`` [rad]."""
    position, _ = placement.point(x, y)
    return {
        "time_step": k0 + k,
        "position": position,
        "orientation": placement.heading(x, heading),
        "velocity": speed,
        "acceleration": acc,
    }


def _accelerations(speeds: list[float], dt: float) -> list[float]:
    """Accelerations [m/s²] from consecutive speeds (the last repeats the one before)."""
    if len(speeds) < 2:
        return [0.0] * len(speeds)
    diffs = [(b - a) / dt for a, b in zip(speeds, speeds[1:], strict=False)]
    return [*diffs, diffs[-1]]


def to_commonroad(
    recording: Recording, path: str | Path, recorded_from: str | Path | None = None
) -> dict[str, int]:
    """Write ``recording`` as a CommonRoad XML scenario at ``path``; returns each vehicle's
    obstacle id by name (the ego as ``"ego"``).

    :param recorded_from: the CommonRoad file a recorded situation came from (its road and ids are kept)
    """
    road = None
    if recorded_from is not None:
        road = recorded_road(recorded_from, recording.scenario["name"])
    placement = _Placement(recording.lane_width, road)
    k0 = 0 if road is None else road.start_step
    if road is None:
        scenario = Scenario(recording.dt, ScenarioID(country_id="ZAM", map_name="HMDP", map_id=1))
        scenario.add_objects(_straight_road(recording))
        target_lanelets = [recording.target_lane + 1]
    else:
        scenario = Scenario(recording.dt, road.scenario.scenario_id)
        scenario.add_objects(road.scenario.lanelet_network)
        target_lanelets = road.target_lanelets
    ident = recording.scenario["name"].rpartition("/")[2]
    recorded_problem = road is not None and any(
        str(p.planning_problem_id) == ident for p in road.problems.planning_problem_dict.values()
    )
    ids = {"ego": int(ident) if road is not None and not recorded_problem else EGO_ID_SYNTHETIC}
    ego_speeds = [e[3] for e in recording.ego]
    ego_states = [
        _state(placement, k0, k, x, y, heading, speed, acc)
        for k, ((x, y, heading, speed), acc) in enumerate(
            zip(recording.ego, _accelerations(ego_speeds, recording.dt), strict=True)
        )
    ]
    obstacles = []
    for name, steps in recording.vehicles.items():
        length, width = recording.sizes[name]
        for n, run in enumerate(_segments(steps)):
            rows = [steps[k] for k in run]
            accs = _accelerations([r[3] for r in rows], recording.dt)
            states = [
                _state(placement, k0, k, x, y, heading, speed, acc)
                for k, (x, y, heading, speed), acc in zip(run, rows, accs, strict=True)
            ]
            obstacle_id = int(name) if road is not None and n == 0 and name.isdigit() else None
            obstacles.append((name if n == 0 else f"{name}#{n}", obstacle_id, states, length, width))
    taken = [ids["ego"], EGO_ID_SYNTHETIC, *(o[1] for o in obstacles if o[1] is not None)]
    next_id = max([*taken, *(lanelet.lanelet_id for lanelet in scenario.lanelet_network.lanelets)]) + 1
    scenario.add_objects(_obstacle(ids["ego"], ego_states, recording.ego_length, recording.ego_width))
    for name, obstacle_id, states, length, width in obstacles:
        if obstacle_id is None:
            obstacle_id, next_id = next_id, next_id + 1
        ids[name] = obstacle_id
        scenario.add_objects(_obstacle(obstacle_id, states, length, width))
    last_step = k0 + recording.steps - 1
    problems = _planning_problems(
        road, ident, recorded_problem, ego_states, target_lanelets, scenario, next_id, last_step
    )
    writer = CommonRoadFileWriter(
        scenario,
        problems,
        author="hmdp-gym",
        affiliation="hmdp-gym",
        source="hmdp-gym episode",
        tags=set(),
        file_format=FileFormat.XML,
    )
    writer.write_to_file(str(path), OverwriteExistingFile.ALWAYS)
    return ids


def _planning_problems(
    road, ident, recorded_problem, ego_states, target_lanelets, scenario, new_id, last_step
):
    """The lane change's planning problem: the file's own for a recorded planning problem, else
    from the ego's first state to the target lane's lanelets within the episode."""
    if recorded_problem:
        problem = road.problems.planning_problem_dict[int(ident)]
        return PlanningProblemSet([problem])
    first = ego_states[0]
    initial = InitialState(**first, yaw_rate=0.0, slip_angle=0.0)
    shapes = [scenario.lanelet_network.find_lanelet_by_id(i).polygon for i in target_lanelets]
    goal = GoalRegion(
        [CustomState(time_step=Interval(first["time_step"], last_step), position=ShapeGroup(shapes))],
        {0: list(target_lanelets)},
    )
    return PlanningProblemSet([PlanningProblem(new_id, initial, goal)])
