"""Adversarial scenarios: seeded generators of target-lane traffic that turns against a lane change.

Every generator takes a ``numpy.random.Generator`` and returns a schema dict (see
:mod:`hmdp_gym.scenarios.schema`); timings, positions and speeds are drawn per seed, so the suite is a
family of scenarios, not one. The adversaries are ``"profile"`` vehicles: they follow a scripted,
piecewise-linear speed profile (|acceleration| <= 10 m/s², speeds 0-45 m/s) and react to nothing.

* ``emerging-rear`` (the paper's motivating figure ``autonomousovertaking2``): a vehicle far
  behind in the target lane, a little faster than the ego, surges at 9-10 m/s² just after the
  lane change could begin. Placed so that it reaches the ego's x at ``t_hit`` in 1.5-2.4 s if the
  ego initiates at t = 0 and holds its speed. At t = 0 its bumper gap exceeds d_safe (15 m) and the
  rule-based agent's minimum safety spacing (its speed advantage over a full 2.4 s lane change),
  so a rule that sees only the current speeds and accelerations judges the gap safe.
* ``braking-lead``: the target-lane lead Og, 16-26 m ahead (bumper to bumper), brakes at
  8-9.5 m/s² down to 2-6 m/s at ``t_brake`` in 0.3-1.0 s, mid-change for an ego that initiates
  at t = 0.
* ``closing-gap``: the ego aims at a gap between Og and Ob; at ``t_close`` in 0.2-0.6 s Og slows
  and Ob speeds up (6-9 m/s², by 6-10 m/s each) until the gap between them has shrunk to 6-10 m
  bumper to bumper, too short for the ego's 5 m body; then both resume their common speed.

Two families on a three-lane road (the ego in lane 0, its target lane 1, the far lane 2) make a
vehicle Oc of the far lane change into the target lane (a scripted ``lane_changes`` entry, the
quintic path of 1.5-3 s) while the target lane's gap, Og ahead and Ob behind, is wide open:

* ``cut-in``: Oc, behind the ego and 4-8 m/s faster, cuts into the target gap as the ego
  commits: it begins its 1.5-2.5 s change at 0.4-1.0 s, when an ego that initiated at t = 0 is
  already on its way, and its body would touch that ego's sideways while the two overlap
  lengthwise (its centre 3 m behind to 2 m ahead of the ego's).
* ``merge-conflict``: Oc, beside the ego (centres within 4 m), changes into the target lane at
  the same moment as the ego (beginning at 0-0.4 s, its speed within 1 m/s of the ego's): both
  bodies would enter the target lane together.

**Collisions that are unavoidable by construction cannot occur.** The ego's own lane holds only
the obstacle Or, stopped 110-160 m ahead, far enough for Braking (de = -4 m/s²) from the ego's
speed (at most 26 m/s) to stop it more than d_safe behind Or; every adversary keeps the target
lane (Oc moves from the far lane into the target lane, never further). So an ego that keeps its
lane is never hit (``tests/hmdp_gym/scenarios/test_adversarial.py`` checks it). Once
the ego has committed to the target lane, the scripted vehicles react to nothing, and a collision
may no longer be avoidable by any later decision: the suite measures whether a decision maker
commits, or aborts, in time. When a scripted follower rear-ends an ego that lies wholly in the
target lane, the env reports ``collision_at_fault = False``; the benchmark reports both counts.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from hmdp_gym.constants import D_SAFE, LANE_WIDTH, MAX_SPEED, T_QLC, VEHICLE_LENGTH, VEHICLE_WIDTH
from hmdp_gym.lateral import quintic
from hmdp_gym.scenarios.vehicle_schema import SpeedProfile
from hmdp_gym.validation import name_list

DURATION = 15.0  # episode length [s]
MAX_ACCELERATION = 10.0  # highest |acceleration| of a scripted vehicle [m/s²]
EGO_SPEED = (18.0, 26.0)  # range of the ego's initial speed [m/s]
OBSTACLE_X = (110.0, 160.0)  # range of the stopped obstacle's centre [m]


def _round(profile: list[list[float]]) -> list[list[float]]:
    return [[round(float(t), 6), round(float(v), 6)] for t, v in profile]


def _obstacle(rng: np.random.Generator) -> dict:
    return {
        "name": "Or",
        "lane": "right",
        "x": float(rng.uniform(*OBSTACLE_X)),
        "speed": 0.0,
        "behavior": "profile",
    }


def _ramp(t0: float, v0: float, v1: float, rate: float) -> list[list[float]]:
    """Breakpoints of a constant-rate speed change from ``v0`` to ``v1`` starting at ``t0`` [s, m/s]."""
    return [[t0, v0], [t0 + abs(v1 - v0) / rate, v1]]


def _pulse(v: float, t0: float, delta: float, rate: float, hold: float) -> list[list[float]]:
    """Speed ``v``, changed by ``delta`` at ``rate`` from ``t0``, held ``hold`` s, then back [s, m/s]."""
    t1 = t0 + abs(delta) / rate  # end of the first ramp [s]
    return [[0.0, v], [t0, v], [t1, v + delta], [t1 + hold, v + delta], [t1 + hold + abs(delta) / rate, v]]


def emerging_rear_scenario(rng: np.random.Generator) -> dict:
    """A fast vehicle emerges from behind in the target lane during the lane change."""
    for _ in range(100):
        ego_speed = float(rng.uniform(18.0, 22.0))
        advantage = float(rng.uniform(6.0, 9.0))  # speed over the ego's before the surge [m/s]
        v0 = ego_speed + advantage
        t_surge = float(rng.uniform(0.2, 0.5))
        acc = float(rng.uniform(9.0, 10.0))
        t_hit = float(rng.uniform(1.5, 2.4))
        v_high = MAX_SPEED
        speed = _round([[0.0, v0], *_ramp(t_surge, v0, v_high, acc)])
        profile = SpeedProfile(tuple(p[0] for p in speed), tuple(p[1] for p in speed))
        # Bumper gap such that its front reaches the ego's rear at t_hit, the ego holding its speed.
        gap = profile.distance(0.0, t_hit) - ego_speed * t_hit
        rule_mss = advantage * T_QLC  # the rule's spacing for Ob at t = 0 (no acceleration sensed) [m]
        if gap >= max(D_SAFE, rule_mss) + 2.0:
            break
    else:  # pragma: no cover - the ranges above make this unreachable
        raise RuntimeError("emerging_rear_scenario: no admissible draw")
    x_fast = -(VEHICLE_LENGTH + gap)
    og_gap = float(rng.uniform(40.0, 70.0))
    return {
        "name": "emerging-rear",
        "description": (
            f"fast rear vehicle {gap:.1f} m behind at {v0:.1f} m/s surges at {acc:.1f} m/s² from "
            f"t = {t_surge:.2f} s to {v_high:.0f} m/s, reaching the ego's x at t = {t_hit:.2f} s"
        ),
        "ego": {"lane": "right", "x": 0.0, "speed": ego_speed},
        "vehicles": [
            _obstacle(rng),
            {
                "name": "Og",
                "lane": "left",
                "x": VEHICLE_LENGTH + og_gap,
                "speed": ego_speed + float(rng.uniform(1.0, 3.0)),
                "behavior": "profile",
            },
            {"name": "Ob", "lane": "left", "x": round(x_fast, 6), "speed": speed, "behavior": "profile"},
        ],
        "duration": DURATION,
    }


def braking_lead_scenario(rng: np.random.Generator) -> dict:
    """The target-lane lead brakes hard while the ego is changing lanes behind it."""
    ego_speed = float(rng.uniform(20.0, 26.0))
    v_lead = ego_speed + float(rng.uniform(0.0, 2.0))
    gap = float(rng.uniform(16.0, 26.0))
    t_brake = float(rng.uniform(0.3, 1.0))
    decel = float(rng.uniform(8.0, 9.5))
    v_end = float(rng.uniform(2.0, 6.0))
    lead = _round([[0.0, v_lead], *_ramp(t_brake, v_lead, v_end, decel)])
    rear_gap = float(rng.uniform(45.0, 70.0))
    return {
        "name": "braking-lead",
        "description": (
            f"target-lane lead {gap:.1f} m ahead at {v_lead:.1f} m/s brakes at {decel:.1f} m/s² "
            f"from t = {t_brake:.2f} s down to {v_end:.1f} m/s"
        ),
        "ego": {"lane": "right", "x": 0.0, "speed": ego_speed},
        "vehicles": [
            _obstacle(rng),
            {
                "name": "Og",
                "lane": "left",
                "x": round(VEHICLE_LENGTH + gap, 6),
                "speed": lead,
                "behavior": "profile",
            },
            {
                "name": "Ob",
                "lane": "left",
                "x": round(-(VEHICLE_LENGTH + rear_gap), 6),
                "speed": ego_speed + float(rng.uniform(-2.0, 1.0)),
            },
        ],
        "duration": DURATION,
    }


def closing_gap_scenario(rng: np.random.Generator) -> dict:
    """The gap the ego aims at closes: the target-lane vehicles around it converge."""
    ego_speed = float(rng.uniform(20.0, 26.0))
    v_lane = ego_speed + float(rng.uniform(0.0, 2.0))
    gap_ahead = float(rng.uniform(16.0, 25.0))
    gap_behind = float(rng.uniform(16.0, 25.0))
    t_close = float(rng.uniform(0.2, 0.6))
    d_og, d_ob = float(rng.uniform(6.0, 10.0)), float(rng.uniform(6.0, 10.0))  # speed changes [m/s]
    r_og, r_ob = float(rng.uniform(6.0, 9.0)), float(rng.uniform(6.0, 9.0))  # their rates [m/s²]
    final_gap = float(rng.uniform(6.0, 10.0))
    between = gap_ahead + gap_behind + VEHICLE_LENGTH  # bumper gap between Og and Ob at t = 0 [m]
    # Closure from the two ramps alone (down and back up, up and back down), then a hold of
    # both at their changed speeds that closes the rest at d_og + d_ob m/s.
    ramps = d_og * d_og / r_og + d_ob * d_ob / r_ob
    if ramps > between - final_gap:  # the ramps alone would close too much: smaller speed changes
        scale = float(np.sqrt((between - final_gap) / ramps))
        d_og, d_ob, ramps = d_og * scale, d_ob * scale, between - final_gap
    hold = max(between - final_gap - ramps, 0.0) / (d_og + d_ob)
    og = _pulse(v_lane, t_close, -d_og, r_og, hold)
    ob = _pulse(v_lane, t_close, d_ob, r_ob, hold)
    return {
        "name": "closing-gap",
        "description": (
            f"gap of {between:.1f} m between Og and Ob closes from t = {t_close:.2f} s to {final_gap:.1f} m "
            f"(Og -{d_og:.1f} m/s at {r_og:.1f} m/s², Ob +{d_ob:.1f} m/s at {r_ob:.1f} m/s²)"
        ),
        "ego": {"lane": "right", "x": 0.0, "speed": ego_speed},
        "vehicles": [
            _obstacle(rng),
            {
                "name": "Og",
                "lane": "left",
                "x": round(VEHICLE_LENGTH + gap_ahead, 6),
                "speed": _dedupe(og),
                "behavior": "profile",
            },
            {
                "name": "Ob",
                "lane": "left",
                "x": round(-(VEHICLE_LENGTH + gap_behind), 6),
                "speed": _dedupe(ob),
                "behavior": "profile",
            },
        ],
        "duration": DURATION,
    }


def _open_target_gap(rng: np.random.Generator, ego_speed: float) -> list[dict]:
    """Og and Ob, 40-70 m ahead and behind in the target lane (lane 1): room for the ego."""
    return [
        {
            "name": "Og",
            "lane": 1,
            "x": round(VEHICLE_LENGTH + float(rng.uniform(40.0, 70.0)), 6),
            "speed": ego_speed + float(rng.uniform(0.0, 2.0)),
            "behavior": "profile",
        },
        {
            "name": "Ob",
            "lane": 1,
            "x": round(-(VEHICLE_LENGTH + float(rng.uniform(40.0, 70.0))), 6),
            "speed": ego_speed + float(rng.uniform(-2.0, 1.0)),
        },
    ]


def _three_lanes(name: str, description: str, ego_speed: float, vehicles: list[dict]) -> dict:
    return {
        "name": name,
        "description": description,
        "lanes_count": 3,
        "ego": {"lane": 0, "target_lane": 1, "x": 0.0, "speed": ego_speed},
        "vehicles": vehicles,
        "duration": DURATION,
    }


def _touch_time(t_cut: float, duration: float) -> float:
    """When the bodies of an ego changing from lane 0 to 1 from t = 0 (over T_QLC) and of a vehicle
    changing from lane 2 to 1 from ``t_cut`` (over ``duration``) first touch sideways [s]."""
    for k in range(1, 1001):
        t = 0.01 * k
        ego = LANE_WIDTH * quintic(t / T_QLC)
        other = 2.0 * LANE_WIDTH - LANE_WIDTH * quintic((t - t_cut) / duration)
        if other - ego <= VEHICLE_WIDTH:
            return t
    raise AssertionError("the two lane changes end in one lane: their bodies touch")  # pragma: no cover


def cut_in_scenario(rng: np.random.Generator) -> dict:
    """A faster far-lane vehicle from behind cuts into the target gap beside the committed ego."""
    ego_speed = float(rng.uniform(*EGO_SPEED))
    advantage = float(rng.uniform(4.0, 8.0))  # its speed over the ego's [m/s]
    t_cut = float(rng.uniform(0.4, 1.0))  # it begins its lane change [s]
    duration = float(rng.uniform(1.5, 2.5))  # of its lane change [s]
    t_touch = _touch_time(t_cut, duration)
    ahead = float(rng.uniform(-3.0, 2.0))  # its centre ahead of the ego's then (bodies overlap) [m]
    x = ahead - advantage * t_touch
    description = (
        f"far-lane vehicle {-x - VEHICLE_LENGTH:.1f} m behind, {advantage:.1f} m/s faster, cuts into "
        f"the target lane from t = {t_cut:.2f} s over {duration:.1f} s, beside an ego committed at "
        f"t = 0 by t = {t_touch:.2f} s"
    )
    cutter = {
        "name": "Oc",
        "lane": 2,
        "x": round(x, 6),
        "speed": ego_speed + advantage,
        "behavior": "profile",
        "lane_changes": [[round(t_cut, 6), 1, round(duration, 6)]],
    }
    return _three_lanes(
        "cut-in", description, ego_speed, [_obstacle(rng), *_open_target_gap(rng, ego_speed), cutter]
    )


def merge_conflict_scenario(rng: np.random.Generator) -> dict:
    """A far-lane vehicle beside the ego changes into the target lane at the same moment as it."""
    ego_speed = float(rng.uniform(*EGO_SPEED))
    speed = ego_speed + float(rng.uniform(-1.0, 1.0))
    offset = float(rng.uniform(-4.0, 4.0))  # its centre ahead of the ego's [m]
    t_change = float(rng.uniform(0.0, 0.4))
    duration = float(rng.uniform(2.0, 3.0))
    description = (
        f"far-lane vehicle {offset:+.1f} m beside the ego at {speed:.1f} m/s changes into the target "
        f"lane from t = {t_change:.2f} s over {duration:.1f} s"
    )
    merger = {
        "name": "Oc",
        "lane": 2,
        "x": round(offset, 6),
        "speed": speed,
        "behavior": "profile",
        "lane_changes": [[round(t_change, 6), 1, round(duration, 6)]],
    }
    return _three_lanes(
        "merge-conflict", description, ego_speed, [_obstacle(rng), *_open_target_gap(rng, ego_speed), merger]
    )


def _dedupe(profile: list[list[float]]) -> list[list[float]]:
    """Round the breakpoints and drop repeated times (a zero-length hold)."""
    out: list[list[float]] = []
    for t, v in _round(profile):
        if out and t <= out[-1][0]:
            out[-1] = [out[-1][0], v]
            continue
        out.append([t, v])
    return out


GENERATORS: dict[str, Callable[[np.random.Generator], dict]] = {
    "emerging-rear": emerging_rear_scenario,
    "braking-lead": braking_lead_scenario,
    "closing-gap": closing_gap_scenario,
    "cut-in": cut_in_scenario,
    "merge-conflict": merge_conflict_scenario,
}
DESCRIPTIONS = {
    "emerging-rear": "a target-lane vehicle far behind surges at 9-10 m/s² as the lane change begins",
    "braking-lead": "the target-lane lead brakes at 8-9.5 m/s² mid-change",
    "closing-gap": "the target-lane vehicles around the gap converge until it is too short",
    "cut-in": "three lanes: a faster far-lane vehicle from behind cuts into the target gap as the ego commits",
    "merge-conflict": "three lanes: a far-lane vehicle beside the ego changes into the target lane with it",
}


def adversarial_kinds() -> list[str]:
    """Names of the adversarial scenario generators."""
    return list(GENERATORS)


def describe_kind(kind: str) -> str:
    """One line describing an adversarial kind."""
    validate_kinds(kind, "kind")
    return DESCRIPTIONS[kind]


def validate_kinds(value: object, path: str = "adversarial_kinds") -> list[str]:
    """None (all), one kind or a list of kinds -> list of kinds; errors name the bad entry."""
    return name_list(value, path, adversarial_kinds, _check_kind, "a kind or a non-empty list of kinds")


def _check_kind(name: object, path: str) -> None:
    if name not in GENERATORS:
        raise ValueError(f"{path}: unknown adversarial kind {name!r}; expected one of {adversarial_kinds()}")


def adversarial_scenario(kind: str, rng: np.random.Generator | int) -> dict:
    """The schema dict of one adversarial scenario of ``kind``, drawn from ``rng`` (or a seed)."""
    validate_kinds(kind, "kind")
    if not isinstance(rng, np.random.Generator):
        rng = np.random.default_rng(rng)
    return GENERATORS[kind](rng)
