"""The hyperparameter search of the RL baselines: Optuna, as rl-baselines3-zoo runs it.

A study per algorithm: a TPE sampler proposes the hyperparameters of a trial from
:data:`SEARCH_SPACES` (random for the first ``startup_trials``), the trial trains a model with
:func:`agents.training.trainer.train` for ``timesteps`` env steps, validating every ``eval_freq``
steps on the validation seeds (1 000 000 + i, as every training run), and a median pruner stops a
trial whose validation success rate is below the median of the earlier trials' at the same step.
A trial's value is the mean success rate of its last two validations (one validation of a few
dozen episodes is noisy). Each trial is a training run in ``OUT/trial_NNN/``; the study lives in
``OUT/study.db`` (SQLite), so an interrupted search continues where it stopped when rerun, and
``OUT/search.json`` lists every trial.
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.training.files import write_json
from agents.training.hyperparams import DEFAULT_HYPERPARAMS, RUN_DEFAULTS

NET_ARCHS = {"small": [64, 64], "medium": [256, 256]}
"""``net_arch`` choices of the search, by name (Optuna's categorical values must be plain)."""


def _ppo_space(trial) -> dict[str, Any]:
    """PPO and MaskablePPO: the parameters that moved rl-baselines3-zoo's PPO results most."""
    n_steps = trial.suggest_categorical("n_steps", [128, 256, 512])
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 1e-3, log=True),
        "n_steps": n_steps,
        "batch_size": trial.suggest_categorical("batch_size", [64, 128]),
        "n_epochs": trial.suggest_categorical("n_epochs", [5, 10, 20]),
        "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99]),
        "gae_lambda": trial.suggest_categorical("gae_lambda", [0.9, 0.95, 0.98]),
        "clip_range": trial.suggest_categorical("clip_range", [0.1, 0.2, 0.3]),
        "ent_coef": trial.suggest_float("ent_coef", 1e-4, 3e-2, log=True),
        "policy_kwargs": {"net_arch": NET_ARCHS[trial.suggest_categorical("net_arch", list(NET_ARCHS))]},
    }


def _dqn_space(trial) -> dict[str, Any]:
    """DQN: rl-baselines3-zoo's DQN space, narrowed to what fits a short trial."""
    return {
        "learning_rate": trial.suggest_float("learning_rate", 1e-4, 1e-3, log=True),
        "gamma": trial.suggest_categorical("gamma", [0.95, 0.98, 0.99]),
        "buffer_size": trial.suggest_categorical("buffer_size", [15_000, 50_000, 100_000]),
        "batch_size": trial.suggest_categorical("batch_size", [32, 64, 128]),
        "learning_starts": trial.suggest_categorical("learning_starts", [200, 1000]),
        "train_freq": trial.suggest_categorical("train_freq", [1, 4]),
        "target_update_interval": trial.suggest_categorical("target_update_interval", [50, 250, 1000]),
        "exploration_fraction": trial.suggest_float("exploration_fraction", 0.05, 0.4),
        "exploration_final_eps": trial.suggest_float("exploration_final_eps", 0.01, 0.1),
        "policy_kwargs": {"net_arch": NET_ARCHS[trial.suggest_categorical("net_arch", list(NET_ARCHS))]},
    }


SEARCH_SPACES = {"dqn": _dqn_space, "ppo": _ppo_space, "maskable-ppo": _ppo_space}
"""Per algorithm: the function that samples a trial's hyperparameters (over its defaults)."""


@dataclass(frozen=True)
class SearchBudget:
    """What one study may spend.

    :param trials: finished trials (complete or pruned) to reach
    :param timesteps: env steps of one trial
    :param eval_freq: env steps between validations (the pruner's steps)
    :param eval_episodes: validation episodes
    :param startup_trials: trials sampled at random before TPE takes over, and before pruning starts
    :param n_envs: training envs per trial
    """

    trials: int
    timesteps: int
    eval_freq: int
    eval_episodes: int
    startup_trials: int
    n_envs: int = 1


def trial_run(algo: str, hp: dict, budget: SearchBudget, seed: int, trial: int) -> dict:
    """The training run of one trial, as :func:`agents.training.cli.resolve_run` builds them."""
    run = {
        **RUN_DEFAULTS,
        "algo": algo,
        "timesteps": budget.timesteps,
        "seed": seed,
        "n_envs": budget.n_envs,
        "eval_freq": budget.eval_freq,
        "eval_episodes": budget.eval_episodes,
        "checkpoint_freq": budget.timesteps,
        "keep_checkpoints": 1,
        "env_config": {},
        "search_trial": trial,
    }
    run["hyperparams"] = {**copy.deepcopy(DEFAULT_HYPERPARAMS[algo]), **hp}
    run["env_overrides"] = {"scenario": "random", "traffic_settings": None, "low_level": "mpc"}
    return run


