"""Golden record of the low-level MPC: its outputs must stay bit for bit what they were.

``tests/data/mpc_golden.npz`` holds seeded ``hmdp-lane-change-v0`` episodes (random scenarios, a
deterministic policy that holds random valid modes, QLC and Return included, a few episodes with
a tight OSQP iteration cap or another horizon so the approximate and fallback paths run too):
every ``MPCController.control`` call's inputs (obstacles beyond ``ellipse_range``, which the
controller drops unread, left out) and results, and the ego state every T_l.

* ``test_replayed_calls_give_the_recorded_outputs`` feeds the recorded inputs to a fresh
  controller: it pins the MPC alone, whatever the rest of the env does.
* ``test_episodes_give_the_recorded_trajectories`` replays the recorded actions in the env: it
  also pins the closed loop (traffic, references), so a deliberate change there means
  re-recording, at a commit whose MPC is trusted, with ``python tests/hmdp_gym/test_mpc_golden.py``.
"""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from hmdp_gym.mpc import MPCController
from hmdp_gym.scenarios.generators import two_lane_settings

GOLDEN = Path(__file__).resolve().parents[1] / "data" / "mpc_golden.npz"
DT = 0.1  # T_l [s]
EPISODES = [(seed, {}) for seed in range(10)] + [
    (0, {"solver_max_iter": 10}),
    (1, {"solver_max_iter": 10}),
    (2, {"horizon": 5, "max_obstacles": 3}),
]
"""(seed, ``mpc`` config) of the recorded episodes."""
STATUSES = ("solved", "solved inaccurate", "maximum iterations reached", "run time limit reached")
"""Status codes of the record (an index into this tuple; any other status is appended)."""
TRACE_KEYS = ("x", "y", "heading", "speed", "acceleration")


def hold_policy(seed: int):
    """Hold a random valid mode for 1-5 decisions (switching early if it turns invalid)."""
    rng = np.random.default_rng(seed)
    held = {"mode": 0, "left": 0}

    def policy(mask: np.ndarray) -> int:
        if held["left"] <= 0 or not mask[held["mode"]]:
            held["mode"] = int(rng.choice(np.flatnonzero(mask)))
            held["left"] = int(rng.integers(1, 6))
        held["left"] -= 1
        return held["mode"]

    return policy


class CallRecorder:
    """Wraps ``controller.control`` of one env and keeps every call's inputs and results."""

    def __init__(self, controller: MPCController) -> None:
        self.controller = controller
        self.original = controller.control
        self.calls: list[dict] = []
        controller.control = self  # an instance attribute: the class stays untouched

    def __call__(self, state, ref_lat, ref_lat_rate, ref_speed, obstacles):
        result = self.original(state, ref_lat, ref_lat_rate, ref_speed, obstacles)
        c = self.controller
        self.calls.append(
            {
                "inputs": np.concatenate([state, ref_lat, ref_lat_rate, ref_speed]),
                "obstacles": in_range(obstacles, state[0], c.config["ellipse_range"]),
                "result": np.concatenate([result, c.last_plan.ravel(), c.last_prediction.ravel()]),
                "status": status_code(c.last_status),
                "iterations": c.last_iterations,
                "slack": c.last_slack,
            }
        )
        return result

    def detach(self) -> None:
        del self.controller.control


def in_range(obstacles, x: float, ellipse_range: float) -> np.ndarray:
    """The obstacles the controller looks at; it drops the others before reading them."""
    obstacles = np.array(obstacles, dtype=float).reshape(-1, 4)
    return obstacles[np.abs(obstacles[:, 0] - x) <= ellipse_range]


def status_code(status: str) -> int:
    return STATUSES.index(status) if status in STATUSES else len(STATUSES)


def golden_env(mpc: dict) -> gym.Env:
    # Recorded with episodes that end at the goal (the MPC does not drive the post-goal window) and
    # before the low level had its emergency brake: the golden pins the MPC, not those rules.
    config = {
        "scenario": "random",
        "traffic_settings": two_lane_settings(),  # the record was made in the two-lane world
        "record_low_level": True,
        "mpc": mpc,
        "after_goal": "terminate",
        "emergency_braking": False,
    }
    return gym.make(hmdp_gym.ENV_ID, config=config)


