"""Scenario schema: the ego, the other vehicles and their behaviours, checked field by field.

A scenario is a dict (or a JSON file holding one)::

    {"ego": {"lane": "right", "x": 0.0, "speed": 25.0},
     "vehicles": [{"name": "Or", "lane": "right", "x": 110.0, "speed": 0.0},
                  {"name": "Ob", "lane": "left", "x": -30.0,
                   "speed": [[0.0, 20.0], [0.8, 20.0], [2.0, 34.0]], "behavior": "profile"}],
     "duration": 11.0}

Lanes are ``"right"`` (the ego's original lane) and ``"left"`` (the target lane); ``x`` is the
position of the vehicle's centre along the road [m]; ``speed`` is a number [m/s] or a piecewise
linear profile ``[[t, v], ...]`` [s, m/s], held after its last breakpoint. ``behavior`` is
``"idm"`` (default: the profile is the IDM's desired speed, the vehicle reacts to its leader) or
``"profile"`` (the speed follows the profile exactly and reacts to nothing) or ``"replay"`` (a
recorded vehicle: ``trajectory`` ``[[t, x, v], ...]`` [s, m, m/s] instead of ``x`` and ``speed``,
replayed as the env's ``replay`` config says). An IDM or replay vehicle may set
``max_acceleration`` [m/s²] (its IDM a_max, default 3: a surging driver has more). Any vehicle may
set its ``length`` and ``width`` [m] (default 5 × 2.5) and the times it ``enter`` s and ``exit`` s
its lane [s] (default: always there; a replay vehicle, its trajectory's first and last sample):
it exists only in between, so a recorded vehicle that changes lanes is two vehicles, one leaving
and one entering at the crossing. ``reference`` records the recorded driver's own lane change.

Every error is a ``ValueError`` whose message starts with the path of the bad field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hmdp_gym.constants import IDM_MAX_ACCELERATION, LANE_WIDTH, MAX_SPEED, VEHICLE_LENGTH, VEHICLE_WIDTH

LANES = ("right", "left")
"""Lane names; the index is the lane's number in the env (0 = right = original lane)."""
BEHAVIORS = ("idm", "profile", "replay")
MAX_VEHICLE_LENGTH = 30.0  # longest vehicle a scenario may hold [m]
REFERENCE_TIMES = ("start", "crossing", "end")
"""Times of the recorded driver's lane change [s from the scenario's start]: its lateral motion
begins, its centre crosses the lane line, its lateral motion ends (None: outside the recording).
A reference may also hold ``recording_start`` (where in the recording the scenario starts [s]) and
``goal_time`` (a planning problem's goal interval [s from the scenario's start])."""


@dataclass(frozen=True)
class SpeedProfile:
    """Piecewise-linear speed v(t), held constant after the last breakpoint.

    :param times: breakpoint times [s], strictly increasing, first >= 0
    :param speeds: speeds at the breakpoints [m/s]
    """

    times: tuple[float, ...]
    speeds: tuple[float, ...]

    def speed(self, t: float) -> float:
        """v(t) [m/s]; held at the first value before the first breakpoint."""
        if len(self.times) == 1:  # np.interp's answer for one breakpoint, without its cost
            return float(self.speeds[0])
        return float(np.interp(t, self.times, self.speeds))

    def distance(self, t0: float, t1: float) -> float:
        """∫ v dt over [t0, t1] [m], exact for the piecewise-linear profile."""
        knots = [t0, *(t for t in self.times if t0 < t < t1), t1]
        speeds = np.interp(knots, self.times, self.speeds).tolist()
        total = 0.0
        for k in range(len(knots) - 1):  # trapezoids summed in order
            total += (knots[k + 1] - knots[k]) * (speeds[k + 1] + speeds[k]) / 2.0
        return total

    def acceleration(self, t: float) -> float:
        """Right derivative dv/dt at t [m/s²] (0 outside the breakpoints)."""
        for i in range(len(self.times) - 1):
            if self.times[i] <= t < self.times[i + 1]:
                return (self.speeds[i + 1] - self.speeds[i]) / (self.times[i + 1] - self.times[i])
        return 0.0

    @property
    def is_constant(self) -> bool:
        return len(set(self.speeds)) == 1


@dataclass(frozen=True)
class Trajectory:
    """Recorded samples of a replay vehicle: times [s] (strictly increasing), centre positions [m]
    and speeds [m/s], interpolated linearly in between (held outside)."""

    times: tuple[float, ...]
    x: tuple[float, ...]
    speeds: tuple[float, ...]

    def position(self, t: float) -> float:
        """x(t) [m]: the recorded position at a sample time, linear in between."""
        return float(np.interp(t, self.times, self.x))

    @property
    def profile(self) -> SpeedProfile:
        """The recorded speeds as a speed profile (a reactive vehicle's IDM desired speed)."""
        return SpeedProfile(self.times, self.speeds)


