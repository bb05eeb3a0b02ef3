"""Which gaps ``hmdp-mpc-safe`` merges into: the smallest bumper gaps its fail-safe check verifies.

For a lane change at speed v, on a straight two-lane road with the obstacle far ahead, the target
lane holds a leader and a follower at the ego's speed, neither accelerating (``"profile"``
vehicles: what the check senses is exactly what they do). A gap is *accepted* when the agent's
decision on the env's first observation is the Quick lane change (``planner``), or when the
shield (:mod:`agents.rl.shield`: a first period with a verified fallback) keeps QLC in its mask
at every decision of a lane change driven to its end (``shield``). Three gaps per speed, each found by bisection to ``tolerance``:

* ``front``: bumper gap to the leader [m], with no follower;
* ``rear``: bumper gap to the follower [m], with no leader;
* ``both``: the gap between the leader's and the follower's bumpers [m], the ego centred in it,
  its own length included: the room a lane change needs in a lane of traffic.

Assumptions and model parameters are the agent's (``assumptions`` overrides them as
:class:`agents.planning.safety.SafetyAssumptions`' keyword arguments), so the table shows what an
assumption costs.

    python scripts/merge_gaps.py
    python scripts/merge_gaps.py --speeds 15 25 --assumptions '{"surprise": 2.0}'
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Sequence

import gymnasium as gym

import hmdp_gym
from agents.planning.hmdp_mpc_safe import HMDPMPCSafeAgent
from agents.planning.safety import SafetyAssumptions
from hmdp_gym.constants import MAX_SPEED, VEHICLE_LENGTH
from hmdp_gym.hmdp import Mode
from hmdp_gym.settings import LOW_LEVELS
from hmdp_gym.validation import finite_number

KINDS = ("front", "rear", "both")
DECIDERS = ("planner", "shield")
OBSTACLE_DISTANCE = 300.0
"""The stopped obstacle ahead in the ego's lane [m]: far enough never to matter."""
MAX_DECISIONS = 20
"""Decisions a lane change may take under the shield before it counts as not accepted."""
LARGEST_GAP = 200.0
"""Bisection's upper end [m]; a gap not accepted even there is reported as None."""


def gap_scenario(speed: float, front: float | None, rear: float | None) -> dict:
    """The ego at ``speed`` [m/s] in lane 0; in lane 1 a leader ``front`` [m] ahead and a follower
    ``rear`` [m] behind (bumper gaps; None: none), both at the ego's speed."""
    vehicles = [{"name": "Or", "lane": 0, "x": OBSTACLE_DISTANCE, "speed": 0.0, "behavior": "profile"}]
    if front is not None:
        vehicles.append(
            {"name": "Og", "lane": 1, "x": front + VEHICLE_LENGTH, "speed": speed, "behavior": "profile"}
        )
    if rear is not None:
        vehicles.append(
            {"name": "Ob", "lane": 1, "x": -(rear + VEHICLE_LENGTH), "speed": speed, "behavior": "profile"}
        )
    return {
        "ego": {"lane": 0, "target_lane": 1, "x": 0.0, "speed": speed},
        "vehicles": vehicles,
        "duration": 15.0,
    }


def accepted(speed: float, front: float | None, rear: float | None, decider: str = "planner",
             assumptions: dict | None = None, low_level: str = "mpc") -> bool:  # fmt: skip
    """Whether ``decider`` begins (``planner``) or allows (``shield``) the lane change now."""
    env = gym.make(
        hmdp_gym.ENV_ID, config={"scenario": gap_scenario(speed, front, rear), "low_level": low_level}
    )
    obs, _ = env.reset(seed=0)
    agent = HMDPMPCSafeAgent(env, assumptions=assumptions)
    result = agent.act(obs) == Mode.QLC if decider == "planner" else _shield_completes(env, agent.check, obs)
    env.close()
    return result