def run_episode(seed: int, mpc: dict, actions: np.ndarray | None = None) -> dict:
    """One episode: the policy's actions (or the given ones), MPC calls, ego trace and outcome."""
    env = golden_env(mpc)
    env.reset(seed=seed)
    unwrapped = env.unwrapped
    recorder = CallRecorder(unwrapped.world.ego.controller)
    policy = hold_policy(seed)
    taken, trace, done = [], [], False
    try:
        while not done:
            action = policy(unwrapped.action_masks()) if actions is None else int(actions[len(taken)])
            taken.append(action)
            _, _, terminated, truncated, info = env.step(action)
            trace += [[step["ego"][key] for key in TRACE_KEYS] for step in info["low_level"]]
            done = terminated or truncated
    finally:
        recorder.detach()
    c = unwrapped.world.ego.controller
    counts = [c.solve_count, c.fallback_count, c.approximate_count]
    outcome = [int(info["crashed"]), int(info["success"]), len(taken)]
    env.close()
    return {
        "actions": np.array(taken, dtype=np.int8),
        "calls": recorder.calls,
        "trace": np.array(trace),
        "summary": np.array(outcome + counts, dtype=np.int64),
    }


def record() -> dict[str, np.ndarray]:
    """Run every episode of :data:`EPISODES` and pack it into flat arrays (``*_count`` splits them)."""
    runs = [run_episode(seed, mpc) for seed, mpc in EPISODES]
    calls = [call for run in runs for call in run["calls"]]
    return {
        "actions": np.concatenate([run["actions"] for run in runs]),
        "actions_count": np.array([len(run["actions"]) for run in runs]),
        "calls_count": np.array([len(run["calls"]) for run in runs]),
        "trace": np.concatenate([run["trace"] for run in runs]),
        "summary": np.stack([run["summary"] for run in runs]),
        "inputs": np.concatenate([call["inputs"] for call in calls]),
        "obstacles": np.concatenate([call["obstacles"] for call in calls]).T,  # compresses better
        "obstacles_count": np.array([len(call["obstacles"]) for call in calls]),
        "results": np.concatenate([call["result"] for call in calls]),
        "status": np.array([call["status"] for call in calls], dtype=np.int8),
        "iterations": np.array([call["iterations"] for call in calls], dtype=np.int16),
        "slack": np.array([call["slack"] for call in calls]),
    }


def same_bits(got, expected) -> bool:
    """Equal to the last bit (``-0.0`` is not ``0.0``, a NaN equals the same NaN)."""
    got, expected = np.asarray(got, dtype=float), np.asarray(expected, dtype=float)
    return got.shape == expected.shape and got.tobytes() == expected.tobytes()


def split(flat: np.ndarray, counts) -> list[np.ndarray]:
    return np.split(flat, np.cumsum(counts)[:-1])


def horizon(mpc: dict) -> int:
    return mpc.get("horizon", MPCController().horizon)


@pytest.fixture(scope="module")
def golden() -> dict:
    """The record, split per episode: ``episodes[i]`` has the per-call arrays of episode i."""
    with np.load(GOLDEN) as data:
        data = dict(data)
    calls = data["calls_count"]
    sizes = [horizon(mpc) for _, mpc in EPISODES]
    per_call = {
        "inputs": [4 + 3 * n for n in sizes],  # state, ref_lat, ref_lat_rate, ref_speed
        "results": [2 + 6 * n for n in sizes],  # (steering, acceleration), plan, prediction
    }
    episodes = [{} for _ in EPISODES]
    for key in ("status", "iterations", "slack", "trace", "obstacles_count"):
        for episode, part in zip(episodes, split(data[key], calls), strict=True):
            episode[key] = part
    for key, size in per_call.items():
        parts = split(data[key], calls * np.array(size))
        for episode, part, n in zip(episodes, parts, size, strict=True):
            episode[key] = part.reshape(-1, n)
    obstacles = split(data["obstacles"].T, data["obstacles_count"])
    for episode, part in zip(episodes, split(np.arange(len(obstacles)), calls), strict=True):
        episode["obstacles"] = [obstacles[i] for i in part]
    for episode, part in zip(episodes, split(data["actions"], data["actions_count"]), strict=True):
        episode["actions"] = part
    for episode, summary in zip(episodes, data["summary"], strict=True):
        episode["summary"] = summary
    return {"data": data, "episodes": episodes}


