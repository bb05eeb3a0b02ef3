"""Hyperparameters of the RL baselines: the shipped models' defaults and ``--hp KEY=VALUE`` overrides."""

from __future__ import annotations

import copy
import inspect
import json
import math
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


RANGES: dict[str, tuple[type, float | None, float | None, bool]] = {
    # name: (type, lowest, highest, lowest excluded); None: no bound
    "learning_rate": (float, 0.0, None, True),
    "gamma": (float, 0.0, 1.0, False),
    "gae_lambda": (float, 0.0, 1.0, False),
    "clip_range": (float, 0.0, None, True),
    "clip_range_vf": (float, 0.0, None, True),
    "ent_coef": (float, 0.0, None, False),
    "vf_coef": (float, 0.0, None, False),
    "max_grad_norm": (float, 0.0, None, True),
    "target_kl": (float, 0.0, None, True),
    "tau": (float, 0.0, 1.0, True),
    "exploration_fraction": (float, 0.0, 1.0, False),
    "exploration_initial_eps": (float, 0.0, 1.0, False),
    "exploration_final_eps": (float, 0.0, 1.0, False),
    "n_steps": (int, 1, None, False),
    "batch_size": (int, 2, None, False),
    "n_epochs": (int, 1, None, False),
    "buffer_size": (int, 1, None, False),
    "learning_starts": (int, 0, None, False),
    "train_freq": (int, 1, None, False),
    "gradient_steps": (int, -1, None, False),
    "target_update_interval": (int, 1, None, False),
    "stats_window_size": (int, 1, None, False),
    "sde_sample_freq": (int, -1, None, False),
    "normalize_advantage": (bool, None, None, False),
    "use_sde": (bool, None, None, False),
    "optimize_memory_usage": (bool, None, None, False),
    "policy_kwargs": (dict, None, None, False),
}
"""The type and range of every hyperparameter ``--hp`` may set (stable-baselines3's meaning:
rates and coefficients > 0 or >= 0, discounts and fractions in [0, 1], sizes and counts integers
>= 1, ``batch_size`` >= 2 as PPO normalises advantages over a batch; ``gradient_steps`` -1 means
as many as env steps). ``clip_range_vf`` and ``target_kl`` may
also be null (off)."""
NULLABLE = ("clip_range_vf", "target_kl")


def check_hyperparameter(key: str, value: Any) -> Any:
    """``value`` if it has the type and lies in the range of hyperparameter ``key`` (:data:`RANGES`).

    :raises ValueError: naming the key, what it expects and what it got
    """
    if key not in RANGES:
        raise ValueError(f"{key}: cannot be set with --hp (a class or object, not a JSON value)")
    kind, low, high, open_low = RANGES[key]
    if value is None and key in NULLABLE:
        return value
    if kind in (bool, dict):
        if not isinstance(value, kind):
            raise ValueError(
                f"{key}: expected {'true or false' if kind is bool else 'a JSON object'}, got {value!r}"
            )
        return value
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or (kind is int and not isinstance(value, int))
    ):
        expected = "an integer" if kind is int else "a number"
        raise ValueError(f"{key}: expected {expected}, got {value!r}")
    if not math.isfinite(value):
        raise ValueError(f"{key}: expected a finite number, got {value!r}")
    if low is not None and (value <= low if open_low else value < low) or high is not None and value > high:
        bounds = f"{'(' if open_low else '['}{low:g}, {'∞)' if high is None else f'{high:g}]'}"
        raise ValueError(
            f"{key}: expected {'an integer' if kind is int else 'a number'} in {bounds}, got {value!r}"
        )
    return kind(value)


def hyperparams(algo: str, overrides: list[str]) -> dict:
    """The defaults of ``algo`` with ``KEY=VALUE`` overrides (VALUE is JSON, else a string).

    :raises ValueError: a malformed item, an unknown key, or a value of the wrong type or outside
        its range (:func:`check_hyperparameter`), naming it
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
            if isinstance(default, (int, float)) and not isinstance(default, bool) and isinstance(value, str):
                raise ValueError(f"{key}: expected a number like its default {default!r}, got {text!r}")
            hp[key] = check_hyperparameter(key, value)
    return hp
