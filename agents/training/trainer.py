"""Train, resume and export one RL baseline.

One training run writes into its directory::

    config.json          the exact settings (env, algorithm, hyperparameters, seed, versions, timing)
    model.zip            the final model            best_model.zip   the best on the validation episodes
    evaluations.json     validation results over training     learning_curve.png  the same, plotted
    checkpoints/         periodic checkpoints (and DQN's replay buffer) for ``--resume``
    tb/                  TensorBoard logs (``tensorboard --logdir DIR/tb``)

Observations reach the model through :class:`agents.rl.observation.ScaledObservation`, exactly as
when an :class:`agents.rl.agent.RLAgent` acts. Validation episodes use seeds ``1_000_000 + i`` and
training envs are seeded from a hash of the run seed, so neither overlaps the benchmark's seeds.
"""

from __future__ import annotations

import contextlib
import copy
import functools
import json
import os
import shutil
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

import hmdp_gym
from agents.evaluation.provenance import versions
from agents.rl.loading import algo_class
from agents.rl.observation import ObservationLayout, ScaledObservation, check_env_space
from agents.rl.shield import ShieldedEnv
from agents.training.callbacks import (
    VALIDATION_SEED_BASE,
    CheckpointCallback,
    EpisodeStatsCallback,
    ValidationCallback,
)
from agents.training.files import (
    atomic_save,
    export_model,
    jsonable,
    list_checkpoints,
    plot_learning_curve,
    save_checkpoint,
    write_json,
)

TRAIN_SEED_TAG = 0x4D445054  # mixed into the training envs' seeds
RUN_FILES = ("config.json", "model.zip", "best_model.zip", "evaluations.json", "learning_curve.png")


def make_env(env_config: dict, shield: bool = False) -> gym.Env:
    """One training env: ``hmdp-lane-change-v0`` [-> :class:`ShieldedEnv`] -> :class:`ScaledObservation`
    -> ``Monitor``; with ``shield`` the learner's action mask is the shield's."""
    from stable_baselines3.common.monitor import Monitor

    env = gym.make(hmdp_gym.ENV_ID, config=copy.deepcopy(env_config))
    if shield:
        env = ShieldedEnv(env)
    return Monitor(ScaledObservation(env), info_keywords=("success", "crashed"))


def vec_env_kind(kind: str, n_envs: int) -> str:
    """``"subproc"`` or ``"dummy"`` for ``n_envs`` envs (one env: dummy, a process would only add IPC)."""
    if n_envs == 1:
        return "dummy"
    if kind != "auto":
        return kind
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    return "subproc" if n_envs + 1 <= cores else "dummy"


def make_vec_env(env_config: dict, n_envs: int, kind: str = "auto", shield: bool = False):
    """``n_envs`` training envs (behind the shield if ``shield``) in a ``SubprocVecEnv`` or a
    ``DummyVecEnv`` (:func:`vec_env_kind`)."""
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv

    fns = [functools.partial(make_env, env_config, shield) for _ in range(n_envs)]
    return SubprocVecEnv(fns) if vec_env_kind(kind, n_envs) == "subproc" else DummyVecEnv(fns)


def training_seed(seed: int, num_timesteps: int) -> int:
    """Seed of the training envs (env i gets this + i) for a run seed and a starting timestep."""
    return int(
        np.random.SeedSequence([TRAIN_SEED_TAG, seed, num_timesteps]).generate_state(1)[0] % (2**31 - 1000)
    )