def _shield_completes(env: gym.Env, check, obs) -> bool:
    """Requesting QLC at every decision, the shield keeps it allowed until the lateral path is
    complete (Recover is allowed)."""
    for _ in range(MAX_DECISIONS):
        if not check.safe_modes(obs)[0][Mode.QLC]:
            return False
        obs, _, terminated, truncated, info = env.step(int(Mode.QLC))
        if info["action_mask"][Mode.CRUISE]:
            return not info["crashed"]
        if terminated or truncated:
            return False
    return False


def smallest_gap(speed: float, kind: str, decider: str = "planner", assumptions: dict | None = None,
                 tolerance: float = 0.5, low_level: str = "mpc") -> float | None:  # fmt: skip
    """The smallest accepted gap of ``kind`` [m] at ``speed`` [m/s] (see the module), to
    ``tolerance`` [m]; None if even :data:`LARGEST_GAP` is not accepted."""

    def ok(gap: float) -> bool:
        if kind == "front":
            return accepted(speed, gap, None, decider, assumptions, low_level)
        if kind == "rear":
            return accepted(speed, None, gap, decider, assumptions, low_level)
        side = 0.5 * (gap - VEHICLE_LENGTH)
        return accepted(speed, side, side, decider, assumptions, low_level)

    low, high = (VEHICLE_LENGTH if kind == "both" else 0.0), LARGEST_GAP
    if not ok(high):
        return None
    while high - low > tolerance:
        middle = 0.5 * (low + high)
        low, high = (low, middle) if ok(middle) else (middle, high)
    return high


def envelope(speeds: Sequence[float], decider: str = "planner", assumptions: dict | None = None,
             tolerance: float = 0.5, low_level: str = "mpc") -> list[dict]:  # fmt: skip
    """One row per speed: the speed [m/s] and the smallest gap of each of :data:`KINDS` [m]."""
    check_inputs(speeds, decider, assumptions, tolerance, low_level)
    return [
        {
            "speed": float(v),
            **{kind: smallest_gap(v, kind, decider, assumptions, tolerance, low_level) for kind in KINDS},
        }
        for v in speeds
    ]


def check_inputs(speeds: Sequence[float], decider: str, assumptions: dict | None, tolerance: float,
                 low_level: str) -> None:  # fmt: skip
    """ValueError naming the first bad argument, before any work."""
    if not speeds:
        raise ValueError("speeds: expected at least one speed")
    for i, v in enumerate(speeds):
        finite_number(f"speeds[{i}]", v, at_least=1.0, at_most=MAX_SPEED)
    if decider not in DECIDERS:
        raise ValueError(f"decider: expected one of {list(DECIDERS)}, got {decider!r}")
    SafetyAssumptions.from_kwargs(assumptions or {})
    finite_number("tolerance", tolerance, at_least=0.01)
    if low_level not in LOW_LEVELS:
        raise ValueError(f"low_level: expected one of {list(LOW_LEVELS)}, got {low_level!r}")


def markdown(rows: list[dict]) -> str:
    """The envelope as a markdown table [m]."""
    lines = [
        "| speed [m/s] | front alone [m] | rear alone [m] | leader to follower [m] |",
        "|---|---|---|---|",
    ]
    for row in rows:
        cells = ["-" if row[k] is None else f"{row[k]:.1f}" for k in KINDS]
        lines.append(f"| {row['speed']:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--speeds", type=float, nargs="+", default=[10.0, 15.0, 20.0, 25.0, 30.0], help="[m/s]"
    )
    parser.add_argument("--decider", choices=DECIDERS, default="planner", help="who accepts the gap")
    parser.add_argument(
        "--assumptions", type=json.loads, default=None, help="SafetyAssumptions overrides (JSON)"
    )
    parser.add_argument("--tolerance", type=float, default=0.5, help="bisection tolerance [m]")
    parser.add_argument("--low-level", choices=LOW_LEVELS, default="mpc")
    args = parser.parse_args(argv)
    try:
        rows = envelope(args.speeds, args.decider, args.assumptions, args.tolerance, args.low_level)
    except ValueError as error:
        parser.error(str(error))
    print(f"smallest gaps {args.decider} accepts (equal speeds, low level {args.low_level!r}, "
          f"assumptions {args.assumptions or 'default'}):")  # fmt: skip
    print(markdown(rows))
    return 0