def trial_value(evaluations: list[dict]) -> float:
    """A trial's score: the mean validation success rate of its last two validations."""
    last = [e["success_rate"] for e in evaluations[-2:]]
    return sum(last) / len(last)


def objective(algo: str, budget: SearchBudget, seed: int, out: Path, threads: int):
    """Optuna's objective for ``algo``: train one trial, report each validation, prune."""
    import optuna

    from agents.training.trainer import train

    def run_trial(trial: optuna.Trial) -> float:
        hp = SEARCH_SPACES[algo](trial)
        run = trial_run(algo, hp, budget, seed, trial.number)
        evaluations: list[dict] = []
        pruned = []

        def report(stats: dict) -> bool:
            evaluations.append(stats)
            trial.report(stats["success_rate"], stats["timesteps"])
            if trial.should_prune():
                pruned.append(stats["timesteps"])
            return not pruned

        start = time.perf_counter()
        config = train(run, out / f"trial_{trial.number:03d}", False, False, threads, on_validation=report)
        trial.set_user_attr("wall_s", round(time.perf_counter() - start, 1))
        trial.set_user_attr("env_steps_per_s", config["segments"][-1]["env_steps_per_s"])
        trial.set_user_attr("collision_rate", evaluations[-1]["collision_rate"] if evaluations else None)
        if pruned:
            raise optuna.TrialPruned(f"at {pruned[0]} steps: success {evaluations[-1]['success_rate']:.0%}")
        return trial_value(evaluations)

    return run_trial


def open_study(algo: str, out: Path, seed: int, budget: SearchBudget):
    """The study in ``out/study.db`` (created, or loaded to continue); trials an interruption left
    running are marked failed, so they are run again."""
    import optuna

    out.mkdir(parents=True, exist_ok=True)
    study = optuna.create_study(
        storage=f"sqlite:///{out / 'study.db'}",
        study_name=algo,
        load_if_exists=True,
        direction="maximize",
        sampler=optuna.samplers.TPESampler(n_startup_trials=budget.startup_trials, seed=seed),
        pruner=optuna.pruners.MedianPruner(
            n_startup_trials=budget.startup_trials, n_warmup_steps=budget.timesteps // 3
        ),
    )
    for stale in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        study._storage.set_trial_state_values(stale._trial_id, optuna.trial.TrialState.FAIL)
    return study


def finished(study) -> int:
    """Trials that completed or were pruned."""
    import optuna

    states = (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    return len(study.get_trials(deepcopy=False, states=states))


def summary(study, algo: str, budget: SearchBudget, seed: int) -> dict:
    """``search.json``: the budget, every trial (state, parameters, curve) and the winner."""
    import optuna

    trials = []
    for t in study.get_trials(deepcopy=False):
        trials.append(
            {
                "number": t.number,
                "state": t.state.name,
                "value": t.value,
                "params": t.params,
                "success_by_step": {str(k): v for k, v in sorted(t.intermediate_values.items())},
                **t.user_attrs,
            }
        )
    complete = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
    best = max(complete, key=lambda t: t.value) if complete else None
    return {
        "algo": algo,
        "seed": seed,
        "budget": budget.__dict__,
        "sampler": f"TPESampler(n_startup_trials={budget.startup_trials}, seed={seed})",
        "pruner": f"MedianPruner(n_startup_trials={budget.startup_trials}, n_warmup_steps={budget.timesteps // 3})",
        "value": "mean validation success rate of the trial's last two validations",
        "trials": trials,
        "best": None if best is None else {"number": best.number, "value": best.value, "params": best.params},
    }


def run_search(algo: str, out: Path, budget: SearchBudget, seed: int = 0, threads: int = 1) -> dict:
    """Run (or continue) the study of ``algo`` until ``budget.trials`` trials finished; returns
    and writes ``out/search.json``."""
    import optuna

    if algo not in SEARCH_SPACES:
        raise ValueError(f"algo: no search space for {algo!r}, expected one of {list(SEARCH_SPACES)}")
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = open_study(algo, out, seed, budget)
    run_trial = objective(algo, budget, seed, out, threads)
    while finished(study) < budget.trials:
        study.optimize(run_trial, n_trials=1, catch=())
        write_json(out / "search.json", summary(study, algo, budget, seed))
    result = summary(study, algo, budget, seed)
    write_json(out / "search.json", result)
    return result