def test_the_record_covers_the_paths_it_pins(golden):
    data = golden["data"]
    assert {2, 4} <= set(data["actions"].tolist())  # QLC and Return requested
    summary = data["summary"]
    assert summary[:, 4].sum() > 0 and summary[:, 5].sum() > 0  # fallbacks and approximations ran
    assert {0, 1, 2} <= set(data["status"].tolist())
    slots = [MPCController(mpc).config["max_obstacles"] for _, mpc in EPISODES]
    in_range = [episode["obstacles_count"].max() for episode in golden["episodes"]]
    assert any(m > n for m, n in zip(in_range, slots, strict=True))  # the nearest ones are chosen


@pytest.mark.parametrize("index", range(len(EPISODES)))
def test_replayed_calls_give_the_recorded_outputs(golden, index):
    episode = golden["episodes"][index]
    controller = MPCController({**EPISODES[index][1], "dt": DT})
    n = controller.horizon
    for call, (inputs, obstacles) in enumerate(zip(episode["inputs"], episode["obstacles"], strict=True)):
        refs = inputs[4:].reshape(3, n)
        result = controller.control(inputs[:4], refs[0], refs[1], refs[2], obstacles)
        got = np.concatenate([result, controller.last_plan.ravel(), controller.last_prediction.ravel()])
        assert same_bits(got, episode["results"][call]), f"call {call}"
        assert status_code(controller.last_status) == episode["status"][call], f"call {call}"
        assert controller.last_iterations == episode["iterations"][call], f"call {call}"
        assert same_bits(controller.last_slack, episode["slack"][call]), f"call {call}"
    counts = [controller.solve_count, controller.fallback_count, controller.approximate_count]
    assert counts == episode["summary"][3:].tolist()


@pytest.mark.parametrize("index", range(len(EPISODES)))
def test_episodes_give_the_recorded_trajectories(golden, index):
    episode = golden["episodes"][index]
    seed, mpc = EPISODES[index]
    run = run_episode(seed, mpc, episode["actions"])
    assert run["actions"].tolist() == episode["actions"].tolist()
    assert run["summary"].tolist() == episode["summary"].tolist()
    assert same_bits(run["trace"], episode["trace"])
    assert same_bits([call["result"] for call in run["calls"]], episode["results"])
    assert [call["status"] for call in run["calls"]] == episode["status"].tolist()


def test_obstacle_selection_breaks_distance_ties_like_a_stable_sort():
    controller = MPCController({"max_obstacles": 2})
    obstacles = np.array(
        [[10.0, 0, 0, 0], [-10.0, 3.8, 0, 0], [60.0, 0, 0, 0], [-10.0, 0, 0, 0], [5.0, 0, 0, 0]]
    )
    np.testing.assert_array_equal(controller._select_obstacles(0.0, obstacles), obstacles[[0, 4]])
    np.testing.assert_array_equal(controller._select_obstacles(0.0, obstacles[:4]), obstacles[[0, 1]])
    assert controller._select_obstacles(0.0, obstacles[2:3]).shape == (0, 4)


if __name__ == "__main__":
    GOLDEN.parent.mkdir(exist_ok=True)
    np.savez_compressed(GOLDEN, **record())
    print(f"wrote {GOLDEN} ({GOLDEN.stat().st_size / 1024:.0f} KiB)")
