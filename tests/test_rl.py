"""RL baselines: training end to end, resume after a kill, the action mask, loading errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

import hmdp_gym  # noqa: E402
from agents import make_agent  # noqa: E402
from agents.rl.agent import ALGOS, ModelLoadError, RLAgent, default_model_path, mask_from_observation  # noqa: E402
from agents.training.run import main, run_episodes, summarize  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
TRAIN_SCRIPT = REPO / "scripts" / "train_rl.py"
# The tests' short run: 1000 steps, one env, validation and checkpoints every 500 steps.
SHORT_RUN = "--timesteps 1000 --n-envs 1 --eval-freq 500 --eval-episodes 2 --checkpoint-freq 500".split()
SHORT_HP = {
    "dqn": ["--hp", "learning_starts=100"],
    "ppo": ["--hp", "n_steps=256"],
    "maskable-ppo": ["--hp", "n_steps=256"],
}


@pytest.fixture(scope="module")
def env():
    env = gym.make(hmdp_gym.ENV_ID)
    yield env
    env.close()


def _play(agent, env, seed: int, use_info: bool = True) -> list[int]:
    obs, info = env.reset(seed=seed)
    agent.reset(seed=seed)
    actions, done = [], False
    while not done:
        action = agent.act(obs, info if use_info else None)
        assert 0 <= action < 5 and isinstance(action, int)
        actions.append(action)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
    return actions


# --------------------------------------------------------------------------- training end to end
@pytest.mark.parametrize("algo", ALGOS)
def test_short_training_writes_model_config_curve_and_the_model_acts(algo, tmp_path, env):
    out = tmp_path / algo
    export = tmp_path / "shipped" / f"{algo}.zip"
    argv = [
        "--algo",
        algo,
        "--out",
        str(out),
        "--seed",
        "3",
        *SHORT_RUN,
        *SHORT_HP[algo],
        "--export",
        str(export),
    ]
    if algo != "dqn":
        argv.append("--no-progress-bar")  # the DQN run shows stable-baselines3's progress bar
    assert main(argv) == 0
    for name in ("model.zip", "best_model.zip", "config.json", "evaluations.json", "learning_curve.png"):
        assert (out / name).is_file(), name
    assert any((out / "tb").rglob("events.out.tfevents.*"))
    config = json.loads((out / "config.json").read_text())
    assert config["algo"] == algo and config["status"] == "done"
    assert config["run"]["seed"] == 3 and config["run"]["timesteps"] == 1000
    assert config["env_config"]["scenario"] == "random" and config["env_config"]["low_level"] == "mpc"
    assert config["hyperparams"]["policy_kwargs"]["net_arch"]
    assert {"torch", "stable-baselines3", "sb3-contrib", "gymnasium", "highway-env"} <= set(
        config["versions"]
    )
    assert config["segments"][0]["env_steps_per_s"] > 0
    evaluations = json.loads((out / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in evaluations][:2] == [500, 1000]
    agent = make_agent(algo, env, model_path=out / "model.zip")
    assert len(_play(agent, env, seed=0)) > 0
    assert agent.diagnostics["decision_time_s"] > 0
    # The exported (shipped-format) model is smaller and acts exactly like the best model.
    assert export.is_file() and export.with_suffix(".json").is_file() and export.with_suffix(".png").is_file()
    assert export.stat().st_size < (out / "best_model.zip").stat().st_size
    best = RLAgent(env, algo, model_path=out / "best_model.zip")
    shipped = RLAgent(env, algo, model_path=export)
    assert _play(best, env, seed=1) == _play(shipped, env, seed=1)


def test_resume_after_kill_continues_from_the_checkpoint(tmp_path):
    out = tmp_path / "run"
    target = 1600
    args = [sys.executable, str(TRAIN_SCRIPT), "--algo", "dqn", "--timesteps", str(target), "--out", str(out)]
    args += ["--checkpoint-freq", "300", "--keep-checkpoints", "2", "--eval-freq", "0", "--no-progress-bar"]
    args += ["--hp", "learning_starts=100", "--hp", "train_freq=4"]  # the same command is rerun with --resume
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(args, cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    checkpoints = out / "checkpoints"
    deadline = time.monotonic() + 90
    while not list(checkpoints.glob("dqn_*_steps.zip")):
        assert proc.poll() is None, proc.stdout.read().decode()
        assert time.monotonic() < deadline, "no checkpoint within 90 s"
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait(timeout=30)
    assert proc.returncode == -signal.SIGKILL
    assert not (out / "model.zip").exists()  # really interrupted, not finished
    steps = sorted(int(p.name.split("_")[1]) for p in checkpoints.glob("dqn_*_steps.zip"))
    resumed_at = steps[-1]
    assert 0 < resumed_at < target
    assert (checkpoints / f"dqn_replay_buffer_{resumed_at}_steps.pkl").is_file()

    done = subprocess.run(
        [*args, "--resume"], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert f"at timestep {resumed_at}" in done.stdout
    config = json.loads((out / "config.json").read_text())
    segment = config["segments"][-1]
    assert segment["start_timestep"] == resumed_at
    assert segment["env_steps"] == target - resumed_at  # not target steps again
    assert config["num_timesteps"] == target
    from stable_baselines3 import DQN

    model = DQN.load(out / "model.zip", device="cpu")
    assert model.num_timesteps == target  # not target + checkpoint


def test_resume_requires_a_run(tmp_path, capsys):
    with pytest.raises(SystemExit):
        main(["--resume", "--out", str(tmp_path / "nothing")])
    assert "--resume" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("argv", "named"),
    [
        (["--algo", "dqn", "--timesteps", "-5"], "--timesteps"),
        (["--algo", "ppo", "--n-envs", "0"], "--n-envs"),
        (["--algo", "dqn", "--traffic-settings", "dense-calm-moving"], "--traffic-settings"),
        (["--algo", "dqn", "--scenario", "highway"], "--scenario"),
        (["--algo", "dqn", "--hp", "gama=0.9"], "--hp"),
        (["--algo", "dqn", "--env-config", '{"vehicles_count": 0}'], "--env-config"),
        (["--timesteps", "10"], "--algo"),
    ],
)
def test_bad_arguments_fail_before_any_work_naming_the_argument(argv, named, tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(SystemExit):
        main([*argv, "--out", str(out)])
    assert named in capsys.readouterr().err
    assert not out.exists()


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
    stats = summarize(run_episodes(agent, env, list(range(50))))
    assert stats["masked_actions"] == 0 and stats["invalid_rate"] == 0.0
    for seed in range(50, 55):  # without info the mask comes from the observation
        obs, info = env.reset(seed=seed)
        done = False
        while not done:
            action = agent.act(obs, None)
            assert info["action_mask"][action]
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated


@pytest.mark.parametrize("algo", ALGOS)
def test_shipped_models_load_from_the_package_and_act(algo, env):
    path = default_model_path(algo)
    assert path.is_file() and path.stat().st_size < 1_000_000
    assert path.with_suffix(".json").is_file()
    agent = make_agent(algo, env)
    assert agent.model_path == path
    assert agent.training_config["algo"] == algo and agent.training_config["run"]["scenario"] == "random"
    assert len(_play(agent, env, seed=5)) > 0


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
