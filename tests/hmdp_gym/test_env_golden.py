"""Golden record of whole ``hmdp-lane-change-v0`` episodes: every speed-up of the env must keep them bit for bit.

``tests/data/env_golden.npz`` holds seeded episodes under the default config (MPC low level,
emergency braking, the post-goal window on IDM) and under others (ideal low level, adversarial
scenarios, recorded CommonRoad traffic in both replay modes, ``after_goal="agent"``, the paper's
scenario with ``record_low_level``), driven by deterministic policies that go through every mode:
a scripted one (Acceleration, Cruise up to the obstacle, Braking behind it, QLC, an abandon by
Return, QLC again, Recover) and one that holds random valid modes. For every episode it keeps

* every low-level step (T_l): time, the ego's state and acceleration, the mode, and a 64-bit
  BLAKE2b digest of every traffic vehicle's position, speed, sensed acceleration, presence and
  crash flag (the full traffic would be 2/3 of the file; the observations hold the nearest);
* every decision: the observation, reward, terminated, truncated and the whole ``info`` (as
  JSON, whose floats are written with ``repr`` and so keep every bit; the env's ``info`` may have
  gained keys since, and lanes are numbers now: :func:`holds_the_record`).

``test_episodes_reproduce_the_record`` replays the recorded actions and compares all of it bit
for bit; ``tests/test_portability.py`` replays the record with the CPU's run-time choices taken
away. A deliberate change of behaviour means re-recording, at a commit whose env is trusted:
``python tests/hmdp_gym/test_env_golden.py``.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from hmdp_gym.hmdp import Mode
from hmdp_gym.observation import EGO_FEATURES, N_EGO, N_VEHICLE, VEHICLE_FEATURES, decode
from hmdp_gym.scenarios.generators import two_lane_settings
from hmdp_gym.scenarios.vehicle_schema import LANE_NAMES

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "env_golden.npz"
REAL_SITUATIONS = {"USA_US101-3_1_T-1/394": 0, "USA_US101-3_1_T-1/397": 1}
"""The recorded situations replayed, with the seed of their script (a change that reaches the goal
on the reactive replay); their scenario dicts are stored in the record."""
RANDOM = {"scenario": "random", "traffic_settings": two_lane_settings()}
"""The random scenarios of the two-lane world (the record was made before the multi-lane settings)."""
ADVERSARIAL = {
    "scenario": "adversarial",
    "adversarial_kinds": ["emerging-rear", "braking-lead", "closing-gap"],
}
"""The two-lane adversarial families (the record was made before the three-lane ones)."""
CASES = (
    [("default", RANDOM, seed, policy) for seed in range(8) for policy in ("script", "hold")]
    + [("ideal", {**RANDOM, "low_level": "ideal"}, seed, "script") for seed in range(3)]
    + [("adversarial", ADVERSARIAL, seed, policy) for seed in range(4) for policy in ("script", "hold")]
    + [("after-goal-agent", {**RANDOM, "after_goal": "agent"}, seed, "script") for seed in (1, 5)]
    + [("paper", {"scenario": "paper", "record_low_level": True}, 0, "script")]
    + [(f"real:{name}", {"replay": replay}, seed, "script") for name, seed in REAL_SITUATIONS.items() for replay in ("reactive", "log")]
)  # fmt: skip
"""(label, env config, seed, policy) of the recorded episodes; ``real:NAME`` adds the recorded scenario."""
LOW_LEVEL_SCALARS = 7
"""Per low-level step: time [s], ego x [m], lat [m], heading [rad], speed [m/s], acceleration [m/s²], mode."""


class ScriptedPolicy:
    """Acceleration, Cruise until Or is near, Braking behind it, QLC, Return, QLC again, Recover.

    Thresholds are drawn from the episode's seed; requests follow the script whether or not the
    mask allows them (a refused request is part of what is recorded).
    """

    def __init__(self, seed: int, lane_width: float) -> None:
        rng = np.random.default_rng(seed)
        self.lane_width = lane_width
        self.accelerate = int(rng.integers(1, 3))  # decisions of Acceleration
        self.brake_gap = float(rng.uniform(20.0, 45.0))  # Or's bumper gap that starts Braking [m]
        self.qlc_first = int(rng.integers(1, 4))  # decisions of the first QLC before Return
        self.abandon = int(rng.integers(1, 3))  # decisions of Return
        self.phase, self.held = "accelerate", 0
        self.after = rng.integers(0, 4, size=200)  # modes after the goal (after_goal="agent")

    def _or_gap(self, obs: np.ndarray) -> float:
        scene = decode(obs)
        lanes = scene.lanes(self.lane_width)
        ahead = (lanes == 0) & (scene.dx >= 0.0)
        if not ahead.any():
            return np.inf
        return float(np.min(scene.dx[ahead] - 0.5 * (5.0 + scene.others_length[ahead])))

    def __call__(self, obs: np.ndarray, mask: np.ndarray, goal: bool) -> int:
        self.held += 1
        if goal:
            return int(self.after[self.held % len(self.after)])
        scene = decode(obs)
        if self.phase == "accelerate" and self.held > self.accelerate:
            self.phase, self.held = "approach", 1
        if self.phase == "approach" and (self._or_gap(obs) < self.brake_gap or self.held > 10):
            self.phase, self.held = "brake", 1
        if self.phase == "brake" and (scene.speed < 0.5 or self.held > 8):
            self.phase, self.held = "change", 1
        if self.phase == "change" and self.held > self.qlc_first:
            self.phase, self.held = "abandon", 1
        if self.phase == "abandon" and self.held > self.abandon:
            self.phase, self.held = "change again", 1
        if self.phase == "change again" and mask[Mode.CRUISE]:
            self.phase = "done"
        return {
            "accelerate": Mode.ACCELERATION,
            "approach": Mode.CRUISE,
            "brake": Mode.BRAKING,
            "change": Mode.QLC,
            "abandon": Mode.RETURN,
            "change again": Mode.QLC,
            "done": Mode.CRUISE,
        }[self.phase].value


class HoldPolicy:
    """Hold a random valid mode for 1-5 decisions (switching early if it turns invalid)."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self.mode, self.left = 0, 0

    def __call__(self, obs: np.ndarray, mask: np.ndarray, goal: bool) -> int:
        if self.left <= 0 or not mask[self.mode]:
            self.mode = int(self.rng.choice(np.flatnonzero(mask)))
            self.left = int(self.rng.integers(1, 6))
        self.left -= 1
        return self.mode


