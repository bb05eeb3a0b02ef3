"""Named scenarios: the paper's case study, seeded random traffic and nominal scenarios.

Every generator returns a schema dict (see :mod:`hmdp_gym.scenarios.schema`), so any scenario the
package draws can be written to a JSON file and replayed. Randomness comes only from the
``numpy.random.Generator`` passed in, which the env seeds from ``reset(seed=...)``.

Two-lane random traffic settings are named ``"<density>-<surge>-<obstacle>"`` (18 in all, see
:func:`two_lane_settings` and :func:`describe_two_lane_setting`; :mod:`hmdp_gym.scenarios.random_traffic`
lists them with the multi-lane ones):

* density of the target lane: ``sparse`` (bumper gaps 55–90 m), ``medium`` (35–55 m),
  ``dense`` (22–35 m);
* surge of the nearest target-lane vehicle behind the ego (an IDM driver whose desired speed
  jumps): ``calm`` (none), ``moderate`` (+8 m/s desired, a_max 3 m/s², for 3 s), ``sudden``
  (+15 m/s desired, a_max 8 m/s², for 1–2 s); the surge starts 0–3 s into the episode;
* the obstacle ahead of the ego in its lane: ``stopped`` (0 m/s, 90–160 m ahead) or ``slow``
  (an IDM vehicle at 6–12 m/s, 50–100 m ahead), never closer than the ego can stop behind it at
  4 m/s² with 20 m to spare (so hitting it is never unavoidable by construction).

All surrounding vehicles of random scenarios are IDM drivers that brake for their leader
(bounded at 9 m/s²), so none rear-ends a vehicle that keeps its lane.
"""

from __future__ import annotations

import itertools

import numpy as np

from hmdp_gym.constants import VEHICLE_LENGTH

DENSITIES = {"sparse": (55.0, 90.0), "medium": (35.0, 55.0), "dense": (22.0, 35.0)}  # gaps [m]
SURGES = {
    "calm": None,
    "moderate": {"delta_speed": 8.0, "max_acceleration": 3.0, "length": (3.0, 3.0)},
    "sudden": {"delta_speed": 15.0, "max_acceleration": 8.0, "length": (1.0, 2.0)},
}
OBSTACLES = ("stopped", "slow")
RANDOM_DURATION = 15.0  # [s]
BRAKING = 4.0  # deceleration the obstacle's distance allows for, |de| [m/s²]
STOP_GAP = 20.0  # bumper gap left after such a stop: d_safe (15 m) plus 5 m [m]


def two_lane_settings() -> list[str]:
    """The names of the 18 two-lane random traffic settings, density x surge x obstacle."""
    return ["-".join(parts) for parts in itertools.product(DENSITIES, SURGES, OBSTACLES)]


def describe_two_lane_setting(name: str) -> str:
    """One line describing a two-lane traffic setting."""
    density, surge, obstacle = _split_setting(name, "traffic_setting")
    low, high = DENSITIES[density]
    text = f"target-lane gaps {low:.0f}-{high:.0f} m; "
    if SURGES[surge] is None:
        text += "no surge; "
    else:
        s = SURGES[surge]
        text += f"rear vehicle surges +{s['delta_speed']:.0f} m/s at up to {s['max_acceleration']:.0f} m/s²; "
    text += "stopped obstacle ahead" if obstacle == "stopped" else "slow IDM obstacle ahead"
    return text


def _split_setting(name: object, path: str) -> tuple[str, str, str]:
    parts = name.split("-") if isinstance(name, str) else []
    if len(parts) != 3 or parts[0] not in DENSITIES or parts[1] not in SURGES or parts[2] not in OBSTACLES:
        raise ValueError(f"{path}: unknown traffic setting {name!r}; expected one of {two_lane_settings()}")
    return parts[0], parts[1], parts[2]


def paper_scenario() -> dict:
    """The case study of paper section 5.2 (numbers the paper's missing figures left open).

    Or stands 150 m ahead; Og drives 30 m/s, 25 m ahead in the target lane; Ob drives 23 m/s,
    22 m behind, surges at +7 m/s² from 0.4 s to 1.4 s (to 30 m/s) and eases back at −10 m/s²
    to 22 m/s by 2.2 s. Positions are vehicle centres; the gaps to Og and Ob are 20 m and 17 m
    bumper to bumper.
    """
    return {
        "name": "paper",
        "ego": {"lane": "right", "x": 0.0, "speed": 25.0},
        "vehicles": [
            {"name": "Or", "lane": "right", "x": 150.0, "speed": 0.0, "behavior": "profile"},
            {"name": "Og", "lane": "left", "x": 25.0, "speed": 30.0, "behavior": "profile"},
            {
                "name": "Ob",
                "lane": "left",
                "x": -22.0,
                "speed": [[0.0, 23.0], [0.4, 23.0], [1.4, 30.0], [2.2, 22.0]],
                "behavior": "profile",
            },
        ],
        "duration": 11.0,
    }


