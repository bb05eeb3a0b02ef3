"""The declaration of every setting: the env's defaults are its defaults, every bound and choice it
declares is checked with an error naming the key, and the commands offer its choices."""

from __future__ import annotations

import math
import re

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from agents.evaluation import case_study, decision_time, env_throughput
from agents.evaluation import cli as benchmark
from agents.training import cli as training
from hmdp_gym.config import SETTINGS, UNUSED_BASE_KEYS
from hmdp_gym.lane_change_env import LaneChangeEnv
from hmdp_gym.mpc import MPCController
from hmdp_gym.settings import AFTER_GOAL, LOW_LEVELS, MPC_DEFAULTS, MPC_SETTINGS
from hmdp_gym.validation import Setting, finite_number


def _outside(setting: Setting) -> list:
    """Values just outside each bound the setting declares, and a value of the wrong type."""
    values = [
        bound - 1 if name == "at_least" else bound + 1 if name == "at_most" else bound
        for name in ("above", "at_least", "below", "at_most")
        if (bound := getattr(setting, name)) is not None
    ]
    wrong = {float: "1", int: 1.5, bool: 1, str: "none of them"}.get(setting.type)
    return values + ([] if wrong is None else [wrong])


ENV_CASES = [(s.name, value) for s in SETTINGS for value in _outside(s)]
MPC_CASES = [(s.name, value) for s in MPC_SETTINGS for value in _outside(s)]


def test_the_env_config_is_the_declaration_and_highway_envs_keys_that_apply():
    config = LaneChangeEnv.default_config()
    assert set(config) == {s.name for s in SETTINGS}
    assert not set(UNUSED_BASE_KEYS) & set(config)
    for setting in SETTINGS:
        assert config[setting.name] == setting.default, setting.name
    assert config["mpc"] == MPC_DEFAULTS


def test_every_default_passes_its_own_check():
    for setting in SETTINGS:
        setting.validate(setting.default_value(), f"config.{setting.name}")
    assert MPCController().config == MPC_DEFAULTS


@pytest.mark.parametrize(("key", "value"), ENV_CASES, ids=[f"{k}={v!r}" for k, v in ENV_CASES])
def test_every_declared_bound_of_the_env_is_checked_naming_the_key(key, value):
    with pytest.raises(ValueError, match=rf"^config\.{key}: .*got {re.escape(repr(value))}"):
        gym.make(hmdp_gym.ENV_ID, config={"scenario": "paper", key: value})


@pytest.mark.parametrize(("key", "value"), MPC_CASES, ids=[f"{k}={v!r}" for k, v in MPC_CASES])
def test_every_declared_bound_of_the_mpc_is_checked_naming_the_key(key, value):
    with pytest.raises(ValueError, match=rf"^mpc\.{key}: .*got {re.escape(repr(value))}"):
        MPCController({key: value})
    with pytest.raises(ValueError, match=rf"^config\.mpc\.{key}: "):
        gym.make(hmdp_gym.ENV_ID, config={"scenario": "paper", "mpc": {key: value}})


def test_numbers_are_any_finite_real_but_a_bool():
    assert finite_number("x", np.int64(3)) == 3.0 and finite_number("x", np.float32(0.5)) == 0.5
    for bad in (True, np.nan, math.inf, "1", None):
        with pytest.raises(ValueError, match="x: expected a finite number"):
            finite_number("x", bad)
    config = MPCController({"weight_lat": np.int64(3), "horizon": np.int64(4)}).config
    assert type(config["weight_lat"]) is float and type(config["horizon"]) is int


def test_the_env_stores_its_integers_as_ints():
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": "paper", "vehicles_count": np.int64(5)})
    assert type(env.unwrapped.config["vehicles_count"]) is int


@pytest.mark.parametrize(
    "command",
    [benchmark.main, training.main, decision_time.main, case_study.main, env_throughput.main],
    ids=["hmdp-benchmark", "hmdp-train", "decision_time", "case_study", "env_throughput"],
)
def test_the_commands_offer_the_declared_choices(command, capsys):
    with pytest.raises(SystemExit):
        command(["--help"])
    text = capsys.readouterr().out
    assert f"--low-level {{{','.join(LOW_LEVELS)}}}" in text
    if command is benchmark.main:
        assert f"--after-goal {{{','.join(AFTER_GOAL)}}}" in text
