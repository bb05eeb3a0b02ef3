"""RL training end to end: files, export, resume after a real kill, argument errors."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("stable_baselines3")
pytest.importorskip("sb3_contrib")

from agents import make_agent  # noqa: E402
from agents.evaluation.rollout import run_episode  # noqa: E402
from agents.rl.agent import RLAgent  # noqa: E402
from agents.rl.loading import ALGOS  # noqa: E402
from agents.training.cli import main  # noqa: E402
from hmdp_gym import observation  # noqa: E402

REPO = Path(__file__).resolve().parents[3]
TRAIN_SCRIPT = REPO / "scripts" / "train_rl.py"
# The tests' short run: 1000 steps, one env, validation and checkpoints every 500 steps.
SHORT_RUN = "--timesteps 1000 --n-envs 1 --eval-freq 500 --eval-episodes 2 --checkpoint-freq 500".split()
SHORT_HP = {
    "dqn": ["--hp", "learning_starts=100"],
    "ppo": ["--hp", "n_steps=256"],
    "maskable-ppo": ["--hp", "n_steps=256"],
}


def _actions(agent, env, seed: int) -> list[int]:
    return [step.action for step in run_episode(env, agent, seed).steps]


# --------------------------------------------------------------------------- training end to end
@pytest.mark.slow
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
        argv.append("--no-progress")  # the DQN run shows stable-baselines3's progress bar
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
    assert config["observation"] == {  # what the model takes: every feature the env observes now
        "ego_features": list(observation.EGO_FEATURES),
        "vehicle_features": list(observation.VEHICLE_FEATURES),
        "vehicles_count": 8,
    }
    evaluations = json.loads((out / "evaluations.json").read_text())["evaluations"]
    assert [e["timesteps"] for e in evaluations][:2] == [500, 1000]
    agent = make_agent(algo, env, model_path=out / "model.zip")
    assert len(_actions(agent, env, seed=0)) > 0
    assert agent.diagnostics["decision_time_s"] > 0
    # The exported (shipped-format) model is smaller and acts exactly like the best model.
    assert export.is_file() and export.with_suffix(".json").is_file() and export.with_suffix(".png").is_file()
    assert export.stat().st_size < (out / "best_model.zip").stat().st_size
    best = RLAgent(env, algo, model_path=out / "best_model.zip")
    shipped = RLAgent(env, algo, model_path=export)
    assert _actions(best, env, seed=1) == _actions(shipped, env, seed=1)


@pytest.mark.slow
def test_shielded_training_validates_behind_the_shield_and_ships_a_shielded_model(tmp_path, env):
    out, export = tmp_path / "shielded", tmp_path / "shipped" / "maskable_ppo_shielded.zip"
    argv = ["--algo", "maskable-ppo", "--shield", "--out", str(out), *SHORT_RUN, *SHORT_HP["maskable-ppo"]]
    assert main([*argv, "--no-progress", "--export", str(export)]) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["run"]["shield"] is True and config["algo"] == "maskable-ppo"
    shipped = json.loads(export.with_suffix(".json").read_text())
    assert [e["timesteps"] for e in shipped["evaluations"]][:2] == [500, 1000]  # the curve ships too
    assert all("fallback_decisions" in e for e in shipped["evaluations"])
    agent = make_agent("maskable-ppo-shielded", env, model_path=export)
    episode = run_episode(env, agent, 0)
    assert [step.diagnostics["shield"]["mode"] for step in episode.steps] == [s.action for s in episode.steps]


def test_the_envs_in_processes_or_in_the_learner_give_the_same_weights(tmp_path):
    """--vec-env is throughput only: SubprocVecEnv and DummyVecEnv feed the learner the same data."""
    import io
    import zipfile

    import torch

    weights = {}
    for kind in ("subproc", "dummy"):
        out = tmp_path / kind
        argv = ["--algo", "maskable-ppo", "--out", str(out), "--timesteps", "256", "--n-envs", "2",
                "--vec-env", kind, "--eval-freq", "128", "--eval-episodes", "1", "--hp", "n_steps=64",
                "--hp", "batch_size=32", "--no-progress"]  # fmt: skip
        assert main(argv) == 0
        assert json.loads((out / "config.json").read_text())["segments"][0]["vec_env"] == kind
        with zipfile.ZipFile(out / "model.zip") as model:
            weights[kind] = torch.load(io.BytesIO(model.read("policy.pth")), weights_only=True)
    assert weights["subproc"].keys() == weights["dummy"].keys()
    assert all(torch.equal(weights["subproc"][k], weights["dummy"][k]) for k in weights["subproc"])


@pytest.mark.slow
def test_resume_after_kill_continues_from_the_checkpoint(tmp_path):
    out = tmp_path / "run"
    target = 1600
    args = [sys.executable, str(TRAIN_SCRIPT), "--algo", "dqn", "--timesteps", str(target), "--out", str(out)]
    args += ["--checkpoint-freq", "300", "--keep-checkpoints", "2", "--eval-freq", "0", "--no-progress"]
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
        (["--algo", "dqn", "--env-config", "{bad"], "--env-config: not valid JSON"),
        (["--algo", "dqn", "--env-config", "[1]"], "--env-config: expected a JSON object"),
        (
            ["--algo", "dqn", "--hp", "gamma=x"],
            "--hp: gamma: expected a number like its default 0.99, got 'x'",
        ),
        (
            ["--algo", "dqn", "--traffic-settings", "dense-calm-slow,dense-sudden-slow"],
            "--traffic-settings: 'dense-calm-slow,dense-sudden-slow': separate names with spaces, not commas",
        ),
        (["--timesteps", "10"], "--algo"),
        (
            ["--algo", "dqn", "--shield"],
            "--shield: needs --algo maskable-ppo (the shield is an action mask), got dqn",
        ),
    ],
)
def test_bad_arguments_fail_before_any_work_naming_the_argument(argv, named, tmp_path, capsys):
    out = tmp_path / "run"
    with pytest.raises(SystemExit) as error:
        main([*argv, "--out", str(out)])
    assert error.value.code == 2
    assert named in capsys.readouterr().err
    assert not out.exists()


def test_a_missing_out_is_an_argument_error(capsys):
    with pytest.raises(SystemExit) as error:
        main(["--algo", "dqn"])
    assert error.value.code == 2 and "--out: required" in capsys.readouterr().err