def two_lane_scenario(rng: np.random.Generator, setting: str) -> dict:
    """Seeded random traffic of one two-lane setting: an obstacle ahead, a platoon in the target lane."""
    density, surge, obstacle = _split_setting(setting, "traffic_setting")
    ego_speed = float(rng.uniform(20.0, 28.0))
    vehicles = []
    if obstacle == "stopped":
        or_speed = 0.0
        or_x = obstacle_position(float(rng.uniform(90, 160)), ego_speed, or_speed)
        vehicles.append({"name": "Or", "lane": "right", "x": or_x, "speed": or_speed, "behavior": "profile"})
    else:
        draw = float(rng.uniform(50, 100))
        or_speed = float(rng.uniform(6, 12))
        vehicles.append(
            {
                "name": "Or",
                "lane": "right",
                "x": obstacle_position(draw, ego_speed, or_speed),
                "speed": or_speed,
            }
        )
    # Followers in the ego's lane.
    x = 0.0
    for k in range(int(rng.integers(1, 3))):
        x -= VEHICLE_LENGTH + float(rng.uniform(25.0, 50.0))
        vehicles.append(
            {"name": f"F{k}", "lane": "right", "x": x, "speed": ego_speed + float(rng.uniform(-2, 1))}
        )
    # The target-lane platoon, placed around the ego from 160 m behind to 200 m ahead.
    low, high = DENSITIES[density]
    xs = []
    x = float(rng.uniform(-160.0, -160.0 + high))
    while x < 200.0:
        xs.append(x)
        x += VEHICLE_LENGTH + float(rng.uniform(low, high))
    platoon_speed = float(rng.uniform(24.0, 31.0))
    behind = [i for i, xi in enumerate(xs) if xi < 0.0]
    rear = behind[-1] if behind else None
    for i, xi in enumerate(xs):
        vehicle = {
            "name": f"L{i}",
            "lane": "left",
            "x": xi,
            "speed": platoon_speed + float(rng.uniform(-1.5, 1.5)),
        }
        if i == rear and SURGES[surge] is not None:
            vehicle.update(_surge(rng, vehicle["speed"], SURGES[surge]))
            vehicle["name"] = "Ob"
        vehicles.append(vehicle)
    return {
        "name": setting,
        "ego": {"lane": "right", "x": 0.0, "speed": ego_speed},
        "vehicles": vehicles,
        "duration": RANDOM_DURATION,
    }


def obstacle_position(drawn: float, ego_speed: float, obstacle_speed: float) -> float:
    """The obstacle's centre [m]: as drawn, but never closer than the ego can stop behind it.

    Braking at BRAKING (the HMDP's de) from the start must leave STOP_GAP bumper to bumper, so
    a collision with the obstacle is never unavoidable by construction.
    """
    closing = max(ego_speed - obstacle_speed, 0.0)
    needed = VEHICLE_LENGTH + (closing * closing) / (2.0 * BRAKING) + STOP_GAP
    return max(drawn, needed)


def _surge(rng: np.random.Generator, speed: float, surge: dict) -> dict:
    start = float(rng.uniform(0.0, 3.0))
    length = float(rng.uniform(*surge["length"]))
    high = min(speed + surge["delta_speed"], 44.0)
    profile = [
        [0.0, speed],
        [start, speed],
        [start + 0.1, high],
        [start + length, high],
        [start + length + 0.1, speed],
    ]
    if start < 1e-6:
        profile = profile[1:]
    return {"speed": [[round(t, 6), v] for t, v in profile], "max_acceleration": surge["max_acceleration"]}


def nominal_scenario(rng: np.random.Generator) -> dict:
    """Seeded scenario whose vehicles move exactly as the planner's model predicts.

    Every other vehicle follows a constant-acceleration speed profile (a "profile" vehicle, no
    reactions) whose acceleration is visible at t = 0, so the double-integrator prediction with
    sensed accelerations is exact; speeds stay above 1 m/s over the whole episode.
    """
    duration = 15.0
    ego_speed = float(rng.uniform(20.0, 28.0))
    vehicles = [
        {
            "name": "Or",
            "lane": "right",
            "x": float(rng.uniform(130.0, 180.0)),
            "speed": 0.0,
            "behavior": "profile",
        }
    ]
    ob_gap = float(rng.uniform(5.0, 40.0))
    og_gap = float(rng.uniform(5.0, 60.0))
    for name, x, speed in (
        ("Ob", -(VEHICLE_LENGTH + ob_gap), ego_speed - float(rng.uniform(0.0, 5.0))),
        ("Og", VEHICLE_LENGTH + og_gap, ego_speed + float(rng.uniform(0.0, 5.0))),
    ):
        acc = float(rng.uniform(-0.3, 0.3))
        end = max(speed + acc * duration, 1.0)
        vehicles.append(
            {
                "name": name,
                "lane": "left",
                "x": x,
                "speed": [[0.0, speed], [duration, end]],
                "behavior": "profile",
            }
        )
    return {
        "name": "nominal",
        "ego": {"lane": "right", "x": 0.0, "speed": ego_speed},
        "vehicles": vehicles,
        "duration": duration,
    }
