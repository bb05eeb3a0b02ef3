"""Train, resume, export and evaluate the RL baselines (``hmdp-train``, ``scripts/train_rl.py``).

One training run writes into ``--out DIR``::

    config.json          the exact settings (env, algorithm, hyperparameters, seed, versions, timing)
    model.zip            the final model            best_model.zip   the best on the validation episodes
    evaluations.json     validation results over training     learning_curve.png  the same, plotted
    checkpoints/         periodic checkpoints (and DQN's replay buffer) for ``--resume``
    tb/                  TensorBoard logs (``tensorboard --logdir DIR/tb``)

Observations reach the model through :class:`agents.rl.ScaledObservation`, exactly as when an
:class:`agents.rl.RLAgent` acts. Validation episodes use seeds ``1_000_000 + i`` and training
envs are seeded from a hash of the run seed, so neither overlaps the evaluation seeds ``0..N-1``
of :func:`evaluate_main` and the benchmark.
"""

from __future__ import annotations

import argparse
import copy
import functools
import inspect
import json
import math
import os
import platform
import re
import shutil
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import hmdp_gym
from agents.rl.agent import ALGOS, ModelLoadError, RLAgent, ScaledObservation, algo_class

ENV_ID = hmdp_gym.ENV_ID
VALIDATION_SEED_BASE = 1_000_000  # validation episodes during training: seeds 1_000_000 + i
TRAIN_SEED_TAG = 0x4D445054  # mixed into the training envs' seeds
CHECKPOINT_RE = re.compile(r"^(?P<algo>[a-z_]+)_(?P<steps>\d+)_steps\.zip$")

# Hyperparameters of the shipped models; see docs/rl.md for how they were found.
DEFAULT_HYPERPARAMS: dict[str, dict[str, Any]] = {
    "dqn": {
        "learning_rate": 5e-4,
        "buffer_size": 15_000,
        "learning_starts": 200,
        "batch_size": 32,
        "gamma": 0.99,
        "train_freq": 1,
        "gradient_steps": 1,
        "target_update_interval": 50,
        "exploration_fraction": 0.3,
        "exploration_final_eps": 0.05,
        "policy_kwargs": {"net_arch": [256, 256]},
    },
    "ppo": {
        "learning_rate": 5e-4,
        "n_steps": 256,
        "batch_size": 64,
        "n_epochs": 10,
        "gamma": 0.95,
        "gae_lambda": 0.95,
        "ent_coef": 0.01,
        "policy_kwargs": {"net_arch": [256, 256]},
    },
}
DEFAULT_HYPERPARAMS["maskable-ppo"] = copy.deepcopy(DEFAULT_HYPERPARAMS["ppo"])

DEFAULTS = {
    "timesteps": 100_000,
    "seed": 0,
    "n_envs": 1,
    "scenario": "random",
    "traffic_settings": None,
    "low_level": "mpc",
    "eval_freq": 10_000,
    "eval_episodes": 100,
    "checkpoint_freq": 10_000,
    "keep_checkpoints": 2,
}


# --------------------------------------------------------------------------- environments
def make_env(env_config: dict) -> gym.Env:
    """One training env: ``hmdp-lane-change-v0`` -> :class:`ScaledObservation` -> ``Monitor``."""
    from stable_baselines3.common.monitor import Monitor

    env = gym.make(ENV_ID, config=copy.deepcopy(env_config))
    return Monitor(ScaledObservation(env), info_keywords=("success", "crashed"))


