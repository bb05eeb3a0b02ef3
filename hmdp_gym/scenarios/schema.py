"""Scenario schema: the road, the ego and the other vehicles, checked field by field.

A scenario is a dict (or a JSON file holding one)::

    {"lanes_count": 3,
     "ego": {"lane": 0, "target_lane": 1, "x": 0.0, "speed": 25.0},
     "vehicles": [{"name": "Or", "lane": 0, "x": 110.0, "speed": 0.0},
                  {"name": "Ob", "lane": 1, "x": -30.0,
                   "speed": [[0.0, 20.0], [0.8, 20.0], [2.0, 34.0]], "behavior": "profile"}],
     "duration": 11.0}

The road is straight, ``lanes_count`` lanes (2 to 5, default 2) numbered from 0, the rightmost;
``"right"`` and ``"left"`` mean lanes 0 and 1 (the paper's two). The ego starts in ``ego.lane``
(default 0) and changes into ``ego.target_lane``, the lane to its left or its right (default: the
lane to its left). ``x`` is the position of a vehicle's centre along the road [m]; the vehicles are
:mod:`hmdp_gym.scenarios.vehicle_schema`'s. ``reference`` records a recorded driver's own lane
change; ``recording_end`` [s] says where a recording ends: past it, its vehicles go on as reactive
IDM drivers from their last recorded state.

Every error is a ``ValueError`` whose message starts with the path of the bad field.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hmdp_gym.constants import LANE_WIDTH, VEHICLE_LENGTH, VEHICLE_WIDTH
from hmdp_gym.scenarios.vehicle_schema import (
    VehicleSpec,
    check_keys,
    fail,
    lane_number,
    number,
    parse_vehicle,
    speed,
    vehicle_to_dict,
)

LANES_COUNTS = (2, 5)
"""The least and the most lanes of a road."""
REFERENCE_TIMES = ("start", "crossing", "end")
"""Times of the recorded driver's lane change [s from the scenario's start]: its lateral motion
begins, its centre crosses the lane line, its lateral motion ends (None: outside the recording).
A reference may also hold ``recording_start`` (where in the recording the scenario starts [s]) and
``goal_time`` (a planning problem's goal interval [s from the scenario's start])."""


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the ego in the right lane and the vehicles around it."""

    ego_x: float
    ego_speed: float
    vehicles: tuple[VehicleSpec, ...]
    duration: float
    ego_lane: int = 0
    target_lane: int = 1
    lanes_count: int = 2
    name: str = "custom"
    extra: dict = field(default_factory=dict, compare=False)
    reference: dict | None = None  # the recorded lane change, REFERENCE_TIMES and "goal_time"
    recording_end: float | None = None  # where a recording ends [s]; None: it lasts the scenario

    @property
    def recorded(self) -> bool:
        """It replays a recording."""
        return any(v.behavior == "replay" for v in self.vehicles)

    @property
    def direction(self) -> int:
        """+1 if the target lane is to the ego's left, -1 to its right."""
        return 1 if self.target_lane > self.ego_lane else -1


def parse_scenario(data: Any, path: str = "scenario", name: str = "custom") -> Scenario:
    """Validate a scenario dict and build a :class:`Scenario`; errors name the field path."""
    optional = {"duration", "name", "description", "reference", "lanes_count", "recording_end"}
    check_keys(data, path, {"ego", "vehicles"}, optional)
    lanes_count = data.get("lanes_count", LANES_COUNTS[0])
    if isinstance(lanes_count, bool) or not isinstance(lanes_count, int) or not LANES_COUNTS[0] <= lanes_count <= LANES_COUNTS[1]:  # fmt: skip
        fail(
            f"{path}.lanes_count",
            f"expected a whole number of lanes {LANES_COUNTS[0]}..{LANES_COUNTS[1]}, got {lanes_count!r}",
        )
    ego = data["ego"]
    check_keys(ego, f"{path}.ego", {"x", "speed"}, {"lane", "target_lane"})
    ego_lane = lane_number(ego.get("lane", 0), f"{path}.ego.lane", lanes_count)
    target_lane = _target_lane(ego, f"{path}.ego.target_lane", ego_lane, lanes_count)
    ego_x = number(ego["x"], f"{path}.ego.x")
    ego_speed = speed(ego["speed"], f"{path}.ego.speed")
    duration = number(data.get("duration", 15.0), f"{path}.duration", positive=True)
    if not isinstance(data["vehicles"], list):
        fail(f"{path}.vehicles", f"expected a list, got {type(data['vehicles']).__name__}")
    vehicles = [
        parse_vehicle(raw, f"{path}.vehicles[{i}]", f"V{i}", lanes_count)
        for i, raw in enumerate(data["vehicles"])
    ]
    _check_overlaps(ego_x, ego_lane, vehicles, path)
    reference = data.get("reference")
    recording_end = data.get("recording_end")
    return Scenario(
        ego_x=ego_x,
        ego_speed=ego_speed,
        vehicles=tuple(vehicles),
        duration=duration,
        ego_lane=ego_lane,
        target_lane=target_lane,
        lanes_count=lanes_count,
        name=str(data.get("name", name)),
        reference=None if reference is None else _reference(reference, f"{path}.reference"),
        recording_end=None
        if recording_end is None
        else number(recording_end, f"{path}.recording_end", low=0.0),
    )