def _load_average() -> list[float] | None:
    """1, 5 and 15 min load averages (other processes share the CPU), where the OS reports them."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (AttributeError, OSError):
        return None


def _resume(run: dict, out: Path, vec_env) -> tuple[Any, dict, dict, int]:
    """The model, config and validation history at the latest checkpoint, and its timestep."""
    algo, checkpoints = run["algo"], out / "checkpoints"
    config = json.loads((out / "config.json").read_text())
    config["run"] = {k: v for k, v in run.items() if k != "hyperparams"}
    start_steps, checkpoint = list_checkpoints(checkpoints)[-1]
    model = algo_class(algo).load(checkpoint, env=vec_env, device="cpu", tensorboard_log=str(out / "tb"))
    buffer = checkpoints / f"{algo.replace('-', '_')}_replay_buffer_{start_steps}_steps.pkl"
    if hasattr(model, "load_replay_buffer") and buffer.is_file():
        model.load_replay_buffer(buffer)
    history = {"evaluations": [], "best": None}
    if (out / "evaluations.json").is_file():
        history = json.loads((out / "evaluations.json").read_text())
    history["evaluations"] = [e for e in history["evaluations"] if e["timesteps"] <= start_steps]
    best = history.get("best")
    if best is not None and best["timesteps"] > start_steps:  # the best came after the checkpoint: lost
        history["best"] = None
        (out / "best_model.zip").unlink(missing_ok=True)
    print(f"Resuming {out} from {checkpoint.name} at timestep {start_steps}; training to {run['timesteps']}")
    return model, config, history, start_steps


def _fresh(run: dict, out: Path, vec_env) -> tuple[Any, dict, dict, int]:
    """A new model and config (a previous run's files in ``out`` removed)."""
    for name in ("checkpoints", "tb"):
        shutil.rmtree(out / name, ignore_errors=True)
    for name in RUN_FILES:
        (out / name).unlink(missing_ok=True)
    config = {
        "algo": run["algo"],
        "env_id": hmdp_gym.ENV_ID,
        "run": {k: v for k, v in run.items() if k != "hyperparams"},
        "hyperparams": run["hyperparams"],
        "policy": "MlpPolicy",
        "observation_wrapper": "agents.rl.observation.ScaledObservation (the observation's features / hmdp_gym.observation.feature_scale(K), float32)",
        "validation_seeds": f"{VALIDATION_SEED_BASE}..{VALIDATION_SEED_BASE + run['eval_episodes'] - 1}",
        "versions": versions(),
        "command": sys.argv,
        "segments": [],
    }
    probe = gym.make(hmdp_gym.ENV_ID, config=copy.deepcopy(run["env_overrides"]))
    config["env_config"] = jsonable(probe.unwrapped.config)
    config["observation"] = ObservationLayout.current(check_env_space(probe.observation_space)).to_dict()
    probe.close()
    model = algo_class(run["algo"])(
        "MlpPolicy",
        vec_env,
        seed=run["seed"],
        device="cpu",
        tensorboard_log=str(out / "tb"),
        verbose=0,
        **run["hyperparams"],
    )
    return model, config, {"evaluations": [], "best": None}, 0


def _segment_timing(
    model, start_steps: int, learn_s: float, wall_s: float, validation_s: float, validation_in_learn_s: float
) -> dict:
    """Wall time and env steps/s of one training segment (validation in the loop counted apart)."""
    steps = int(model.num_timesteps) - start_steps
    return {
        "end_timestep": int(model.num_timesteps),
        "env_steps": steps,
        "learn_wall_s": round(learn_s, 2),
        "validation_wall_s": round(validation_s, 2),
        "wall_s": round(wall_s, 2),
        "env_steps_per_s": round(steps / learn_s, 1) if learn_s > 0 else None,
        "env_steps_per_s_excluding_validation": round(steps / max(learn_s - validation_in_learn_s, 1e-9), 1)
        if steps
        else None,
        "load_average_end": _load_average(),
    }


@contextlib.contextmanager
def _unchecked_distributions():
    """torch's argument checks of its distributions off: they only check (no value changes), and
    cost about 5% of a PPO step, a Categorical built and checked at every decision."""
    from torch.distributions import Distribution

    checked = Distribution._validate_args  # the default, set_default_validate_args' own variable
    Distribution.set_default_validate_args(False)
    try:
        yield
    finally:
        Distribution.set_default_validate_args(checked)


def train(
    run: dict,
    out: Path,
    resume: bool,
    progress_bar: bool = True,
    threads: int = 1,
    vec_env: str = "auto",
    on_validation: Callable[[dict], bool] | None = None,
) -> dict:
    """Train (or resume) the run described by ``run`` in ``out``; returns the final config dict.

    :param threads: torch threads; ``vec_env``: one of :data:`~agents.training.hyperparams.VEC_ENVS`
    :param on_validation: called with each validation's stats; returning False stops training
        there (the hyperparameter search's pruner)
    """
    import torch

    torch.set_num_threads(max(1, threads))
    algo, prefix = run["algo"], run["algo"].replace("-", "_")
    out.mkdir(parents=True, exist_ok=True)
    kind = vec_env_kind(vec_env, run["n_envs"])
    vec_env = make_vec_env(run["env_overrides"], run["n_envs"], kind, bool(run.get("shield")))
    model, config, history, start_steps = (_resume if resume else _fresh)(run, out, vec_env)
    seed = training_seed(run["seed"], start_steps)
    model.set_random_seed(seed)
    vec_env.seed(seed)
    segment = {
        "start_timestep": start_steps,
        "n_envs": run["n_envs"],
        "vec_env": kind,
        "started": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "train_seed": seed,
        "cpus": os.cpu_count(),
        "load_average_start": _load_average(),
    }
    config["segments"].append(segment)
    config["status"] = "running"
    write_json(out / "config.json", config)
    validation, checkpoints = _callbacks(run, out, history, on_validation)
    wall_start = time.perf_counter()
    with _unchecked_distributions():
        if run["timesteps"] > start_steps:
            model.learn(
                total_timesteps=run["timesteps"] - start_steps,
                callback=[checkpoints, validation, EpisodeStatsCallback()],
                reset_num_timesteps=not resume,
                tb_log_name=prefix,
                progress_bar=progress_bar,
            )
        else:
            print(f"Nothing to train: the checkpoint is at {start_steps} >= --timesteps {run['timesteps']}")
        learn_s = time.perf_counter() - wall_start
        in_learn_s = validation.eval_time_s
        _finish(run, out, model, validation, history)
    vec_env.close()
    wall_s = time.perf_counter() - wall_start
    segment.update(_segment_timing(model, start_steps, learn_s, wall_s, validation.eval_time_s, in_learn_s))
    config.update(
        status="done",
        num_timesteps=int(model.num_timesteps),
        best=history.get("best"),
        final_validation=history["evaluations"][-1] if history["evaluations"] else None,
        wall_s_total=round(sum(s.get("wall_s", 0.0) for s in config["segments"]), 2),
    )
    write_json(out / "config.json", config)
    if history["evaluations"]:
        plot_learning_curve(history["evaluations"], out / "learning_curve.png", title=algo)
    print(
        f"Done: {out / 'model.zip'} at {model.num_timesteps} timesteps; {segment['env_steps']} steps in "
        f"{learn_s:.0f} s ({segment['env_steps_per_s']} env steps/s); best validation {history.get('best')}"
    )
    return config


def _callbacks(
    run: dict, out: Path, history: dict, on_validation: Callable[[dict], bool] | None
) -> tuple[ValidationCallback, CheckpointCallback]:
    """The run's validation (with its history so far) and checkpoint callbacks."""
    algo = run["algo"]
    validation = ValidationCallback(
        algo,
        run["env_overrides"],
        out,
        run["eval_freq"],
        run["eval_episodes"],
        history,
        on_validation,
        bool(run.get("shield")),
    )
    checkpoints = CheckpointCallback(
        run["checkpoint_freq"],
        out / "checkpoints",
        algo.replace("-", "_"),
        run["keep_checkpoints"],
        replay_buffer=algo == "dqn",
    )
    return validation, checkpoints


def _finish(run: dict, out: Path, model, validation: ValidationCallback, history: dict) -> None:
    """Final validation (unless one ran at this timestep), checkpoint and model files."""
    validation.model = model
    if run["eval_freq"] > 0 and (
        not history["evaluations"] or history["evaluations"][-1]["timesteps"] != model.num_timesteps
    ):
        validation.num_timesteps = model.num_timesteps
        validation.evaluate()
    prefix = run["algo"].replace("-", "_")
    save_checkpoint(model, out / "checkpoints", prefix, run["algo"] == "dqn", run["keep_checkpoints"])
    atomic_save(model, out / "model.zip")
    if not (out / "best_model.zip").exists():
        shutil.copyfile(out / "model.zip", out / "best_model.zip")


def export_run(out: Path, dst: Path, algo: str) -> None:
    """Write the run's best model (compact), its config (.json) and learning curve (.png) at ``dst``."""
    export_model(out / "best_model.zip", dst, algo)
    config = json.loads((out / "config.json").read_text())
    config["exported_from"] = str(out / "best_model.zip")
    if (out / "evaluations.json").is_file():  # the learning curve, to plot the shipped models together
        config["evaluations"] = json.loads((out / "evaluations.json").read_text())["evaluations"]
    write_json(dst.with_suffix(".json"), config)
    written = [dst.with_suffix(".json").name]
    if (out / "learning_curve.png").is_file():  # none without validations (--eval-freq 0)
        shutil.copyfile(out / "learning_curve.png", dst.with_suffix(".png"))
        written.append(dst.with_suffix(".png").name)
    print(f"Exported {dst} ({dst.stat().st_size / 1024:.0f} kB), {', '.join(written)}")
