"""The random traffic settings: the 18 two-lane ones and the 8 multi-lane ones, by name.

:func:`traffic_settings` lists them (the two-lane ones first, in their order of old), and
:func:`random_scenario` draws a seeded scenario of one: two-lane settings from
:mod:`hmdp_gym.scenarios.generators`, multi-lane ones from :mod:`hmdp_gym.scenarios.multilane`.
"""

from __future__ import annotations

import numpy as np

from hmdp_gym.scenarios.generators import describe_two_lane_setting, two_lane_scenario, two_lane_settings
from hmdp_gym.scenarios.multilane import (
    describe_multilane_setting,
    is_multilane_setting,
    multilane_scenario,
    multilane_settings,
)
from hmdp_gym.validation import name_list


def traffic_settings() -> list[str]:
    """Every random traffic setting: the two-lane ones, then the multi-lane ones."""
    return two_lane_settings() + multilane_settings()


def _check(name: object, path: str) -> str:
    if name not in traffic_settings():
        raise ValueError(f"{path}: unknown traffic setting {name!r}; expected one of {traffic_settings()}")
    return name


def describe_setting(name: str) -> str:
    """One line describing a traffic setting."""
    _check(name, "traffic_setting")
    return describe_multilane_setting(name) if is_multilane_setting(name) else describe_two_lane_setting(name)


def validate_settings(value: object, path: str = "traffic_settings") -> list[str]:
    """None (all), one name or a list of names -> list of names; errors name the bad entry."""
    return name_list(value, path, traffic_settings, _check, "a setting name or a non-empty list")


def random_scenario(rng: np.random.Generator, setting: str) -> dict:
    """A seeded scenario of one setting (a schema dict)."""
    _check(setting, "traffic_setting")
    return (
        multilane_scenario(rng, setting) if is_multilane_setting(setting) else two_lane_scenario(rng, setting)
    )