def _target_lane(ego: dict, path: str, lane: int, lanes_count: int) -> int:
    """The lane the ego changes into: given, or the one to its left; a neighbour of ``lane``."""
    if "target_lane" not in ego:
        if lane + 1 >= lanes_count:
            fail(path, f"the ego starts in lane {lane}, the leftmost: give the lane to its right, {lane - 1}")
        return lane + 1
    target = lane_number(ego["target_lane"], path, lanes_count)
    if abs(target - lane) != 1:
        fail(
            path,
            f"expected a lane next to the ego's lane {lane} ({lane - 1} or {lane + 1}), got {ego['target_lane']!r}",
        )
    return target


def _reference(value: Any, path: str) -> dict:
    """The recorded lane change: REFERENCE_TIMES (numbers >= 0 or null), ``recording_start`` [s] and
    ``goal_time`` [lo, hi]."""
    check_keys(value, path, set(), {*REFERENCE_TIMES, "recording_start", "goal_time"})
    reference = {}
    for key in REFERENCE_TIMES:
        item = value.get(key)
        reference[key] = None if item is None else number(item, f"{path}.{key}", low=0.0)
    if "recording_start" in value:
        reference["recording_start"] = number(value["recording_start"], f"{path}.recording_start", low=0.0)
    goal = value.get("goal_time")
    if goal is not None:
        if not isinstance(goal, (list, tuple)) or len(goal) != 2:
            fail(f"{path}.goal_time", f"expected [earliest, latest] [s], got {goal!r}")
        low = number(goal[0], f"{path}.goal_time[0]", low=0.0)
        high = number(goal[1], f"{path}.goal_time[1]", low=low)
        reference["goal_time"] = [low, high]
    return reference


def _check_overlaps(ego_x: float, ego_lane: int, vehicles: list[VehicleSpec], path: str) -> None:
    """Vehicles whose bodies overlap at t = 0: closer than their half lengths centre to centre, and
    than their half widths across (a vehicle without a recorded lateral position on its lane's
    centre: in one lane they overlap across, in two they do not)."""
    bodies = [("ego", ego_lane * LANE_WIDTH, ego_x, VEHICLE_LENGTH, VEHICLE_WIDTH)] + [
        (f"{path}.vehicles[{i}]", _lateral(v), v.x, v.length, v.width)
        for i, v in enumerate(vehicles)
        if v.present(0.0)
    ]
    for i, (name_i, lat_i, x_i, length_i, width_i) in enumerate(bodies):
        for name_j, lat_j, x_j, length_j, width_j in bodies[:i]:
            reach = 0.5 * (length_i + length_j)
            if abs(lat_i - lat_j) < 0.5 * (width_i + width_j) and abs(x_i - x_j) < reach:
                other = f"{path}.ego" if name_j == "ego" else name_j
                fail(f"{name_i}.x", f"overlaps {other} at t = 0 ({x_i!r} vs {x_j!r}, closer than {reach} m)")


def _lateral(vehicle: VehicleSpec) -> float:
    """A vehicle's lateral position at t = 0 [m]: recorded, or its lane's centre."""
    track = vehicle.trajectory
    lateral = None if track is None else track.lateral(0.0)
    return vehicle.lane * LANE_WIDTH if lateral is None else lateral


def load_scenario_file(file: str | Path) -> Scenario:
    """Read and validate a scenario JSON file; errors name the file and the field."""
    file = Path(file)
    if not file.is_file():
        raise ValueError(f"scenario: file {str(file)!r} does not exist")
    try:
        data = json.loads(file.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"scenario: file {str(file)!r} is not valid JSON ({error})") from None
    return parse_scenario(data, path="scenario", name=file.stem)


def scenario_to_dict(scenario: Scenario) -> dict:
    """The schema dict of a scenario (the inverse of :func:`parse_scenario`)."""
    data = {
        "name": scenario.name,
        "lanes_count": scenario.lanes_count,
        "ego": {
            "lane": scenario.ego_lane,
            "target_lane": scenario.target_lane,
            "x": scenario.ego_x,
            "speed": scenario.ego_speed,
        },
        "vehicles": [vehicle_to_dict(v) for v in scenario.vehicles],
        "duration": scenario.duration,
    }
    if scenario.reference is not None:
        data["reference"] = dict(scenario.reference)
    if scenario.recording_end is not None:
        data["recording_end"] = scenario.recording_end
    return data
