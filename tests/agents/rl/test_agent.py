"""RL agents: the action mask, the shipped models, loading errors that name the file."""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

import hmdp_gym  # noqa: E402
from agents import MODEL_AGENTS, make_agent  # noqa: E402
from agents.evaluation.rollout import run_episode  # noqa: E402
from agents.rl.loading import ModelLoadError, default_model_path  # noqa: E402
from agents.rl.observation import (  # noqa: E402
    OLDER_EGO_FEATURES,
    OLDER_VEHICLE_FEATURES,
    ModelInput,
    ObservationLayout,
    mask_from_observation,
)
from hmdp_gym import observation  # noqa: E402
from hmdp_gym.scenarios.multilane import multilane_settings  # noqa: E402


def _actions(agent, env, seed: int) -> list[int]:
    actions = [step.action for step in run_episode(env, agent, seed).steps]
    assert all(0 <= action < 5 for action in actions)
    return actions


# --------------------------------------------------------------------------- action masks
def test_mask_from_observation_matches_the_env(env):
    rng = np.random.default_rng(0)
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            assert np.array_equal(mask_from_observation(obs), info["action_mask"])
            assert np.array_equal(info["action_mask"], env.unwrapped.action_masks())
            action = int(
                rng.choice(np.flatnonzero(info["action_mask"])) if rng.random() < 0.8 else rng.integers(5)
            )
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated


def test_shipped_maskable_ppo_never_emits_a_masked_action(env):
    agent = make_agent("maskable-ppo", env)
    episodes = [run_episode(env, agent, seed) for seed in range(50)]
    assert sum(e.masked_requests for e in episodes) == 0 and sum(e.invalid_requests for e in episodes) == 0
    for seed in range(50, 55):  # without info the mask comes from the observation
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            action = agent.act(obs, None)
            assert info["action_mask"][action]
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated


@pytest.mark.parametrize("name", ["maskable-ppo", "maskable-ppo-shielded"])
def test_shipped_maskable_models_keep_the_mask_on_three_and_four_lanes(name):
    """Trained on two lanes, they read their own features of the wider observation (lateral speeds,
    widths and the lanes around the ego are new) and still act within the HMDP's mask there."""
    for index, setting in enumerate(multilane_settings()):
        env = gym.make(hmdp_gym.ENV_ID, config={"scenario": "random", "traffic_settings": [setting]})
        agent = make_agent(name, env)
        episode = run_episode(env, agent, seed=index)
        env.close()
        assert episode.masked_requests == 0 and episode.invalid_requests == 0, setting


@pytest.mark.parametrize("name", MODEL_AGENTS)
def test_shipped_models_load_from_the_package_with_their_training_config(name, env):
    path = default_model_path(name)
    assert path.is_file() and path.stat().st_size < 1_000_000
    agent = make_agent(name, env)
    config = agent.training_config
    assert agent.model_path == path and config == json.loads(path.with_suffix(".json").read_text())
    assert config["algo"] == name.removesuffix("-shielded") and config["run"]["scenario"] == "random"
    assert config["run"]["shield"] == name.endswith("-shielded")
    assert config["env_config"]["after_goal"] == "idm" and config["env_config"]["emergency_braking"]
    command = config["command"]  # the command that reproduces it: hmdp-train or scripts/train_rl.py
    assert config["versions"]["hmdp_gym_sources_sha256"] and Path(command[0]).name in (
        "hmdp-train",
        "train_rl.py",
    )
    assert f"agents/rl/models/{path.name}" in command


RECORDED_FILE = Path(__file__).parent / "shipped_model_actions.json"
RECORDED = json.loads(RECORDED_FILE.read_text())


@pytest.mark.parametrize("algo", MODEL_AGENTS)
def test_shipped_models_act_as_recorded(algo):
    """The shipped models take the features their configs record (every one the env observed when
    they were trained, which the env still observes) and act as they did when they were shipped
    (recorded then, on the random scenario's seeds)."""
    env = gym.make(hmdp_gym.ENV_ID, config=RECORDED["config"])
    agent = make_agent(algo, env)
    layout, current = agent.model_input.layout, ObservationLayout.current(8)
    assert layout == ObservationLayout.from_config(agent.training_config)
    assert set(layout.ego_features) <= set(current.ego_features)
    assert set(layout.vehicle_features) <= set(current.vehicle_features)
    assert [_actions(agent, env, seed) for seed in RECORDED["seeds"]] == RECORDED["actions"][algo]


