"""Random traffic on three- and four-lane roads: MOBIL drivers, and cut-ins into the target lane.

Settings are named ``"<lanes>-<density>-<traffic>-<obstacle>"`` (8 in all, see
:func:`multilane_settings`), in the spirit of the two-lane ``"<density>-<surge>-<obstacle>"`` ones
of :mod:`hmdp_gym.scenarios.generators`:

* ``3lane`` or ``4lane``: the road; the ego starts in an outer lane and changes towards the middle
  (to its left or its right), or on four lanes half the time in a middle lane, changing towards
  the other: there is always a lane beyond the target lane;
* density of the target lane: ``medium`` (bumper gaps 35–55 m) or ``dense`` (22–35 m), the other
  lanes' gaps drawn from the same range;
* ``mobil``: every vehicle but the obstacle is a MOBIL driver (highway-env's IDM and MOBIL), free
  to change lanes, the ego's lane and the target lane included; ``cutin``: IDM drivers that keep
  their lanes, and one that cuts from the lane beyond the target lane into the target lane, 10–45 m
  ahead of or behind the ego, at 0.5–4 s, over 2–4 s (an IDM driver longitudinally, so it brakes
  for what is ahead of it);
* the obstacle ahead of the ego in its lane: ``stopped`` on three lanes, ``slow`` on four, placed as
  in the two-lane settings (never closer than a 4 m/s² stop allows, with 20 m to spare).

Every vehicle but the cut-in reacts to what is ahead of it, the ego included; MOBIL drivers do not
change into a gap that would make the ego, or anyone, brake harder than 2 m/s².
"""

from __future__ import annotations

import itertools

import numpy as np

from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.scenarios.generators import DENSITIES, RANDOM_DURATION, obstacle_position

ROADS = {"3lane": 3, "4lane": 4}
MULTILANE_DENSITIES = ("medium", "dense")
TRAFFIC = ("mobil", "cutin")
ROAD_OBSTACLE = {"3lane": "stopped", "4lane": "slow"}
"""Each road's obstacle ahead of the ego."""
CUT_IN_DURATION = (2.0, 4.0)
"""Range of the cut-in's lateral manoeuvre [s]."""
CUT_IN_TIME = (0.5, 4.0)
"""Range of when the cut-in begins [s]."""
CUT_IN_OFFSET = (10.0, 45.0)
"""Range of the cut-in vehicle's distance ahead of or behind the ego at t = 0 [m]."""
PLATOON = (-160.0, 200.0)
"""Stretch of road the lanes' traffic covers, relative to the ego [m]."""


def multilane_settings() -> list[str]:
    """The names of the 8 multi-lane settings: road x density x traffic (the road fixes the obstacle)."""
    return [
        f"{road}-{density}-{traffic}-{ROAD_OBSTACLE[road]}"
        for road, density, traffic in itertools.product(ROADS, MULTILANE_DENSITIES, TRAFFIC)
    ]


def is_multilane_setting(name: object) -> bool:
    return isinstance(name, str) and name in multilane_settings()


def describe_multilane_setting(name: str) -> str:
    """One line describing a multi-lane setting."""
    road, density, traffic, obstacle = name.split("-")
    low, high = DENSITIES[density]
    kind = (
        "MOBIL drivers that change lanes"
        if traffic == "mobil"
        else "a cut-in from the far lane into the target lane"
    )
    return f"{ROADS[road]} lanes, gaps {low:.0f}-{high:.0f} m; {kind}; {obstacle} obstacle ahead"


def _lanes(rng: np.random.Generator, lanes_count: int) -> tuple[int, int]:
    """(ego lane, target lane), always with a lane beyond the target: from an outer lane towards
    the middle, or on four lanes from a middle lane towards the other middle lane."""
    if lanes_count == 4 and rng.random() < 0.5:
        lane = int(rng.integers(1, 3))
        return lane, 3 - lane
    return (0, 1) if rng.random() < 0.5 else (lanes_count - 1, lanes_count - 2)


def _lane_traffic(rng, lane: int, density: str, speed: float, behavior: str, prefix: str, skip) -> list[dict]:
    """A platoon over PLATOON in ``lane``, the ego's body kept clear of (``skip``: ego-lane stretch)."""
    low, high = DENSITIES[density]
    vehicles, x = [], float(rng.uniform(PLATOON[0], PLATOON[0] + high))
    while x < PLATOON[1]:
        if not skip(x):
            vehicles.append({"name": f"{prefix}{len(vehicles)}", "lane": lane, "x": round(x, 6),
                             "speed": round(speed + float(rng.uniform(-1.5, 1.5)), 6), "behavior": behavior})  # fmt: skip
        x += VEHICLE_LENGTH + float(rng.uniform(low, high))
    return vehicles


def _cut_in(rng, vehicles: list[dict], far: int, target: int) -> None:
    """Make the far-lane vehicle nearest a drawn offset from the ego cut into the target lane."""
    offset = float(rng.uniform(*CUT_IN_OFFSET)) * (1.0 if rng.random() < 0.5 else -1.0)
    candidates = [v for v in vehicles if v["lane"] == far]
    if not candidates:
        return
    chosen = min(candidates, key=lambda v: abs(v["x"] - offset))
    start = round(float(rng.uniform(*CUT_IN_TIME)), 6)
    chosen.update(name="C", lane_changes=[[start, target, round(float(rng.uniform(*CUT_IN_DURATION)), 6)]])


def multilane_scenario(rng: np.random.Generator, setting: str) -> dict:
    """Seeded random traffic of one multi-lane setting (a schema dict)."""
    road, density, traffic, obstacle = setting.split("-")
    lanes_count = ROADS[road]
    ego_lane, target = _lanes(rng, lanes_count)
    direction = target - ego_lane
    ego_speed = float(rng.uniform(20.0, 28.0))
    behavior = "mobil" if traffic == "mobil" else "idm"
    vehicles = [_obstacle(rng, ego_lane, obstacle, ego_speed)]
    x = 0.0
    for k in range(int(rng.integers(1, 3))):  # followers in the ego's lane
        x -= VEHICLE_LENGTH + float(rng.uniform(25.0, 50.0))
        vehicles.append({"name": f"F{k}", "lane": ego_lane, "x": round(x, 6),
                         "speed": round(ego_speed + float(rng.uniform(-2, 1)), 6), "behavior": behavior})  # fmt: skip
    for lane in range(lanes_count):
        if lane == ego_lane:
            continue
        speed = float(rng.uniform(24.0, 31.0))
        vehicles += _lane_traffic(rng, lane, density, speed, behavior, f"L{lane}.", lambda _: False)
    if traffic == "cutin":
        _cut_in(rng, vehicles, target + direction, target)
    return {
        "name": setting,
        "lanes_count": lanes_count,
        "ego": {"lane": ego_lane, "target_lane": target, "x": 0.0, "speed": round(ego_speed, 6)},
        "vehicles": vehicles,
        "duration": RANDOM_DURATION,
    }


def _obstacle(rng: np.random.Generator, lane: int, kind: str, ego_speed: float) -> dict:
    if kind == "stopped":
        x = obstacle_position(float(rng.uniform(90, 160)), ego_speed, 0.0)
        return {"name": "Or", "lane": lane, "x": round(x, 6), "speed": 0.0, "behavior": "profile"}
    speed = float(rng.uniform(6, 12))
    x = obstacle_position(float(rng.uniform(50, 100)), ego_speed, speed)
    return {"name": "Or", "lane": lane, "x": round(x, 6), "speed": round(speed, 6)}