@dataclass(frozen=True)
class VehicleSpec:
    """One surrounding vehicle; it exists in its lane from ``enter`` to ``exit``."""

    name: str
    lane: int  # 0 right, 1 left
    x: float  # centre position at ``enter`` [m]
    profile: SpeedProfile
    behavior: str = "idm"
    max_acceleration: float = IDM_MAX_ACCELERATION  # IDM a_max [m/s²]
    length: float = VEHICLE_LENGTH  # [m]
    width: float = VEHICLE_WIDTH  # [m]
    enter: float = 0.0  # time it enters its lane [s]
    exit: float = math.inf  # time it leaves its lane [s]
    trajectory: Trajectory | None = None  # the recording of a "replay" vehicle

    @property
    def initial_speed(self) -> float:
        """Speed when it enters [m/s]."""
        return self.profile.speed(self.enter)

    def present(self, t: float) -> bool:
        """Whether it is in its lane at time t [s] (from ``enter`` on, gone at ``exit``)."""
        return self.enter - 1e-9 <= t < self.exit - 1e-9


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the ego in the right lane and the vehicles around it."""

    ego_x: float
    ego_speed: float
    vehicles: tuple[VehicleSpec, ...]
    duration: float
    ego_lane: int = 0
    name: str = "custom"
    extra: dict = field(default_factory=dict, compare=False)
    reference: dict | None = None  # the recorded lane change, REFERENCE_TIMES and "goal_time"

    @property
    def recorded(self) -> bool:
        """It replays a recording, which ends at ``duration``: nothing is known past it."""
        return any(v.behavior == "replay" for v in self.vehicles)


def _fail(path: str, message: str) -> None:
    raise ValueError(f"{path}: {message}")


def _number(value: Any, path: str, *, low: float | None = None, positive: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        _fail(path, f"expected a number, got {value!r}")
    value = float(value)
    if math.isnan(value) or math.isinf(value):
        _fail(path, f"expected a finite number, got {value!r}")
    if positive and value <= 0:
        _fail(path, f"must be > 0, got {value!r}")
    if low is not None and value < low:
        _fail(path, f"must be >= {low}, got {value!r}")
    return value


def _speed(value: Any, path: str) -> float:
    speed = _number(value, path, low=0.0)
    if speed > MAX_SPEED:
        _fail(path, f"must be <= {MAX_SPEED} m/s, got {speed!r}")
    return speed


def parse_profile(value: Any, path: str) -> SpeedProfile:
    """A number or ``[[t, v], ...]`` -> SpeedProfile; errors name ``path``."""
    if not isinstance(value, (list, tuple)):
        v = _speed(value, path)
        return SpeedProfile((0.0,), (v,))
    if len(value) == 0:
        _fail(path, "a speed profile needs at least one [t, v] breakpoint")
    times, speeds = [], []
    for i, point in enumerate(value):
        p = f"{path}[{i}]"
        if not isinstance(point, (list, tuple)) or len(point) != 2:
            _fail(p, f"expected a [t, v] pair, got {point!r}")
        t = _number(point[0], f"{p}[0]", low=0.0)
        v = _speed(point[1], f"{p}[1]")
        if times and t <= times[-1]:
            _fail(f"{p}[0]", f"profile times must be strictly increasing, got {t!r} after {times[-1]!r}")
        times.append(t)
        speeds.append(v)
    return SpeedProfile(tuple(times), tuple(speeds))


def _lane(value: Any, path: str) -> int:
    if value not in LANES:
        _fail(path, f'expected "left" or "right", got {value!r}')
    return LANES.index(value)


def _check_keys(obj: Any, path: str, required: set[str], optional: set[str]) -> None:
    if not isinstance(obj, dict):
        _fail(path, f"expected an object, got {type(obj).__name__}")
    for key in obj:
        if key not in required | optional:
            _fail(f"{path}.{key}", f"unknown field, expected one of {sorted(required | optional)}")
    for key in sorted(required):
        if key not in obj:
            _fail(f"{path}.{key}", "missing required field")


def parse_scenario(data: Any, path: str = "scenario", name: str = "custom") -> Scenario:
    """Validate a scenario dict and build a :class:`Scenario`; errors name the field path."""
    _check_keys(data, path, {"ego", "vehicles"}, {"duration", "name", "description", "reference"})
    ego = data["ego"]
    _check_keys(ego, f"{path}.ego", {"x", "speed"}, {"lane"})
    if ego.get("lane", "right") != "right":
        _lane(ego["lane"], f"{path}.ego.lane")
        _fail(f"{path}.ego.lane", f'the ego starts in its original lane "right", got {ego["lane"]!r}')
    ego_x = _number(ego["x"], f"{path}.ego.x")
    ego_speed = _speed(ego["speed"], f"{path}.ego.speed")
    duration = _number(data.get("duration", 15.0), f"{path}.duration", positive=True)
    if not isinstance(data["vehicles"], list):
        _fail(f"{path}.vehicles", f"expected a list, got {type(data['vehicles']).__name__}")
    vehicles = [
        parse_vehicle(raw, f"{path}.vehicles[{i}]", f"V{i}") for i, raw in enumerate(data["vehicles"])
    ]
    _check_overlaps(ego_x, vehicles, path)
    reference = data.get("reference")
    return Scenario(
        ego_x=ego_x,
        ego_speed=ego_speed,
        vehicles=tuple(vehicles),
        duration=duration,
        name=str(data.get("name", name)),
        reference=None if reference is None else _reference(reference, f"{path}.reference"),
    )


VEHICLE_FIELDS = {"name", "behavior", "max_acceleration", "length", "width", "enter", "exit"}
"""Optional fields of every vehicle; ``x`` and ``speed`` (``trajectory`` for replay) come on top."""


def parse_vehicle(raw: Any, p: str, default_name: str) -> VehicleSpec:
    """Validate one vehicle dict at path ``p`` and build its :class:`VehicleSpec`."""
    behavior = raw.get("behavior", "idm") if isinstance(raw, dict) else None
    replay = behavior == "replay"
    required = {"lane", "trajectory"} if replay else {"lane", "x", "speed"}
    _check_keys(raw, p, required, VEHICLE_FIELDS)
    if behavior not in BEHAVIORS:
        _fail(f"{p}.behavior", f'expected "idm", "profile" or "replay", got {behavior!r}')
    max_acc = _number(
        raw.get("max_acceleration", IDM_MAX_ACCELERATION), f"{p}.max_acceleration", positive=True
    )
    if max_acc > 10.0:
        _fail(f"{p}.max_acceleration", f"must be <= 10 m/s², got {max_acc!r}")
    if "max_acceleration" in raw and behavior == "profile":
        _fail(f"{p}.max_acceleration", 'only an "idm" or "replay" vehicle has an IDM maximum acceleration')
    vehicle_name = raw.get("name", default_name)
    if not isinstance(vehicle_name, str):
        _fail(f"{p}.name", f"expected a string, got {vehicle_name!r}")
    trajectory = parse_trajectory(raw["trajectory"], f"{p}.trajectory") if replay else None
    enter, exit_ = _presence(raw, p, trajectory)
    return VehicleSpec(
        name=vehicle_name,
        lane=_lane(raw["lane"], f"{p}.lane"),
        x=trajectory.position(enter) if replay else _number(raw["x"], f"{p}.x"),
        profile=trajectory.profile if replay else parse_profile(raw["speed"], f"{p}.speed"),
        behavior=behavior,
        max_acceleration=max_acc,
        length=_size(raw, "length", VEHICLE_LENGTH, MAX_VEHICLE_LENGTH, p),
        width=_size(raw, "width", VEHICLE_WIDTH, LANE_WIDTH, p),
        enter=enter,
        exit=exit_,
        trajectory=trajectory,
    )


def _size(raw: dict, key: str, default: float, limit: float, p: str) -> float:
    value = _number(raw.get(key, default), f"{p}.{key}", positive=True)
    if value >= limit:
        _fail(f"{p}.{key}", f"must be < {limit} m, got {value!r}")
    return value


def _presence(raw: dict, p: str, trajectory: Trajectory | None) -> tuple[float, float]:
    """(enter, exit) [s]; a replay vehicle's default to its trajectory's span, which must cover them."""
    first, last = (0.0, math.inf) if trajectory is None else (trajectory.times[0], trajectory.times[-1])
    enter = _number(raw.get("enter", first), f"{p}.enter", low=0.0)
    exit_ = raw.get("exit", None if math.isinf(last) else last)
    exit_ = math.inf if exit_ is None else _number(exit_, f"{p}.exit")
    if exit_ <= enter:
        _fail(f"{p}.exit", f"must be after enter ({enter!r} s), got {exit_!r}")
    if trajectory is not None and not first <= enter < exit_ <= last:
        _fail(
            f"{p}.trajectory",
            f"must cover the vehicle's time in its lane, enter {enter!r} s to exit {exit_!r} s; "
            f"it runs from {first!r} to {last!r} s",
        )
    return enter, exit_


def parse_trajectory(value: Any, path: str) -> Trajectory:
    """``[[t, x, v], ...]`` -> Trajectory; errors name ``path``."""
    if not isinstance(value, (list, tuple)):
        _fail(path, f"expected a list of [t, x, v] samples, got {value!r}")
    if len(value) < 2:
        _fail(path, f"needs at least two [t, x, v] samples (a time span), got {value!r}")
    times, xs, speeds = [], [], []
    for i, sample in enumerate(value):
        p = f"{path}[{i}]"
        if not isinstance(sample, (list, tuple)) or len(sample) != 3:
            _fail(p, f"expected a [t, x, v] sample, got {sample!r}")
        t = _number(sample[0], f"{p}[0]", low=0.0)
        if times and t <= times[-1]:
            _fail(f"{p}[0]", f"sample times must be strictly increasing, got {t!r} after {times[-1]!r}")
        times.append(t)
        xs.append(_number(sample[1], f"{p}[1]"))
        speeds.append(_speed(sample[2], f"{p}[2]"))
    return Trajectory(tuple(times), tuple(xs), tuple(speeds))


def _reference(value: Any, path: str) -> dict:
    """The recorded lane change: REFERENCE_TIMES (numbers >= 0 or null), ``recording_start`` [s] and
    ``goal_time`` [lo, hi]."""
    _check_keys(value, path, set(), {*REFERENCE_TIMES, "recording_start", "goal_time"})
    reference = {}
    for key in REFERENCE_TIMES:
        item = value.get(key)
        reference[key] = None if item is None else _number(item, f"{path}.{key}", low=0.0)
    if "recording_start" in value:
        reference["recording_start"] = _number(value["recording_start"], f"{path}.recording_start", low=0.0)
    goal = value.get("goal_time")
    if goal is not None:
        if not isinstance(goal, (list, tuple)) or len(goal) != 2:
            _fail(f"{path}.goal_time", f"expected [earliest, latest] [s], got {goal!r}")
        low = _number(goal[0], f"{path}.goal_time[0]", low=0.0)
        high = _number(goal[1], f"{path}.goal_time[1]", low=low)
        reference["goal_time"] = [low, high]
    return reference


def _check_overlaps(ego_x: float, vehicles: list[VehicleSpec], path: str) -> None:
    """Vehicles in one lane at t = 0 closer than their half lengths, centre to centre, overlap."""
    bodies = [("ego", 0, ego_x, VEHICLE_LENGTH)] + [
        (f"{path}.vehicles[{i}]", v.lane, v.x, v.length) for i, v in enumerate(vehicles) if v.present(0.0)
    ]
    for i, (name_i, lane_i, x_i, length_i) in enumerate(bodies):
        for name_j, lane_j, x_j, length_j in bodies[:i]:
            reach = 0.5 * (length_i + length_j)
            if lane_i == lane_j and abs(x_i - x_j) < reach:
                other = f"{path}.ego" if name_j == "ego" else name_j
                _fail(
                    f"{name_i}.x",
                    f"overlaps {other} at t = 0 ({x_i!r} vs {x_j!r}, closer than {reach} m)",
                )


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
        "ego": {"lane": "right", "x": scenario.ego_x, "speed": scenario.ego_speed},
        "vehicles": [vehicle_to_dict(v) for v in scenario.vehicles],
        "duration": scenario.duration,
    }
    if scenario.reference is not None:
        data["reference"] = dict(scenario.reference)
    return data


def vehicle_to_dict(vehicle: VehicleSpec) -> dict:
    """The schema dict of one vehicle (the inverse of :func:`parse_vehicle`)."""
    data: dict[str, Any] = {"name": vehicle.name, "lane": LANES[vehicle.lane], "behavior": vehicle.behavior}
    if vehicle.trajectory is not None:
        track = vehicle.trajectory
        data["trajectory"] = [list(sample) for sample in zip(track.times, track.x, track.speeds, strict=True)]
    else:
        profile = vehicle.profile
        constant = len(profile.times) == 1 and profile.times[0] == 0.0
        data["x"] = vehicle.x
        data["speed"] = (
            profile.speeds[0]
            if constant
            else [list(p) for p in zip(profile.times, profile.speeds, strict=True)]
        )
    if vehicle.behavior != "profile":
        data["max_acceleration"] = vehicle.max_acceleration
    data.update(
        length=vehicle.length,
        width=vehicle.width,
        enter=vehicle.enter,
        exit=None if math.isinf(vehicle.exit) else vehicle.exit,
    )
    return data