def make_vec_env(env_config: dict, n_envs: int):
    """``n_envs`` training envs: a ``DummyVecEnv`` for one, a ``SubprocVecEnv`` for more."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [functools.partial(make_env, env_config) for _ in range(n_envs)]
    return SubprocVecEnv(fns) if n_envs > 1 else DummyVecEnv(fns)


def training_seed(seed: int, num_timesteps: int) -> int:
    """Seed of the training envs (env i gets this + i) for a run seed and a starting timestep."""
    return int(
        np.random.SeedSequence([TRAIN_SEED_TAG, seed, num_timesteps]).generate_state(1)[0] % (2**31 - 1000)
    )


# --------------------------------------------------------------------------- evaluation
def run_episodes(agent: Any, env: gym.Env, seeds: list[int]) -> list[dict]:
    """Run one episode per seed with ``agent`` on the raw env; per-episode results.

    Each result has ``seed``, ``success``, ``crashed``, ``return``, ``length`` (decisions),
    ``invalid`` (requests f did not allow), ``masked`` (requests outside ``info["action_mask"]``,
    counted before the step), ``traffic_setting`` and ``decision_time_s`` (mean per decision).
    """
    results = []
    for seed in seeds:
        obs, info = env.reset(seed=int(seed))
        agent.reset(seed=int(seed))
        total, length, invalid, masked, decide = 0.0, 0, 0, 0, 0.0
        done = False
        while not done:
            start = time.perf_counter()
            action = int(agent.act(obs, info))
            decide += time.perf_counter() - start
            masked += int(not info["action_mask"][action])
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            length += 1
            invalid += int(info["invalid_action"])
            done = terminated or truncated
        results.append(
            {
                "seed": int(seed),
                "success": bool(info["success"]),
                "crashed": bool(info["crashed"]),
                "return": total,
                "length": length,
                "invalid": invalid,
                "masked": masked,
                "traffic_setting": info.get("traffic_setting"),
                "decision_time_s": decide / max(length, 1),
            }
        )
    return results


def summarize(results: list[dict]) -> dict:
    """Rates and means over :func:`run_episodes` results."""
    n = len(results)
    returns = np.array([r["return"] for r in results], dtype=float)
    decisions = sum(r["length"] for r in results)
    return {
        "episodes": n,
        "success_rate": sum(r["success"] for r in results) / n,
        "collision_rate": sum(r["crashed"] for r in results) / n,
        "mean_return": float(returns.mean()),
        "std_return": float(returns.std()),
        "mean_length": decisions / n,
        "invalid_rate": sum(r["invalid"] for r in results) / max(decisions, 1),
        "masked_actions": sum(r["masked"] for r in results),
        "mean_decision_time_s": sum(r["decision_time_s"] * r["length"] for r in results) / max(decisions, 1),
    }


def wilson_interval(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a rate."""
    if n == 0:
        return (0.0, 1.0)
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))


# --------------------------------------------------------------------------- callbacks
def _callbacks():
    """Callback classes, built lazily so that importing this module does not import torch."""
    from stable_baselines3.common.callbacks import BaseCallback

    class CheckpointCallback(BaseCallback):
        """Save a checkpoint every ``save_freq`` timesteps, atomically (tmp file + rename).

        DQN's replay buffer is saved before the model, so a checkpoint zip implies its buffer.
        """

        def __init__(
            self, save_freq: int, directory: Path, prefix: str, keep: int, replay_buffer: bool
        ) -> None:
            super().__init__()
            self.save_freq = save_freq
            self.directory = directory
            self.prefix = prefix
            self.keep = keep
            self.replay_buffer = replay_buffer
            self._last = 0

        def _on_training_start(self) -> None:
            self._last = self.num_timesteps

        def _on_step(self) -> bool:
            if self.num_timesteps - self._last >= self.save_freq:
                self._last = self.num_timesteps
                save_checkpoint(self.model, self.directory, self.prefix, self.replay_buffer, self.keep)
            return True

    class ValidationCallback(BaseCallback):
        """Every ``eval_freq`` timesteps, run the same seeded validation episodes; keep the best model.

        "Best" is the highest success rate, ties broken by the mean return. Results go to
        TensorBoard (``eval/*``), ``evaluations.json`` and ``learning_curve.png``.
        """

        def __init__(
            self, algo: str, env_config: dict, out: Path, eval_freq: int, episodes: int, history: dict
        ) -> None:
            super().__init__()
            self.algo = algo
            self.env = gym.make(ENV_ID, config=copy.deepcopy(env_config))
            self.out = out
            self.eval_freq = eval_freq
            self.seeds = [VALIDATION_SEED_BASE + i for i in range(episodes)]
            self.history = history
            self.eval_time_s = 0.0
            self._last = 0

        def _on_training_start(self) -> None:
            self._last = self.num_timesteps

        def _on_step(self) -> bool:
            if self.eval_freq > 0 and self.num_timesteps - self._last >= self.eval_freq:
                self._last = self.num_timesteps
                self.evaluate()
            return True

        def evaluate(self) -> dict:
            start = time.perf_counter()
            agent = RLAgent.from_model(self.env, self.algo, self.model, deterministic=True)
            stats = summarize(run_episodes(agent, self.env, self.seeds))
            stats["timesteps"] = int(self.num_timesteps)
            self.history["evaluations"].append(stats)
            score = [stats["success_rate"], stats["mean_return"]]
            best = self.history.get("best")
            if best is None or score > best["score"]:
                self.history["best"] = {"timesteps": stats["timesteps"], "score": score}
                atomic_save(self.model, self.out / "best_model.zip")
            for key in ("success_rate", "collision_rate", "mean_return", "mean_length", "invalid_rate"):
                self.logger.record(f"eval/{key}", stats[key])
            self.logger.dump(self.num_timesteps)
            write_json(self.out / "evaluations.json", self.history)
            plot_learning_curve(self.history["evaluations"], self.out / "learning_curve.png", title=self.algo)
            self.eval_time_s += time.perf_counter() - start
            _say(
                f"[eval] {stats['timesteps']} steps: success {stats['success_rate']:.0%}, "
                f"collisions {stats['collision_rate']:.0%}, return {stats['mean_return']:.1f}"
            )
            return stats

    class EpisodeStatsCallback(BaseCallback):
        """Log the training episodes' success and collision rates (``rollout/*``) to TensorBoard."""

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            episodes = [e for e in self.model.ep_info_buffer if "success" in e]
            if episodes:
                self.logger.record("rollout/success_rate", float(np.mean([e["success"] for e in episodes])))
                self.logger.record("rollout/collision_rate", float(np.mean([e["crashed"] for e in episodes])))

    return CheckpointCallback, ValidationCallback, EpisodeStatsCallback