def test_a_model_trained_on_an_older_observation_is_refused(env, tmp_path):
    """A config without an observation layout means the old vehicle rows (no ``length``): such a
    model is refused with an error that says so, as is one without a config whose input has them."""
    old = tmp_path / "old_ppo.zip"
    shutil.copyfile(default_model_path("ppo"), old)
    config = json.loads(default_model_path("ppo").with_suffix(".json").read_text())
    del config["observation"]
    old.with_suffix(".json").write_text(json.dumps(config))
    message = _load_error(env, "ppo", old)
    assert "trained on an older observation" in message and "without 'length'" in message

    from stable_baselines3 import DQN

    class OldRows(gym.Env):
        size = len(OLDER_EGO_FEATURES) + len(OLDER_VEHICLE_FEATURES) * 8
        observation_space = gym.spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float32)
        action_space = gym.spaces.Discrete(5)

    no_config = tmp_path / "no_config" / "dqn.zip"
    DQN("MlpPolicy", OldRows(), device="cpu", learning_starts=0, buffer_size=10).save(no_config)
    message = _load_error(env, "dqn", no_config)
    assert "trained on an older observation (its input of 52 values" in message


def test_a_recorded_layout_selects_its_features(env):
    layout = ObservationLayout.from_config(
        {
            "observation": {
                "ego_features": ["speed", "lat"],
                "vehicle_features": ["length", "dx"],
                "vehicles_count": 8,
            }
        }
    )
    obs, _ = env.reset(seed=3)
    x = ModelInput(layout)(obs)
    scene = observation.decode(obs)
    assert x.dtype == np.float32 and x.shape == (2 + 2 * 8,)
    assert x[0] == np.float32(scene.speed / 30.0) and x[1] == np.float32(scene.lat / 3.8)
    n = len(scene.dx)
    np.testing.assert_array_equal(x[2 : 2 + 2 * n : 2], (scene.others_length / 5.0).astype(np.float32))
    np.testing.assert_array_equal(x[3 : 3 + 2 * n : 2], (scene.dx / 100.0).astype(np.float32))
    with pytest.raises(ValueError, match=r"config\.observation\.vehicle_features: unknown \['colour'\]"):
        ObservationLayout.from_config(
            {"observation": {"ego_features": [], "vehicle_features": ["colour"], "vehicles_count": 8}}
        )


# --------------------------------------------------------------------------- loading errors
def _load_error(env, algo: str, path: Path) -> str:
    with pytest.raises(ModelLoadError) as error:
        make_agent(algo, env, model_path=path)
    assert str(path) in str(error.value)
    return str(error.value)


def test_missing_model_file_is_named(env, tmp_path):
    assert "no such file" in _load_error(env, "dqn", tmp_path / "absent.zip")


def test_corrupted_model_files_are_named(env, tmp_path):
    garbage = tmp_path / "garbage.zip"
    garbage.write_bytes(b"this is not a model" * 100)
    assert "not a zip" in _load_error(env, "ppo", garbage)
    other_zip = tmp_path / "other.zip"
    with zipfile.ZipFile(other_zip, "w") as archive:
        archive.writestr("readme.txt", "hello")
    assert "not a stable-baselines3 model" in _load_error(env, "dqn", other_zip)
    truncated = tmp_path / "truncated.zip"
    truncated.write_bytes(default_model_path("dqn").read_bytes()[:-5000])
    _load_error(env, "dqn", truncated)
    damaged = tmp_path / "damaged.zip"
    with zipfile.ZipFile(default_model_path("ppo")) as src, zipfile.ZipFile(damaged, "w") as dst:
        for item in src.infolist():
            data = src.read(item)
            dst.writestr(item, data[: len(data) // 2] if item.filename == "policy.pth" else data)
    assert "corrupted" in _load_error(env, "ppo", damaged)


def test_incompatible_models_are_named(tmp_path):
    small = gym.make(hmdp_gym.ENV_ID, config={"vehicles_count": 4})
    message = _load_error(small, "maskable-ppo", default_model_path("maskable-ppo"))
    assert "incompatible observation space" in message and "vehicles_count=8" in message
    env = gym.make(hmdp_gym.ENV_ID)
    assert "not a dqn model" in _load_error(env, "dqn", default_model_path("ppo"))
    assert "looks like a maskable-ppo model" in _load_error(env, "ppo", default_model_path("maskable-ppo"))

    from stable_baselines3 import DQN

    class ThreeActions(gym.Env):
        observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=env.observation_space.shape, dtype=np.float32
        )
        action_space = gym.spaces.Discrete(3)

    wrong = tmp_path / "three_actions.zip"
    DQN("MlpPolicy", ThreeActions(), device="cpu", learning_starts=0, buffer_size=10).save(wrong)
    assert "incompatible action space" in _load_error(env, "dqn", wrong)


def record_shipped_actions() -> None:
    """Re-record ``shipped_model_actions.json`` after shipping new models:
    ``python tests/agents/rl/test_agent.py``."""
    import subprocess

    env = gym.make(hmdp_gym.ENV_ID, config=RECORDED["config"])
    actions = {
        name: [_actions(make_agent(name, env), env, seed) for seed in RECORDED["seeds"]]
        for name in MODEL_AGENTS
    }
    commit = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True).stdout.strip()
    record = {
        "recorded_at_commit": commit,
        "config": RECORDED["config"],
        "seeds": RECORDED["seeds"],
        "actions": actions,
    }
    RECORDED_FILE.write_text(json.dumps(record, indent=1) + "\n")


if __name__ == "__main__":
    record_shipped_actions()