def to_json(value) -> object:
    """``info`` as JSON types; numpy scalars and arrays are tagged so their type is pinned too."""
    if isinstance(value, dict):
        return {str(k): to_json(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_json(v) for v in value]
    if isinstance(value, np.ndarray):
        return {"ndarray": value.dtype.str, "values": to_json(value.tolist())}
    if isinstance(value, np.generic):
        return {"numpy": type(value).__name__, "value": value.item()}
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    raise TypeError(f"info holds a {type(value).__name__}: {value!r}")


def case_config(label: str, config: dict, scenarios: dict) -> dict:
    """The env config of a case; a recorded situation's scenario comes from ``scenarios``."""
    if label.startswith("real:"):
        return {**config, "scenario": scenarios[label.removeprefix("real:")]}
    return dict(config)


class LowLevelRecorder:
    """The env's callback after every low-level step: keeps the ego's and the traffic's state."""

    def __init__(self) -> None:
        self.scalars: list[list[float]] = []
        self.traffic: list[bytes] = []

    def __call__(self, env) -> None:
        world = env.world
        state = [float(v) for v in world.ego.state]
        self.scalars.append(
            [world.time, *state[:4], float(world.ego.acceleration), float(int(world.ego.mode))]
        )
        traffic = world.traffic
        state = np.concatenate(
            [
                traffic.x,
                traffic.speed,
                traffic.sensed_acceleration,
                traffic.present.astype(float),
                traffic.crashed.astype(float),
            ]
        )
        self.traffic.append(hashlib.blake2b(state.tobytes(), digest_size=8).digest())


def run_case(label, config, seed, policy_name, scenarios, actions=None) -> dict:
    """One episode (the policy's actions, or the given ones) and everything the record keeps of it."""
    env = gym.make(hmdp_gym.ENV_ID, config=case_config(label, config, scenarios))
    unwrapped = env.unwrapped
    obs, info = env.reset(seed=seed)
    recorder = LowLevelRecorder()
    unwrapped.set_low_level_callback(recorder)
    lane_width = unwrapped.config["lane_width"]
    policy = ScriptedPolicy(seed, lane_width) if policy_name == "script" else HoldPolicy(seed)
    observations, steps, infos, taken = [obs], [], [to_json(info)], []
    done = False
    while not done:
        if actions is None:
            action = policy(obs, unwrapped.action_masks(), unwrapped.world.goal_reached)
        else:
            action = int(actions[len(taken)])
        taken.append(action)
        obs, reward, terminated, truncated, info = env.step(action)
        observations.append(obs)
        steps.append([reward, float(terminated), float(truncated)])
        infos.append(to_json(info))
        done = terminated or truncated
    env.close()
    return {
        "actions": np.array(taken, dtype=np.int8),
        "observations": np.array(observations),
        "steps": np.array(steps),
        "infos": json.dumps(infos, allow_nan=True),
        "scalars": np.array(recorder.scalars),
        "traffic": np.frombuffer(b"".join(recorder.traffic), dtype=np.uint64),
    }


def load_scenarios() -> dict:
    """The recorded situations of :data:`REAL_SITUATIONS`, from the shipped files (needs commonroad-io)."""
    from hmdp_gym.scenarios import real_situations

    return {s["name"]: s for s in real_situations() if s["name"] in REAL_SITUATIONS}


def record() -> dict[str, np.ndarray]:
    """Run every case of :data:`CASES` and pack the results into flat arrays (``*_count`` split them)."""
    scenarios = load_scenarios()
    runs = [run_case(*case, scenarios) for case in CASES]
    text = "\n".join(run["infos"] for run in runs).encode()
    return {
        "scenarios": np.frombuffer(json.dumps(scenarios).encode(), dtype=np.uint8),
        "infos": np.frombuffer(text, dtype=np.uint8),
        "actions": np.concatenate([run["actions"] for run in runs]),
        "actions_count": np.array([len(run["actions"]) for run in runs]),
        "observations": np.concatenate([run["observations"] for run in runs]),
        "steps": np.concatenate([run["steps"] for run in runs]),
        "scalars": np.concatenate([run["scalars"] for run in runs]),
        "scalars_count": np.array([len(run["scalars"]) for run in runs]),
        "traffic": np.concatenate([run["traffic"] for run in runs]),
    }


RECORDED_EGO = EGO_FEATURES[:12]
"""The ego features of the record (the observation has gained more since)."""
RECORDED_VEHICLE = ("presence", "dx", "dy", "dv", "acceleration", "length")
"""The vehicle features of the record."""


def recorded_columns(size: int) -> np.ndarray:
    """Where the record's features sit in an observation of ``size`` values today."""
    count = (size - N_EGO) // N_VEHICLE
    ego = [EGO_FEATURES.index(f) for f in RECORDED_EGO]
    row = [VEHICLE_FEATURES.index(f) for f in RECORDED_VEHICLE]
    return np.array(ego + [N_EGO + k * N_VEHICLE + j for k in range(count) for j in row])


def holds_the_record(got, want) -> bool:
    """Whether ``got`` holds everything the record ``want`` does, to the bit (JSON floats are written
    with ``repr``). The info may have gained keys since (a vehicle's lateral position, ``lat``);
    the record names lanes as it did then, ``"right"`` and ``"left"`` for lanes 0 and 1."""
    if isinstance(want, dict):
        return isinstance(got, dict) and all(
            key in got and (LANE_NAMES.index(value) == got[key] if key == "lane" and isinstance(value, str)
                            else holds_the_record(got[key], value))
            for key, value in want.items()
        )  # fmt: skip
    if isinstance(want, list):
        return isinstance(got, list) and len(got) == len(want) and all(map(holds_the_record, got, want))
    return type(got) is type(want) and (got == want or (got != got and want != want))


def split(flat: np.ndarray, counts) -> list[np.ndarray]:
    return np.split(flat, np.cumsum(counts)[:-1])


def same_bits(got, expected) -> bool:
    """Equal to the last bit (``-0.0`` is not ``0.0``, a NaN equals the same NaN)."""
    got, expected = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
    return got.shape == expected.shape and got.tobytes() == expected.tobytes()


@pytest.fixture(scope="module")
def golden() -> dict:
    """The record, split per case."""
    with np.load(GOLDEN) as data:
        data = dict(data)
    decisions, low_levels = data["actions_count"], data["scalars_count"]
    episodes = [{} for _ in CASES]
    parts = {
        "actions": split(data["actions"], decisions),
        "observations": split(data["observations"], decisions + 1),
        "steps": split(data["steps"], decisions),
        "scalars": split(data["scalars"], low_levels),
        "traffic": split(data["traffic"], low_levels),
        "infos": data["infos"].tobytes().decode().split("\n"),
    }
    for key, values in parts.items():
        for episode, value in zip(episodes, values, strict=True):
            episode[key] = value
    return {"episodes": episodes, "scenarios": json.loads(data["scenarios"].tobytes().decode())}


def test_the_record_goes_through_every_mode_and_ending(golden):
    episodes = golden["episodes"]
    modes = {int(m) for e in episodes for m in e["scalars"][:, 6]}
    assert modes == {int(m) for m in Mode}
    accelerations = np.concatenate([e["scalars"][:, 5] for e in episodes])
    assert accelerations.min() < -4.0 - 1e-6  # Braking harder than de: behind a stopped car
    endings = [json.loads(e["infos"])[-1] for e in episodes]
    assert any(i["crashed"] for i in endings) and any(i["success"] for i in endings)
    assert any(i["metrics"]["after_goal_time"] for i in endings)  # a post-goal window ran
    assert any(i["invalid_action"] for e in episodes for i in json.loads(e["infos"]))
    for name in REAL_SITUATIONS:  # the reactive replay reacted: its traffic is not the log's
        reactive, log = (e["traffic"] for c, e in zip(CASES, episodes, strict=True) if c[0] == f"real:{name}")
        assert len(reactive) != len(log) or (reactive != log).any()


def case_id(label: str, config: dict, seed: int, policy: str) -> str:
    """A test id: the label (its ``/`` made ``-``), the replay mode of a recorded one, seed, policy."""
    replay = [config["replay"]] if "replay" in config else []
    return "-".join([label.replace("/", "-"), *replay, str(seed), policy])


@pytest.mark.parametrize("index", range(len(CASES)), ids=[case_id(*c) for c in CASES])
def test_episodes_reproduce_the_record(golden, index):
    expected = golden["episodes"][index]
    run = run_case(*CASES[index], golden["scenarios"], actions=expected["actions"])
    assert run["actions"].tolist() == expected["actions"].tolist()
    assert same_bits(run["scalars"], expected["scalars"])
    assert run["traffic"].shape == expected["traffic"].shape
    steps = np.flatnonzero(run["traffic"] != expected["traffic"])
    assert not steps.size, f"traffic differs at T_l steps {steps}"
    assert same_bits(
        run["observations"][:, recorded_columns(run["observations"].shape[1])], expected["observations"]
    )
    assert same_bits(run["steps"], expected["steps"])
    for step, (got, want) in enumerate(
        zip(json.loads(run["infos"]), json.loads(expected["infos"]), strict=True)
    ):
        assert holds_the_record(got, want), f"info of step {step}"


if __name__ == "__main__":
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN, **record())
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size / 1024:.0f} KiB)")
