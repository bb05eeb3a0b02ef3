"""Golden decision logs of the HMDP planners: changes meant to keep behaviour reproduce every
decision and every value bit for bit, on any machine.

``python tests/agents/planning/test_planner_golden.py`` records the log
(``tests/data/planner_golden.json``) again, only after a deliberate change of what the planners
decide.
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from agents import make_agent
from agents.evaluation.rollout import run_episode
from hmdp_gym.scenarios.generators import two_lane_settings

GOLDEN = Path(__file__).resolve().parents[2] / "data" / "planner_golden.json"
PLANNERS = ("hmdp-mpc", "hmdp-mpc-interval", "hmdp-mpc-safe")
RANDOM = {"scenario": "random", "traffic_settings": two_lane_settings()}  # the two-lane world's settings
EPISODES = [  # (label, env config, seed)
    *((f"random-{seed}", RANDOM, seed) for seed in range(6)),
    *((f"random-ideal-{seed}", {**RANDOM, "low_level": "ideal"}, seed) for seed in range(6, 9)),
    *((kind, {"scenario": "adversarial", "adversarial_kinds": kind}, 3) for kind in ("emerging-rear", "braking-lead", "closing-gap")),
    ("paper", {"scenario": "paper", "after_goal": "agent"}, 0),
]  # fmt: skip


def _bits(value: float) -> str:
    """A float's bit pattern, so -0.0, inf and the last bit all count."""
    return struct.pack("<d", float(value)).hex()


def decisions(planner: str, config: dict, seed: int) -> list[list]:
    """Per decision: the mode requested, the bit pattern of the plan's value, its feasibility."""
    env = gym.make(hmdp_gym.ENV_ID, config=config)
    episode = run_episode(env, make_agent(planner, env), seed)
    env.close()
    return [
        [step.action, _bits(step.diagnostics["value"]), bool(step.diagnostics["feasible"])]
        for step in episode.steps
    ]


def record() -> dict:
    return {
        planner: {label: decisions(planner, config, seed) for label, config, seed in EPISODES}
        for planner in PLANNERS
    }


@pytest.fixture(scope="module")
def golden() -> dict:
    return json.loads(GOLDEN.read_text())


@pytest.mark.slow
@pytest.mark.parametrize("planner", PLANNERS)
@pytest.mark.parametrize(("label", "config", "seed"), EPISODES, ids=[e[0] for e in EPISODES])
def test_the_planners_make_the_recorded_decisions(golden, planner, label, config, seed):
    assert decisions(planner, config, seed) == golden[planner][label]


def test_the_log_covers_feasible_plans_and_fallbacks(golden):
    entries = [d for planner in PLANNERS for episode in golden[planner].values() for d in episode]
    assert len(entries) > 500
    assert any(feasible for _, _, feasible in entries) and any(not feasible for _, _, feasible in entries)
    assert len({mode for mode, _, _ in entries}) == 5  # every mode is decided somewhere
    assert np.isfinite([struct.unpack("<d", bytes.fromhex(v))[0] for _, v, f in entries if f]).all()


if __name__ == "__main__":  # re-record
    GOLDEN.write_text(json.dumps(record(), separators=(",", ":")) + "\n")
    print(f"recorded {GOLDEN}", file=sys.stderr)