def _load_average() -> list[float] | None:
    """1, 5 and 15 min load averages (other processes share the CPU), where the OS reports them."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _say(message: str) -> None:
    print(message, flush=True)


# --------------------------------------------------------------------------- files
def write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(_jsonable(data), indent=2) + "\n")
    os.replace(tmp, path)


def _jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def atomic_save(model: Any, path: Path) -> None:
    """``model.save(path)`` through a temporary file, so an interruption never leaves half a zip."""
    tmp = path.with_name(path.stem + ".tmp.zip")
    model.save(tmp)
    os.replace(tmp, path)


def save_checkpoint(model: Any, directory: Path, prefix: str, replay_buffer: bool, keep: int) -> Path:
    """Write ``{prefix}_{steps}_steps.zip`` (and the replay buffer) in ``directory``; prune old ones."""
    directory.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    if replay_buffer:
        buffer = directory / f"{prefix}_replay_buffer_{steps}_steps.pkl"
        tmp = buffer.with_name(buffer.name + ".tmp")
        model.save_replay_buffer(tmp)
        os.replace(tmp, buffer)
    path = directory / f"{prefix}_{steps}_steps.zip"
    atomic_save(model, path)
    for old_steps, old in list_checkpoints(directory)[:-keep] if keep > 0 else []:
        old.unlink(missing_ok=True)
        (directory / f"{prefix}_replay_buffer_{old_steps}_steps.pkl").unlink(missing_ok=True)
    return path


def list_checkpoints(directory: Path) -> list[tuple[int, Path]]:
    """Complete checkpoints in ``directory`` as ``(timesteps, path)``, oldest first."""
    if not directory.is_dir():
        return []
    found = []
    for path in directory.iterdir():
        match = CHECKPOINT_RE.match(path.name)
        if match:
            found.append((int(match["steps"]), path))
    return sorted(found)


def plot_learning_curve(evaluations: list[dict], path: Path, title: str = "") -> None:
    """PNG of validation success / collision rate and mean return against timesteps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [e["timesteps"] for e in evaluations]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8, 3), dpi=80)
    ax1.plot(steps, [e["success_rate"] for e in evaluations], "o-", label="success")
    ax1.plot(steps, [e["collision_rate"] for e in evaluations], "s--", label="collision")
    ax1.set_ylim(-0.03, 1.03)
    ax1.set_xlabel("timesteps")
    ax1.set_ylabel("rate (validation episodes)")
    ax1.legend(loc="best", fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.plot(steps, [e["mean_return"] for e in evaluations], "o-", color="tab:green")
    ax2.set_xlabel("timesteps")
    ax2.set_ylabel("mean return")
    ax2.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


def versions() -> dict[str, str]:
    """Versions of the packages that determine a trained model."""
    import importlib.metadata as md

    found = {"python": platform.python_version(), "platform": platform.platform()}
    for name in (
        "hmdp-gym",
        "torch",
        "stable-baselines3",
        "sb3-contrib",
        "gymnasium",
        "highway-env",
        "numpy",
        "osqp",
    ):
        try:
            found[name] = md.version(name)
        except md.PackageNotFoundError:
            found[name] = "not installed"
    found["hmdp_gym_sources_sha256"] = env_source_digest()
    return found


def env_source_digest() -> str:
    """SHA-256 over the ``hmdp_gym`` sources: tells whether the env changed since a model was trained."""
    import hashlib

    digest = hashlib.sha256()
    for path in sorted(Path(hmdp_gym.__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def export_model(src: Path, dst: Path, algo: str) -> Path:
    """Copy a model for shipping: the optimizer's running statistics are dropped (kept: weights).

    A shipped model acts exactly as ``src``; training it further restarts the optimizer's moments.
    """
    model = algo_class(algo).load(src, device="cpu")
    policy = model.policy
    params = policy.q_net.parameters() if algo == "dqn" else policy.parameters()  # DQN: online net only
    policy.optimizer = policy.optimizer_class(params, lr=model.lr_schedule(1.0), **policy.optimizer_kwargs)
    model.ep_info_buffer.clear()
    model.ep_success_buffer.clear()
    dst.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(model, dst)
    return dst


# --------------------------------------------------------------------------- arguments
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hmdp-train",
        description="Train a DQN, PPO or MaskablePPO baseline on hmdp-lane-change-v0 (stable-baselines3).",
    )
    add = parser.add_argument
    add("--algo", choices=ALGOS, help="algorithm (required unless --resume reads it from DIR/config.json)")
    add(
        "--timesteps",
        type=int,
        default=None,
        help=f"total env steps to train for (default {DEFAULTS['timesteps']})",
    )
    add(
        "--seed",
        type=int,
        default=None,
        help=f"run seed: torch, numpy, training envs (default {DEFAULTS['seed']})",
    )
    add("--n-envs", type=int, default=None, help="parallel training envs; > 1 uses SubprocVecEnv (default 1)")
    add(
        "--scenario",
        default=None,
        help='"random", "paper", "nominal" or a scenario JSON file (default "random")',
    )
    add(
        "--traffic-settings",
        default=None,
        help='comma-separated random traffic settings, or "all" (default all 18)',
    )
    add("--low-level", choices=("mpc", "ideal"), default=None, help='the env\'s low level (default "mpc")')
    add(
        "--env-config",
        default=None,
        help="JSON dict of further env config keys, e.g. '{\"vehicles_count\": 8}'",
    )
    add(
        "--hp",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a hyperparameter (VALUE is JSON); repeatable; net_arch=[64,64] sets the policy network",
    )
    add("--out", type=Path, required=True, help="run directory")
    add("--resume", action="store_true", help="continue the run in --out from its latest checkpoint")
    add("--overwrite", action="store_true", help="delete an existing run in --out first")
    add(
        "--eval-freq",
        type=int,
        default=None,
        help=f"timesteps between validations, 0 disables (default {DEFAULTS['eval_freq']})",
    )
    add(
        "--eval-episodes",
        type=int,
        default=None,
        help=f"validation episodes (default {DEFAULTS['eval_episodes']})",
    )
    add(
        "--checkpoint-freq",
        type=int,
        default=None,
        help=f"timesteps between checkpoints (default {DEFAULTS['checkpoint_freq']})",
    )
    add(
        "--keep-checkpoints",
        type=int,
        default=None,
        help=f"checkpoints kept (default {DEFAULTS['keep_checkpoints']})",
    )
    add(
        "--export",
        type=Path,
        default=None,
        help="after training, write a compact copy of the best model here (+ .json config and .png curve)",
    )
    add("--threads", type=int, default=1, help="torch threads")
    add("--no-progress-bar", action="store_true", help="no progress bar (e.g. when logging to a file)")
    return parser


RESUMABLE = (
    "algo",
    "seed",
    "n_envs",
    "scenario",
    "traffic_settings",
    "low_level",
    "env_config",
    "eval_episodes",
)


def resolve_run(args: argparse.Namespace, parser: argparse.ArgumentParser) -> dict:
    """Check every argument and return the run's settings; nothing is trained or written yet.

    With ``--resume`` the settings come from ``DIR/config.json``; an argument that contradicts
    them is an error naming it (``--timesteps`` may raise the target).
    """
    out: Path = args.out
    config_path = out / "config.json"
    if args.resume and args.overwrite:
        parser.error("--resume: cannot be combined with --overwrite")
    if args.resume:
        if not config_path.is_file():
            parser.error(f"--resume: {config_path} not found; is {out} a training run directory?")
        try:
            saved = json.loads(config_path.read_text())
        except json.JSONDecodeError as error:
            parser.error(f"--resume: {config_path} is not valid JSON ({error})")
        run = dict(saved["run"])
        given = _given(args)
        for key in RESUMABLE:
            if key in given and given[key] != run.get(key):
                parser.error(
                    f"--{key.replace('_', '-')}: the run in {out} used {run.get(key)!r}, got {given[key]!r}"
                )
        if args.hp and _hyperparams(run["algo"], args.hp, parser) != saved["hyperparams"]:
            parser.error(
                f"--hp: differs from the hyperparameters of the run in {out}; a resumed run keeps its own"
            )
        for key in ("timesteps", "eval_freq", "checkpoint_freq", "keep_checkpoints"):
            if key in given:
                run[key] = given[key]
        run["hyperparams"] = saved["hyperparams"]
        if not list_checkpoints(out / "checkpoints"):
            parser.error(f"--resume: no checkpoint in {out / 'checkpoints'} to resume from")
    else:
        if args.algo is None:
            parser.error("--algo: required (one of dqn, ppo, maskable-ppo)")
        if out.exists() and not out.is_dir():
            parser.error(f"--out: {out} exists and is not a directory")
        if out.is_dir() and (config_path.exists() or (out / "checkpoints").exists()) and not args.overwrite:
            parser.error(
                f"--out: {out} already holds a training run; pass --resume to continue it or --overwrite"
            )
        run = {**DEFAULTS, **_given(args)}
        run["env_config"] = run.get("env_config") or {}
        run["hyperparams"] = _hyperparams(args.algo, args.hp, parser)
    _check_numbers(run, parser)
    run["env_overrides"] = _env_overrides(run, parser)
    return run


def _given(args: argparse.Namespace) -> dict:
    """Arguments given on the command line, parsed (None means not given)."""
    given = {}
    for key in (
        "algo",
        "timesteps",
        "seed",
        "n_envs",
        "scenario",
        "low_level",
        "eval_freq",
        "eval_episodes",
        "checkpoint_freq",
        "keep_checkpoints",
    ):
        value = getattr(args, key)
        if value is not None:
            given[key] = value
    if args.traffic_settings is not None:
        names = [s.strip() for s in args.traffic_settings.split(",") if s.strip()]
        given["traffic_settings"] = None if names == ["all"] else names
    if args.env_config is not None:
        try:
            value = json.loads(args.env_config)
        except json.JSONDecodeError as error:
            raise SystemExit(f"hmdp-train: error: --env-config: not valid JSON ({error})") from error
        if not isinstance(value, dict):
            raise SystemExit(f"hmdp-train: error: --env-config: expected a JSON object, got {value!r}")
        given["env_config"] = value
    return given


def _check_numbers(run: dict, parser: argparse.ArgumentParser) -> None:
    for key, low in (
        ("timesteps", 1),
        ("n_envs", 1),
        ("eval_episodes", 1),
        ("checkpoint_freq", 1),
        ("eval_freq", 0),
        ("seed", 0),
        ("keep_checkpoints", 1),
    ):
        if not isinstance(run[key], int) or run[key] < low:
            parser.error(f"--{key.replace('_', '-')}: expected an integer >= {low}, got {run[key]!r}")
    cpus = os.cpu_count() or 1
    if run["n_envs"] > 8 * cpus:
        parser.error(f"--n-envs: {run['n_envs']} processes on {cpus} cores is surely a mistake")


def _env_overrides(run: dict, parser: argparse.ArgumentParser) -> dict:
    """The env config the run passes to ``gym.make``; made once here, so a bad value fails now."""
    overrides = dict(run["env_config"])
    for key in ("scenario", "traffic_settings", "low_level"):
        if key in overrides and run.get(key) not in (None, DEFAULTS[key]):
            parser.error(f"--env-config: {key!r} is also given as --{key.replace('_', '-')}")
    scenario = run["scenario"]
    if isinstance(scenario, str) and scenario.endswith(".json"):
        scenario = str(Path(scenario).resolve())
    overrides.setdefault("scenario", scenario)
    overrides.setdefault("traffic_settings", run["traffic_settings"])
    overrides.setdefault("low_level", run["low_level"])
    try:
        env = gym.make(ENV_ID, config=copy.deepcopy(overrides))
        env.reset(seed=0)
        env.close()
    except ValueError as error:
        text = str(error)
        for key in ("scenario", "traffic_settings", "low_level"):
            if text.startswith((f"config.{key}", key)) and key not in run["env_config"]:
                parser.error(f"--{key.replace('_', '-')}: {text}")
        parser.error(f"--env-config: {text}")
    return overrides


def _hyperparams(algo: str, overrides: list[str], parser: argparse.ArgumentParser) -> dict:
    hp = copy.deepcopy(DEFAULT_HYPERPARAMS[algo])
    allowed = set(inspect.signature(algo_class(algo).__init__).parameters) - {
        "self",
        "policy",
        "env",
        "seed",
        "device",
        "tensorboard_log",
        "verbose",
        "_init_setup_model",
    }
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            parser.error(f"--hp: expected KEY=VALUE, got {item!r}")
        try:
            value = json.loads(text)
        except json.JSONDecodeError:
            value = text
        if key == "net_arch":
            if not (isinstance(value, list) and all(isinstance(v, int) and v > 0 for v in value)):
                parser.error(f"--hp: net_arch: expected a list of positive layer sizes, got {text!r}")
            hp.setdefault("policy_kwargs", {})["net_arch"] = value
        elif key not in allowed:
            parser.error(f"--hp: {key!r} is not a {algo} hyperparameter; expected one of {sorted(allowed)}")
        else:
            hp[key] = value
    return hp


# --------------------------------------------------------------------------- training
def train(run: dict, out: Path, resume: bool, progress_bar: bool = True, threads: int = 1) -> dict:
    """Train (or resume) the run described by ``run`` in ``out``; returns the final config dict."""
    import torch

    torch.set_num_threads(max(1, threads))
    algo = run["algo"]
    cls = algo_class(algo)
    out.mkdir(parents=True, exist_ok=True)
    checkpoints = out / "checkpoints"
    prefix = algo.replace("-", "_")
    config_path = out / "config.json"
    history = {"evaluations": [], "best": None}
    vec_env = make_vec_env(run["env_overrides"], run["n_envs"])
    if resume:
        config = json.loads(config_path.read_text())
        config["run"] = {k: v for k, v in run.items() if k != "hyperparams"}
        start_steps, checkpoint = list_checkpoints(checkpoints)[-1]
        model = cls.load(checkpoint, env=vec_env, device="cpu", tensorboard_log=str(out / "tb"))
        buffer = checkpoints / f"{prefix}_replay_buffer_{start_steps}_steps.pkl"
        if hasattr(model, "load_replay_buffer") and buffer.is_file():
            model.load_replay_buffer(buffer)
        if (out / "evaluations.json").is_file():
            history = json.loads((out / "evaluations.json").read_text())
        history["evaluations"] = [e for e in history["evaluations"] if e["timesteps"] <= start_steps]
        best = history.get("best")
        if best is not None and best["timesteps"] > start_steps:  # the best came after the checkpoint: lost
            history["best"] = None
            (out / "best_model.zip").unlink(missing_ok=True)
        _say(
            f"Resuming {out} from {checkpoint.name} at timestep {start_steps}; training to {run['timesteps']}"
        )
    else:
        if out.exists():
            for name in ("checkpoints", "tb"):
                shutil.rmtree(out / name, ignore_errors=True)
            for name in (
                "config.json",
                "model.zip",
                "best_model.zip",
                "evaluations.json",
                "learning_curve.png",
            ):
                (out / name).unlink(missing_ok=True)
        start_steps = 0
        config = {
            "algo": algo,
            "env_id": ENV_ID,
            "run": {k: v for k, v in run.items() if k != "hyperparams"},
            "hyperparams": run["hyperparams"],
            "policy": "MlpPolicy",
            "observation_wrapper": "agents.rl.ScaledObservation (obs / hmdp_gym.observation.feature_scale(K), float32)",
            "validation_seeds": f"{VALIDATION_SEED_BASE}..{VALIDATION_SEED_BASE + run['eval_episodes'] - 1}",
            "versions": versions(),
            "command": sys.argv,
            "segments": [],
        }
        probe = gym.make(ENV_ID, config=copy.deepcopy(run["env_overrides"]))
        config["env_config"] = _jsonable(probe.unwrapped.config)
        probe.close()
        model = cls(
            "MlpPolicy",
            vec_env,
            seed=run["seed"],
            device="cpu",
            tensorboard_log=str(out / "tb"),
            verbose=0,
            **run["hyperparams"],
        )
    model.set_random_seed(training_seed(run["seed"], start_steps))
    vec_env.seed(training_seed(run["seed"], start_steps))
    segment = {
        "start_timestep": start_steps,
        "n_envs": run["n_envs"],
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "train_seed": training_seed(run["seed"], start_steps),
        "cpus": os.cpu_count(),
        "load_average_start": _load_average(),
    }
    config["segments"].append(segment)
    config["status"] = "running"
    write_json(config_path, config)

    checkpoint_cb, validation_cb, stats_cb = _callbacks()
    validation = validation_cb(
        algo, run["env_overrides"], out, run["eval_freq"], run["eval_episodes"], history
    )
    callbacks = [
        checkpoint_cb(
            run["checkpoint_freq"], checkpoints, prefix, run["keep_checkpoints"], replay_buffer=algo == "dqn"
        ),
        validation,
        stats_cb(),
    ]
    remaining = run["timesteps"] - start_steps
    wall_start = time.perf_counter()
    if remaining > 0:
        model.learn(
            total_timesteps=remaining,
            callback=callbacks,
            reset_num_timesteps=not resume,
            tb_log_name=prefix,
            progress_bar=progress_bar,
        )
    else:
        _say(f"Nothing to train: the checkpoint is at {start_steps} >= --timesteps {run['timesteps']}")
    learn_s = time.perf_counter() - wall_start
    validation_in_learn_s = validation.eval_time_s
    steps = int(model.num_timesteps) - start_steps
    # Final validation, checkpoint and model.
    validation.model = model
    if run["eval_freq"] > 0 and (
        not history["evaluations"] or history["evaluations"][-1]["timesteps"] != model.num_timesteps
    ):
        validation.num_timesteps = model.num_timesteps
        validation.evaluate()
    save_checkpoint(model, checkpoints, prefix, algo == "dqn", run["keep_checkpoints"])
    atomic_save(model, out / "model.zip")
    if not (out / "best_model.zip").exists():
        shutil.copyfile(out / "model.zip", out / "best_model.zip")
    vec_env.close()
    wall_s = time.perf_counter() - wall_start
    segment.update(
        {
            "end_timestep": int(model.num_timesteps),
            "env_steps": steps,
            "learn_wall_s": round(learn_s, 2),
            "validation_wall_s": round(validation.eval_time_s, 2),
            "wall_s": round(wall_s, 2),
            "env_steps_per_s": round(steps / learn_s, 1) if learn_s > 0 else None,
            "env_steps_per_s_excluding_validation": round(
                steps / max(learn_s - validation_in_learn_s, 1e-9), 1
            )
            if steps
            else None,
            "load_average_end": _load_average(),
        }
    )
    config["status"] = "done"
    config["num_timesteps"] = int(model.num_timesteps)
    config["best"] = history.get("best")
    config["final_validation"] = history["evaluations"][-1] if history["evaluations"] else None
    config["wall_s_total"] = round(sum(s.get("wall_s", 0.0) for s in config["segments"]), 2)
    write_json(config_path, config)
    if history["evaluations"]:
        plot_learning_curve(history["evaluations"], out / "learning_curve.png", title=algo)
    _say(
        f"Done: {out / 'model.zip'} at {model.num_timesteps} timesteps; {steps} steps in {learn_s:.0f} s "
        f"({segment['env_steps_per_s']} env steps/s); best validation {history.get('best')}"
    )
    return config


def export_run(out: Path, dst: Path, algo: str) -> None:
    """Write the run's best model (compact), its config (.json) and learning curve (.png) at ``dst``."""
    export_model(out / "best_model.zip", dst, algo)
    config = json.loads((out / "config.json").read_text())
    config["exported_from"] = str(out / "best_model.zip")
    write_json(dst.with_suffix(".json"), config)
    if (out / "learning_curve.png").is_file():
        shutil.copyfile(out / "learning_curve.png", dst.with_suffix(".png"))
    _say(
        f"Exported {dst} ({dst.stat().st_size / 1024:.0f} kB), {dst.with_suffix('.json').name}, {dst.with_suffix('.png').name}"
    )


def main(argv: list[str] | None = None) -> int:
    """``hmdp-train``: parse, validate, train (or resume), optionally export."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.threads < 1:
        parser.error(f"--threads: expected an integer >= 1, got {args.threads}")
    if args.export is not None and args.export.suffix != ".zip":
        parser.error(f"--export: expected a path ending in .zip, got {args.export}")
    run = resolve_run(args, parser)
    warnings.filterwarnings("ignore", message="rich is experimental")  # tqdm's note on SB3's progress bar
    train(run, args.out, resume=args.resume, progress_bar=not args.no_progress_bar, threads=args.threads)
    if args.export is not None:
        export_run(args.out, args.export, run["algo"])
    return 0


# --------------------------------------------------------------------------- evaluation command
def evaluate_main(argv: list[str] | None = None) -> int:
    """``scripts/eval_rl.py``: success and collision rates of agents over seeded random episodes.

    Every agent runs the same episodes: seeds 0..N-1 of the env config given.
    """
    from agents import AGENT_NAMES, make_agent

    parser = argparse.ArgumentParser(
        prog="eval_rl",
        description="Success and collision rates of agents over the same seeded episodes (seeds 0..N-1).",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    parser.add_argument(
        "--agents", default="dqn,ppo,maskable-ppo,hmdp-mpc,rule-based", help="comma-separated agent names"
    )
    parser.add_argument("--episodes", type=int, default=200, help="episodes per agent (seeds 0..N-1)")
    parser.add_argument("--seed-start", type=int, default=0, help="first seed")
    parser.add_argument(
        "--scenario", default="random", help='"random", "paper", "nominal" or a scenario JSON file'
    )
    parser.add_argument("--traffic-settings", default=None, help='comma-separated settings or "all"')
    parser.add_argument("--low-level", choices=("mpc", "ideal"), default="mpc", help="the env's low level")
    parser.add_argument(
        "--model",
        action="append",
        default=[],
        metavar="NAME=PATH",
        help="model file of an RL agent (default: the shipped one); repeatable",
    )
    parser.add_argument(
        "--json", type=Path, default=None, help="write per-agent summaries and per-episode results here"
    )
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.agents.split(",") if n.strip()]
    for name in names:
        if name not in AGENT_NAMES:
            parser.error(f"--agents: unknown agent {name!r}, expected names from {list(AGENT_NAMES)}")
    if args.episodes < 1:
        parser.error(f"--episodes: expected an integer >= 1, got {args.episodes}")
    models = {}
    for item in args.model:
        name, sep, path = item.partition("=")
        if not sep or name not in ALGOS:
            parser.error(f"--model: expected NAME=PATH with NAME in {list(ALGOS)}, got {item!r}")
        models[name] = Path(path)
    settings = None
    if args.traffic_settings and args.traffic_settings != "all":
        settings = [s.strip() for s in args.traffic_settings.split(",")]
    env_config = {"scenario": args.scenario, "traffic_settings": settings, "low_level": args.low_level}
    try:
        env = gym.make(ENV_ID, config=env_config)
    except ValueError as error:
        parser.error(str(error))
    seeds = list(range(args.seed_start, args.seed_start + args.episodes))
    report: dict[str, Any] = {"env_config": env_config, "seeds": [seeds[0], seeds[-1]], "agents": {}}
    failed = False
    print(
        f"{'agent':<14}{'success':>9}{'95% CI':>15}{'collision':>11}{'95% CI':>15}{'return':>9}{'invalid':>9}{'ms/dec':>8}{'wall s':>8}"
    )
    for name in names:
        try:
            kwargs = {"model_path": models[name]} if name in models else {}
            agent = make_agent(name, env, **kwargs)
        except (ImportError, ModelLoadError) as error:
            print(f"{name:<14} not available: {error}", flush=True)
            report["agents"][name] = {"error": str(error)}
            failed = True
            continue
        start = time.perf_counter()
        results = run_episodes(agent, env, seeds)
        stats = summarize(results)
        stats["wall_s"] = time.perf_counter() - start
        n = stats["episodes"]
        s_ci = wilson_interval(round(stats["success_rate"] * n), n)
        c_ci = wilson_interval(round(stats["collision_rate"] * n), n)
        print(
            f"{name:<14}{stats['success_rate']:>9.1%}{f'{s_ci[0]:.1%}-{s_ci[1]:.1%}':>15}{stats['collision_rate']:>11.1%}"
            f"{f'{c_ci[0]:.1%}-{c_ci[1]:.1%}':>15}{stats['mean_return']:>9.1f}{stats['invalid_rate']:>9.1%}"
            f"{1000 * stats['mean_decision_time_s']:>8.2f}{stats['wall_s']:>8.0f}",
            flush=True,
        )
        report["agents"][name] = {"summary": stats, "episodes": results}
    if args.json is not None:
        write_json(args.json, report)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
