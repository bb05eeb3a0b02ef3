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
``"profile"`` (the speed follows the profile exactly and reacts to nothing). An IDM vehicle may
set ``max_acceleration`` [m/s²] (its IDM a_max, default 3: a surging driver has more).

Every error is a ``ValueError`` whose message starts with the path of the bad field.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hmdp_gym.constants import IDM_MAX_ACCELERATION, MAX_SPEED, VEHICLE_LENGTH

LANES = ("right", "left")
"""Lane names; the index is the lane's number in the env (0 = right = original lane)."""
BEHAVIORS = ("idm", "profile")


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
        return float(np.interp(t, self.times, self.speeds))

    def distance(self, t0: float, t1: float) -> float:
        """∫ v dt over [t0, t1] [m], exact for the piecewise-linear profile."""
        knots = [t0, *(t for t in self.times if t0 < t < t1), t1]
        speeds = np.interp(knots, self.times, self.speeds)
        return float(np.sum(np.diff(knots) * (speeds[1:] + speeds[:-1]) / 2.0))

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
class VehicleSpec:
    """One surrounding vehicle at t = 0."""

    name: str
    lane: int  # 0 right, 1 left
    x: float  # centre position [m]
    profile: SpeedProfile
    behavior: str = "idm"
    max_acceleration: float = IDM_MAX_ACCELERATION  # IDM a_max [m/s²]

    @property
    def initial_speed(self) -> float:
        return self.profile.speed(0.0)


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
    _check_keys(data, path, {"ego", "vehicles"}, {"duration", "name", "description"})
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
    vehicles = []
    for i, raw in enumerate(data["vehicles"]):
        p = f"{path}.vehicles[{i}]"
        _check_keys(raw, p, {"lane", "x", "speed"}, {"name", "behavior", "max_acceleration"})
        behavior = raw.get("behavior", "idm")
        if behavior not in BEHAVIORS:
            _fail(f"{p}.behavior", f'expected "idm" or "profile", got {behavior!r}')
        max_acc = _number(
            raw.get("max_acceleration", IDM_MAX_ACCELERATION), f"{p}.max_acceleration", positive=True
        )
        if max_acc > 10.0:
            _fail(f"{p}.max_acceleration", f"must be <= 10 m/s², got {max_acc!r}")
        if "max_acceleration" in raw and behavior != "idm":
            _fail(f"{p}.max_acceleration", 'only an "idm" vehicle has an IDM maximum acceleration')
        vehicle_name = raw.get("name", f"V{i}")
        if not isinstance(vehicle_name, str):
            _fail(f"{p}.name", f"expected a string, got {vehicle_name!r}")
        vehicles.append(
            VehicleSpec(
                name=vehicle_name,
                lane=_lane(raw["lane"], f"{p}.lane"),
                x=_number(raw["x"], f"{p}.x"),
                profile=parse_profile(raw["speed"], f"{p}.speed"),
                behavior=behavior,
                max_acceleration=max_acc,
            )
        )
    _check_overlaps(ego_x, vehicles, path)
    return Scenario(
        ego_x=ego_x,
        ego_speed=ego_speed,
        vehicles=tuple(vehicles),
        duration=duration,
        name=str(data.get("name", name)),
    )


def _check_overlaps(ego_x: float, vehicles: list[VehicleSpec], path: str) -> None:
    """Vehicles in one lane closer than a vehicle length, centre to centre, overlap at t = 0."""
    bodies = [("ego", 0, ego_x)] + [(f"{path}.vehicles[{i}]", v.lane, v.x) for i, v in enumerate(vehicles)]
    for i, (name_i, lane_i, x_i) in enumerate(bodies):
        for name_j, lane_j, x_j in bodies[:i]:
            if lane_i == lane_j and abs(x_i - x_j) < VEHICLE_LENGTH:
                other = f"{path}.ego" if name_j == "ego" else name_j
                _fail(
                    f"{name_i}.x",
                    f"overlaps {other} at t = 0 ({x_i!r} vs {x_j!r}, closer than {VEHICLE_LENGTH} m)",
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

    def speed(profile: SpeedProfile):
        if len(profile.times) == 1 and profile.times[0] == 0.0:
            return profile.speeds[0]
        return [[t, v] for t, v in zip(profile.times, profile.speeds, strict=True)]

    return {
        "name": scenario.name,
        "ego": {"lane": "right", "x": scenario.ego_x, "speed": scenario.ego_speed},
        "vehicles": [
            {
                "name": v.name,
                "lane": LANES[v.lane],
                "x": v.x,
                "speed": speed(v.profile),
                "behavior": v.behavior,
            }
            | ({"max_acceleration": v.max_acceleration} if v.behavior == "idm" else {})
            for v in scenario.vehicles
        ],
        "duration": scenario.duration,
    }
