"""Hyperparameters of the RL baselines: the shipped models' defaults and ``--hp KEY=VALUE`` overrides."""

from __future__ import annotations

import copy
import inspect
import json
from typing import Any

from agents.rl.loading import algo_class

# Hyperparameters of the shipped models: the winners of the Optuna search (hmdp-search, the manual's
# RL page, "Hyperparameters and how they were found"), rounded to two significant digits; gradient_steps was not searched.
DEFAULT_HYPERPARAMS: dict[str, dict[str, Any]] = {
    "dqn": {
        "learning_rate": 8.1e-4,
        "buffer_size": 100_000,
        "learning_starts": 200,
        "batch_size": 128,
        "gamma": 0.99,
        "train_freq": 1,
        "gradient_steps": 1,
        "target_update_interval": 50,
        "exploration_fraction": 0.13,
        "exploration_final_eps": 0.066,
        "policy_kwargs": {"net_arch": [256, 256]},
    },
    "ppo": {
        "learning_rate": 6.6e-4,
        "n_steps": 512,
        "batch_size": 128,
        "n_epochs": 10,
        "gamma": 0.95,
        "gae_lambda": 0.95,
        "clip_range": 0.3,
        "ent_coef": 1.1e-3,
        "policy_kwargs": {"net_arch": [256, 256]},
    },
    "maskable-ppo": {
        "learning_rate": 3.5e-4,
        "n_steps": 256,
        "batch_size": 128,
        "n_epochs": 20,
        "gamma": 0.98,
        "gae_lambda": 0.95,
        "clip_range": 0.3,
        "ent_coef": 8.5e-3,
        "policy_kwargs": {"net_arch": [256, 256]},
    },
}

VEC_ENVS = ("auto", "subproc", "dummy")
"""How the training envs run (``--vec-env``): ``subproc`` a process each (SubprocVecEnv), ``dummy``
in the learner's process one after the other (DummyVecEnv), ``auto`` a process each only when
there is a core for each and one for the learner. Throughput only: the envs' outputs, and so the
weights, are the same either way."""

RUN_DEFAULTS = {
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
    "shield": False,
}


NOT_HYPERPARAMETERS = (
    "self",
    "policy",
    "env",
    "seed",
    "device",
    "tensorboard_log",
    "verbose",
    "_init_setup_model",
)
"""Constructor arguments of the algorithms that the trainer sets itself."""


def hyperparams(algo: str, overrides: list[str]) -> dict:
    """The defaults of ``algo`` with ``KEY=VALUE`` overrides (VALUE is JSON, else a string).

    :raises ValueError: a malformed item or an unknown key, naming it
    """
    hp = copy.deepcopy(DEFAULT_HYPERPARAMS[algo])
    parameters = inspect.signature(algo_class(algo).__init__).parameters
    allowed = set(parameters) - set(NOT_HYPERPARAMETERS)
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ValueError(f"expected KEY=VALUE, got {item!r}")
        try:
            value: Any = json.loads(text)
        except json.JSONDecodeError:
            value = text
        if key == "net_arch":
            if not (isinstance(value, list) and all(isinstance(v, int) and v > 0 for v in value)):
                raise ValueError(f"net_arch: expected a list of positive layer sizes, got {text!r}")
            hp.setdefault("policy_kwargs", {})["net_arch"] = value
        elif key not in allowed:
            raise ValueError(f"{key!r} is not a {algo} hyperparameter; expected one of {sorted(allowed)}")
        else:
            default = hp.get(key, parameters[key].default)
            if _is_number(default) and isinstance(value, str):  # not JSON: a word where a number goes
                raise ValueError(f"{key}: expected a number like its default {default!r}, got {text!r}")
            hp[key] = value
    return hp


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)
