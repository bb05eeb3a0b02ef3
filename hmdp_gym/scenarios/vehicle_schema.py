"""The scenario schema's surrounding vehicles: behaviours, speed profiles, recordings, lane changes.

A vehicle is a dict of the scenario's ``vehicles`` list (see :mod:`hmdp_gym.scenarios.schema`)::

    {"name": "C", "lane": 2, "x": 40.0, "speed": 24.0, "behavior": "profile",
     "lane_changes": [[1.5, 1], [6.0, 2, 4.0]]}

``lane`` is a lane number, 0 the rightmost (``"right"`` and ``"left"`` mean 0 and 1). ``behavior``:

* ``"idm"`` (default): the Intelligent Driver Model towards a desired speed (the ``speed``
  profile), reacting to its leader; it keeps its lane unless ``lane_changes`` script one;
* ``"mobil"``: the IDM with highway-env's MOBIL lane-change decision (``politeness``,
  ``lane_change_gain`` [m/s²], ``lane_change_max_braking`` [m/s²]; highway-env's defaults 0, 0.2,
  2), changing lanes by itself;
* ``"profile"``: follows its speed profile exactly and reacts to nothing; it changes lanes where
  ``lane_changes`` say;
* ``"replay"``: a recorded vehicle, ``trajectory`` ``[[t, x, v], ...]`` or ``[[t, x, v, y], ...]``
  [s, m, m/s, m] (``y``: its centre's lateral position, lane k's centre at k lane widths) instead
  of ``x`` and ``speed``; it is on the road from its first sample to its last, or with ``exit:
  null`` past its last (a recording's vehicle that goes on past the scenario's ``recording_end``).

A scripted lane change ``[t, lane]`` or ``[t, lane, duration]`` [s, -, s] moves the vehicle's
centre to the lane's centre along a quintic path begun at ``t`` (one lane at a time; a change ends
before the next begins); MOBIL's and scripted changes last ``lane_change_duration`` unless given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from hmdp_gym.constants import IDM_MAX_ACCELERATION, LANE_WIDTH, MAX_SPEED, VEHICLE_LENGTH, VEHICLE_WIDTH

LANE_NAMES = ("right", "left")
"""The names lanes 0 and 1 may go by (the two lanes of the paper's road)."""
BEHAVIORS = ("idm", "mobil", "profile", "replay")
SCRIPTED = ("idm", "profile")
"""Behaviours that may carry scripted ``lane_changes``."""
MAX_VEHICLE_LENGTH = 30.0
"""Longest vehicle a scenario may hold [m]."""
LANE_CHANGE_DURATION = 3.0
"""Default duration of a surrounding vehicle's lane change [s]."""
LANE_CHANGE_DURATIONS = (1.0, 10.0)
"""Bounds of a surrounding vehicle's lane-change duration [s]."""
MOBIL_DEFAULTS = {"politeness": 0.0, "lane_change_gain": 0.2, "lane_change_max_braking": 2.0}
"""highway-env's ``IDMVehicle`` MOBIL parameters: politeness [-], the least acceleration gain of a
change [m/s²], the hardest braking a change may impose on the new follower [m/s²]."""


class SchemaError(ValueError):
    """A scenario field that is not valid; the message starts with the field's path."""


def fail(path: str, message: str) -> None:
    raise SchemaError(f"{path}: {message}")


def number(
    value: Any, path: str, *, low: float | None = None, high: float | None = None, positive: bool = False
) -> float:
    """A finite number, checked against its bounds; errors name ``path``."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        fail(path, f"expected a number, got {value!r}")
    value = float(value)
    if math.isnan(value) or math.isinf(value):
        fail(path, f"expected a finite number, got {value!r}")
    if positive and value <= 0:
        fail(path, f"must be > 0, got {value!r}")
    if low is not None and value < low:
        fail(path, f"must be >= {low}, got {value!r}")
    if high is not None and value > high:
        fail(path, f"must be <= {high}, got {value!r}")
    return value


def speed(value: Any, path: str) -> float:
    """A speed in [0, MAX_SPEED] [m/s]."""
    value = number(value, path, low=0.0)
    if value > MAX_SPEED:
        fail(path, f"must be <= {MAX_SPEED} m/s, got {value!r}")
    return value


def check_keys(obj: Any, path: str, required: set[str], optional: set[str]) -> None:
    if not isinstance(obj, dict):
        fail(path, f"expected an object, got {type(obj).__name__}")
    for key in obj:
        if key not in required | optional:
            fail(f"{path}.{key}", f"unknown field, expected one of {sorted(required | optional)}")
    for key in sorted(required):
        if key not in obj:
            fail(f"{path}.{key}", "missing required field")


def lane_number(value: Any, path: str, lanes_count: int) -> int:
    """A lane: its number 0..lanes_count-1, or ``"right"`` (0) / ``"left"`` (1)."""
    if value in LANE_NAMES:
        return LANE_NAMES.index(value)
    if isinstance(value, int) and not isinstance(value, bool) and 0 <= value < lanes_count:
        return value
    fail(path, f'expected a lane number 0..{lanes_count - 1} or "right" / "left", got {value!r}')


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
    """Recorded samples of a replay vehicle: times [s] (strictly increasing), centre positions [m],
    speeds [m/s] and, when recorded, lateral positions [m] (lane k's centre at k lane widths),
    interpolated linearly in between (held outside)."""

    times: tuple[float, ...]
    x: tuple[float, ...]
    speeds: tuple[float, ...]
    y: tuple[float, ...] | None = None

    def position(self, t: float) -> float:
        """x(t) [m]: the recorded position at a sample time, linear in between."""
        return float(np.interp(t, self.times, self.x))

    def lateral(self, t: float) -> float | None:
        """y(t) [m], or None if the lateral position was not recorded."""
        return None if self.y is None else float(np.interp(t, self.times, self.y))

    @property
    def profile(self) -> SpeedProfile:
        """The recorded speeds as a speed profile (a reactive vehicle's IDM desired speed)."""
        return SpeedProfile(self.times, self.speeds)


@dataclass(frozen=True)
class LaneChange:
    """A scripted lane change: begun at ``time`` [s], to ``lane``, lasting ``duration`` [s]."""

    time: float
    lane: int
    duration: float


@dataclass(frozen=True)
class Mobil:
    """A MOBIL driver's lane-change decision parameters (highway-env's ``IDMVehicle``)."""

    politeness: float = MOBIL_DEFAULTS["politeness"]
    """Weight of the other drivers' gains [-]."""
    gain: float = MOBIL_DEFAULTS["lane_change_gain"]
    """Least acceleration gain that makes a change worth it [m/s²]."""
    max_braking: float = MOBIL_DEFAULTS["lane_change_max_braking"]
    """Hardest braking a change may impose on the new follower [m/s²]."""


@dataclass(frozen=True)
class VehicleSpec:
    """One surrounding vehicle; it exists from ``enter`` to ``exit``."""

    name: str
    lane: int  # its lane at ``enter`` (0 the rightmost)
    x: float  # centre position at ``enter`` [m]
    profile: SpeedProfile
    behavior: str = "idm"
    max_acceleration: float = IDM_MAX_ACCELERATION  # IDM a_max [m/s²]
    length: float = VEHICLE_LENGTH  # [m]
    width: float = VEHICLE_WIDTH  # [m]
    enter: float = 0.0  # time it appears [s]
    exit: float = math.inf  # time it leaves [s]
    trajectory: Trajectory | None = None  # the recording of a "replay" vehicle
    lane_changes: tuple[LaneChange, ...] = ()  # scripted ("idm", "profile")
    mobil: Mobil | None = None  # the lane-change decision of a "mobil" vehicle
    lane_change_duration: float = LANE_CHANGE_DURATION  # of a MOBIL or scripted change [s]

    @property
    def initial_speed(self) -> float:
        """Speed when it enters [m/s]."""
        return self.profile.speed(self.enter)

    def present(self, t: float) -> bool:
        """Whether it is on the road at time t [s] (from ``enter`` on, gone at ``exit``)."""
        return self.enter - 1e-9 <= t < self.exit - 1e-9


VEHICLE_FIELDS = {
    "name", "behavior", "max_acceleration", "length", "width", "enter", "exit", "lane_changes",
    "lane_change_duration", *MOBIL_DEFAULTS,
}  # fmt: skip
"""Optional fields of every vehicle; ``lane`` with ``x`` and ``speed`` (``trajectory`` for replay)
come on top."""


def parse_profile(value: Any, path: str) -> SpeedProfile:
    """A number or ``[[t, v], ...]`` -> SpeedProfile; errors name ``path``."""
    if not isinstance(value, (list, tuple)):
        return SpeedProfile((0.0,), (speed(value, path),))
    if len(value) == 0:
        fail(path, "a speed profile needs at least one [t, v] breakpoint")
    times, speeds = [], []
    for i, point in enumerate(value):
        p = f"{path}[{i}]"
        if not isinstance(point, (list, tuple)) or len(point) != 2:
            fail(p, f"expected a [t, v] pair, got {point!r}")
        t = number(point[0], f"{p}[0]", low=0.0)
        if times and t <= times[-1]:
            fail(f"{p}[0]", f"profile times must be strictly increasing, got {t!r} after {times[-1]!r}")
        times.append(t)
        speeds.append(speed(point[1], f"{p}[1]"))
    return SpeedProfile(tuple(times), tuple(speeds))


def parse_trajectory(value: Any, path: str) -> Trajectory:
    """``[[t, x, v], ...]`` or ``[[t, x, v, y], ...]`` -> Trajectory; errors name ``path``."""
    if not isinstance(value, (list, tuple)):
        fail(path, f"expected a list of [t, x, v] or [t, x, v, y] samples, got {value!r}")
    if len(value) < 2:
        fail(path, f"needs at least two samples (a time span), got {value!r}")
    width = len(value[0]) if isinstance(value[0], (list, tuple)) else 0
    columns: list[list[float]] = [[], [], [], []]
    for i, sample in enumerate(value):
        p = f"{path}[{i}]"
        if not isinstance(sample, (list, tuple)) or len(sample) not in (3, 4) or len(sample) != width:
            fail(p, f"expected a [t, x, v] or [t, x, v, y] sample like the first, got {sample!r}")
        t = number(sample[0], f"{p}[0]", low=0.0)
        if columns[0] and t <= columns[0][-1]:
            fail(f"{p}[0]", f"sample times must be strictly increasing, got {t!r} after {columns[0][-1]!r}")
        columns[0].append(t)
        columns[1].append(number(sample[1], f"{p}[1]"))
        columns[2].append(speed(sample[2], f"{p}[2]"))
        if width == 4:
            columns[3].append(number(sample[3], f"{p}[3]"))
    times, xs, speeds, ys = (tuple(c) for c in columns)
    return Trajectory(times, xs, speeds, ys if width == 4 else None)


def _lane_changes(raw: Any, p: str, lane: int, lanes_count: int, duration: float) -> tuple[LaneChange, ...]:
    """``[[t, lane], ...]`` or ``[[t, lane, duration], ...]``: one lane at a time, in order."""
    if not isinstance(raw, (list, tuple)):
        fail(p, f"expected a list of [t, lane] or [t, lane, duration], got {raw!r}")
    changes: list[LaneChange] = []
    for i, item in enumerate(raw):
        q = f"{p}[{i}]"
        if not isinstance(item, (list, tuple)) or len(item) not in (2, 3):
            fail(q, f"expected [t, lane] or [t, lane, duration], got {item!r}")
        t = number(item[0], f"{q}[0]", low=0.0)
        target = lane_number(item[1], f"{q}[1]", lanes_count)
        length = number(item[2], f"{q}[2]", low=LANE_CHANGE_DURATIONS[0], high=LANE_CHANGE_DURATIONS[1]) if len(item) == 3 else duration  # fmt: skip
        if abs(target - lane) != 1:
            fail(f"{q}[1]", f"a lane change goes to a neighbouring lane of lane {lane}, got {item[1]!r}")
        if changes and t < changes[-1].time + changes[-1].duration:
            last = changes[-1]
            fail(
                f"{q}[0]",
                f"begins at {t!r} s, before the change before it ends ({last.time + last.duration!r} s)",
            )
        changes.append(LaneChange(t, target, length))
        lane = target
    return tuple(changes)


def _mobil(raw: dict, p: str, behavior: str) -> Mobil | None:
    given = [key for key in MOBIL_DEFAULTS if key in raw]
    if behavior != "mobil":
        if given:
            fail(f"{p}.{given[0]}", 'only a "mobil" vehicle has MOBIL parameters')
        return None
    politeness = number(
        raw.get("politeness", MOBIL_DEFAULTS["politeness"]), f"{p}.politeness", low=0.0, high=1.0
    )
    gain = number(
        raw.get("lane_change_gain", MOBIL_DEFAULTS["lane_change_gain"]), f"{p}.lane_change_gain", low=0.0
    )
    braking = number(
        raw.get("lane_change_max_braking", MOBIL_DEFAULTS["lane_change_max_braking"]),
        f"{p}.lane_change_max_braking",
        positive=True,
        high=10.0,
    )
    return Mobil(politeness, gain, braking)


def parse_vehicle(raw: Any, p: str, default_name: str, lanes_count: int) -> VehicleSpec:
    """Validate one vehicle dict at path ``p`` and build its :class:`VehicleSpec`."""
    behavior = raw.get("behavior", "idm") if isinstance(raw, dict) else None
    replay = behavior == "replay"
    check_keys(raw, p, {"lane", "trajectory"} if replay else {"lane", "x", "speed"}, VEHICLE_FIELDS)
    if behavior not in BEHAVIORS:
        fail(f"{p}.behavior", f"expected one of {', '.join(map(repr, BEHAVIORS))}, got {behavior!r}")
    max_acc = number(
        raw.get("max_acceleration", IDM_MAX_ACCELERATION), f"{p}.max_acceleration", positive=True
    )
    if max_acc > 10.0:
        fail(f"{p}.max_acceleration", f"must be <= 10 m/s², got {max_acc!r}")
    if "max_acceleration" in raw and behavior == "profile":
        fail(
            f"{p}.max_acceleration",
            'only an "idm", "mobil" or "replay" vehicle has an IDM maximum acceleration',
        )
    vehicle_name = raw.get("name", default_name)
    if not isinstance(vehicle_name, str):
        fail(f"{p}.name", f"expected a string, got {vehicle_name!r}")
    lane = lane_number(raw["lane"], f"{p}.lane", lanes_count)
    duration = number(
        raw.get("lane_change_duration", LANE_CHANGE_DURATION),
        f"{p}.lane_change_duration",
        low=LANE_CHANGE_DURATIONS[0],
        high=LANE_CHANGE_DURATIONS[1],
    )
    if "lane_changes" in raw and behavior not in SCRIPTED:
        fail(
            f"{p}.lane_changes",
            f'only an "idm" or "profile" vehicle has scripted lane changes, not a {behavior!r} one',
        )
    changes = _lane_changes(raw.get("lane_changes", []), f"{p}.lane_changes", lane, lanes_count, duration)
    trajectory = parse_trajectory(raw["trajectory"], f"{p}.trajectory") if replay else None
    enter, exit_ = _presence(raw, p, trajectory)
    return VehicleSpec(
        name=vehicle_name,
        lane=lane,
        x=trajectory.position(enter) if replay else number(raw["x"], f"{p}.x"),
        profile=trajectory.profile if replay else parse_profile(raw["speed"], f"{p}.speed"),
        behavior=behavior,
        max_acceleration=max_acc,
        length=_size(raw, "length", VEHICLE_LENGTH, MAX_VEHICLE_LENGTH, p),
        width=_size(raw, "width", VEHICLE_WIDTH, LANE_WIDTH, p),
        enter=enter,
        exit=exit_,
        trajectory=trajectory,
        lane_changes=changes,
        mobil=_mobil(raw, p, behavior),
        lane_change_duration=duration,
    )


def _size(raw: dict, key: str, default: float, limit: float, p: str) -> float:
    value = number(raw.get(key, default), f"{p}.{key}", positive=True)
    if value >= limit:
        fail(f"{p}.{key}", f"must be < {limit} m, got {value!r}")
    return value


def _presence(raw: dict, p: str, trajectory: Trajectory | None) -> tuple[float, float]:
    """(enter, exit) [s]; a replay vehicle's default to its trajectory's span, which must cover them."""
    first, last = (0.0, math.inf) if trajectory is None else (trajectory.times[0], trajectory.times[-1])
    enter = number(raw.get("enter", first), f"{p}.enter", low=0.0)
    exit_ = raw.get("exit", None if math.isinf(last) else last)
    exit_ = math.inf if exit_ is None else number(exit_, f"{p}.exit")
    if exit_ <= enter:
        fail(f"{p}.exit", f"must be after enter ({enter!r} s), got {exit_!r}")
    goes_on = "exit" in raw and raw["exit"] is None  # a replay vehicle on the road past its last sample
    if trajectory is not None and not (first <= enter < min(exit_, last) and (goes_on or exit_ <= last)):
        fail(
            f"{p}.trajectory",
            f"must cover the vehicle's time on the road, enter {enter!r} s to exit {exit_!r} s; "
            f"it runs from {first!r} to {last!r} s",
        )
    return enter, exit_


def vehicle_to_dict(vehicle: VehicleSpec) -> dict:
    """The schema dict of one vehicle (the inverse of :func:`parse_vehicle`)."""
    data: dict[str, Any] = {"name": vehicle.name, "lane": vehicle.lane, "behavior": vehicle.behavior}
    if vehicle.trajectory is not None:
        track = vehicle.trajectory
        columns = (track.times, track.x, track.speeds) + (() if track.y is None else (track.y,))
        data["trajectory"] = [list(sample) for sample in zip(*columns, strict=True)]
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
    if vehicle.mobil is not None:
        m = vehicle.mobil
        data.update(politeness=m.politeness, lane_change_gain=m.gain, lane_change_max_braking=m.max_braking)
    if vehicle.lane_changes:
        data["lane_changes"] = [[c.time, c.lane, c.duration] for c in vehicle.lane_changes]
    data.update(
        length=vehicle.length,
        width=vehicle.width,
        enter=vehicle.enter,
        exit=None if math.isinf(vehicle.exit) else vehicle.exit,
        lane_change_duration=vehicle.lane_change_duration,
    )
    return data
