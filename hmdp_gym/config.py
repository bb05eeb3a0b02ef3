"""The env's configuration: its keys and defaults (highway-env style) and the check of every value.

The keys are declared in :mod:`hmdp_gym.settings`. Every key is checked when the env is made or
reconfigured; a bad key or value raises a ``ValueError`` whose message starts with
``config.<key>``.
"""

from __future__ import annotations

import copy
from pathlib import Path
from typing import Any

from hmdp_gym import scenarios
from hmdp_gym.scenarios.schema import Scenario, load_scenario_file, parse_scenario
from hmdp_gym.settings import ENV_SETTINGS, SCENARIO_KINDS, VIEWER_SETTINGS
from hmdp_gym.validation import check_all, defaults

REPLACED_KEYS = {
    "terminate_on_goal": 'replaced by config.after_goal: "terminate" (terminate_on_goal=True), '
    '"agent" (False) or "idm" (the default: a post-goal window, then the end)',
    "real_time_rendering": "replaced by config.render_speed: human rendering runs in real time by "
    "default (render_speed=1), render_speed=4 plays four times as fast, 0 as fast as frames are drawn",
}
"""Keys that no longer exist, and what to pass instead."""
UNUSED_BASE_KEYS = (
    "observation",
    "action",
    "other_vehicles_type",
    "neighbour_vehicles_connected_lanes",
    "real_time_rendering",
)
"""highway-env's base keys that do not apply here: the observation, action and traffic are our own."""
SETTINGS = ENV_SETTINGS + VIEWER_SETTINGS
"""Every key of the env's config."""
MERGED_KEYS = tuple(setting.name for setting in SETTINGS if setting.type is dict)
"""Keys whose dict value is merged into the current one rather than replacing it."""


def env_defaults() -> dict:
    """The env's keys and their defaults, in declaration order."""
    return defaults(SETTINGS)


def merge_config(current: dict, updates: dict) -> dict:
    """``current`` updated with ``updates`` (a new dict); an unknown key raises naming it."""
    if not isinstance(updates, dict):
        raise ValueError(f"config: expected a dict, got {type(updates).__name__}")
    merged = copy.deepcopy(current)
    for key, value in updates.items():
        if key in REPLACED_KEYS:
            raise ValueError(f"config.{key}: {REPLACED_KEYS[key]}; got {key}={value!r}")
        if key not in merged:
            raise ValueError(f"config.{key}: unknown config key, expected one of {sorted(merged)}")
        if key in MERGED_KEYS and isinstance(value, dict):
            merged[key] = {**merged[key], **value}
        else:
            merged[key] = value
    frequency = updates.get("simulation_frequency")
    mpc_dt_given = isinstance(updates.get("mpc"), dict) and "dt" in updates["mpc"]
    if frequency is not None and not mpc_dt_given and isinstance(merged["mpc"], dict):
        # The MPC plans on the simulation step T_l: follow a new simulation_frequency.
        if isinstance(frequency, (int, float)) and not isinstance(frequency, bool) and frequency > 0:
            merged["mpc"] = {**merged["mpc"], "dt": 1.0 / frequency}
    return merged


def validate_config(config: dict) -> Scenario | None:
    """Check every key of an env config; a bad value raises ValueError naming ``config.<key>``.

    Normalises in place: integers to ints, ``costs`` and ``mpc`` to their full dicts. Returns the
    scenario ``config["scenario"]`` fixes (None for a kind drawn per episode).
    """
    config.update(check_all(SETTINGS, config, "config"))
    if config["emergency_deceleration"] > config["de"]:
        raise ValueError(
            f"config.emergency_deceleration: must be <= de ({config['de']!r}), got {config['emergency_deceleration']!r}"
        )
    ratio = config["simulation_frequency"] / config["policy_frequency"]
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ValueError(
            f"config.policy_frequency: simulation_frequency / policy_frequency must be a whole number, got {ratio!r}"
        )
    if config["vehicle_width"] >= config["lane_width"]:
        raise ValueError(
            f"config.vehicle_width: must be narrower than the lane ({config['lane_width']} m), got {config['vehicle_width']!r}"
        )
    if abs(config["mpc"]["dt"] * config["simulation_frequency"] - 1.0) > 1e-9:
        raise ValueError(
            f"config.mpc.dt: the MPC plans on the simulation step 1 / simulation_frequency = "
            f"{1.0 / config['simulation_frequency']!r} s, got {config['mpc']['dt']!r}"
        )
    return parse_scenario_config(config["scenario"])


def parse_scenario_config(value: Any) -> Scenario | None:
    """``config["scenario"]`` -> the fixed Scenario it names, or None for a generated kind."""
    if isinstance(value, dict):
        return parse_scenario(value, path="config.scenario")
    if isinstance(value, Path):
        return load_scenario_file(value)
    if isinstance(value, str):
        if value == "paper":
            return parse_scenario(scenarios.paper_scenario(), name="paper")
        if value in SCENARIO_KINDS:
            return None
        if value.endswith(".json") or Path(value).exists():
            return load_scenario_file(value)
    raise ValueError(
        f"config.scenario: unknown scenario {value!r}; expected one of {list(SCENARIO_KINDS)}, "
        "a path to a JSON file or a scenario dict"
    )
