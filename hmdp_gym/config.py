"""The env's configuration: its default keys (highway-env style) and the checks of every value.

Every key is checked when the env is made or reconfigured; a bad key or value raises a
``ValueError`` whose message starts with ``config.<key>``.
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from typing import Any

import numpy as np

from hmdp_gym import frame_panels, hmdp, scenarios
from hmdp_gym.constants import D_SAFE, EMERGENCY_DECELERATION, LANE_WIDTH, T_QLC, VEHICLE_WIDTH
from hmdp_gym.mpc import MPC_DEFAULTS
from hmdp_gym.mpc import validate_config as validate_mpc_config
from hmdp_gym.replay import REPLAY_MODES
from hmdp_gym.scenarios.schema import Scenario, load_scenario_file, parse_scenario
from hmdp_gym.validation import finite_number

SCENARIO_KINDS = ("paper", "random", "nominal", "adversarial")
LOW_LEVELS = ("mpc", "ideal")
AFTER_GOAL = ("idm", "terminate", "agent")
"""What follows the goal: a post-goal window with the ego on IDM, the end, or the agent deciding on."""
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
MERGED_KEYS = ("costs", "mpc")
"""Keys whose dict value is merged into the current one rather than replacing it."""


def env_defaults() -> dict:
    """The env's own keys and their defaults (highway-env's viewer keys come from its base class)."""
    return {
        "scenario": "random",  # "paper" | "random" | "nominal" | "adversarial" | path to JSON | schema dict
        "traffic_settings": None,  # random scenarios: None (all 18), a name or a list of names
        "adversarial_kinds": None,  # adversarial scenarios: None (all 3), a kind or a list of kinds
        "duration": None,  # episode length [s]; None takes the scenario's
        "low_level": "mpc",  # "mpc" (the paper's MPC path planner) | "ideal" (exact reference)
        "simulation_frequency": 10,  # low-level rate 1 / T_l [Hz]
        "policy_frequency": 2.5,  # decision rate 1 / T_h [Hz]
        "lane_width": LANE_WIDTH,  # [m]
        "vehicle_width": VEHICLE_WIDTH,  # [m]
        "t_qlc": T_QLC,  # duration of a full lane change [s]
        "de": hmdp.DE,  # Braking acceleration [m/s²]
        "ac": hmdp.AC,  # Acceleration acceleration [m/s²]
        "emergency_deceleration": EMERGENCY_DECELERATION,  # hardest braking, when needed [m/s²]
        "emergency_braking": True,  # Braking stops in time, any mode brakes at the limit as a last resort
        "d_safe": D_SAFE,  # safety distance, bumper to bumper [m] (read by planners)
        "costs": dict(hmdp.DEFAULT_COSTS),  # J per mode; c0 is Cruise before the goal
        "collision_reward": -100.0,  # added to the reward on collision
        "after_goal": "idm",  # at the goal: "idm" (window, then end) | "terminate" | "agent" (to duration)
        "after_goal_duration": 5.0,  # length of the post-goal window of after_goal="idm" [s]
        "replay": "reactive",  # recorded vehicles: "reactive" (IDM once the ego cuts in) | "log"
        "vehicles_count": 8,  # K nearest vehicles in the observation
        "perception_distance": 200.0,  # vehicles farther than this are not observed [m]
        "record_low_level": False,  # add info["low_level"]: every T_l step of the decision period
        "mpc": dict(MPC_DEFAULTS),  # low-level MPC settings, see hmdp_gym.mpc
        "screen_width": 900,  # [px]
        "screen_height": 240,  # the whole frame: header, road view, overview, legend [px]
        "scaling": 5.0,  # road view [px/m]
        "render_speed": 1.0,  # render_mode="human": simulated seconds per second (0: as fast as drawn)
    }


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


def validate_config(config: dict) -> None:
    """Check every key of an env config; a bad value raises ValueError naming ``config.<key>``.

    Normalises in place: ``vehicles_count`` to an int, ``costs`` and ``mpc`` to their full dicts.
    """

    def number(key: str, positive: bool = False, nonnegative: bool = False) -> float:
        return finite_number(
            f"config.{key}",
            config[key],
            above=0.0 if positive else None,
            at_least=0.0 if nonnegative else None,
        )

    for key in (
        "simulation_frequency",
        "policy_frequency",
        "lane_width",
        "vehicle_width",
        "t_qlc",
        "perception_distance",
        "after_goal_duration",
    ):
        number(key, positive=True)
    number("d_safe", nonnegative=True)
    number("collision_reward")
    if number("de") >= 0:
        raise ValueError(f"config.de: Braking must decelerate (< 0), got {config['de']!r}")
    if number("emergency_deceleration") > config["de"]:
        raise ValueError(
            f"config.emergency_deceleration: must be <= de ({config['de']!r}), got {config['emergency_deceleration']!r}"
        )
    if number("ac") <= 0:
        raise ValueError(f"config.ac: Acceleration must accelerate (> 0), got {config['ac']!r}")
    if config["duration"] is not None:
        number("duration", positive=True)
    ratio = config["simulation_frequency"] / config["policy_frequency"]
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ValueError(
            f"config.policy_frequency: simulation_frequency / policy_frequency must be a whole number, got {ratio!r}"
        )
    if config["vehicle_width"] >= config["lane_width"]:
        raise ValueError(
            f"config.vehicle_width: must be narrower than the lane ({config['lane_width']} m), got {config['vehicle_width']!r}"
        )
    if config["low_level"] not in LOW_LEVELS:
        raise ValueError(f"config.low_level: expected one of {list(LOW_LEVELS)}, got {config['low_level']!r}")
    k = config["vehicles_count"]
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1:
        raise ValueError(f"config.vehicles_count: expected an integer >= 1, got {k!r}")
    config["vehicles_count"] = int(k)
    if config["after_goal"] not in AFTER_GOAL:
        raise ValueError(
            f"config.after_goal: expected one of {list(AFTER_GOAL)}, got {config['after_goal']!r}"
        )
    if config["replay"] not in REPLAY_MODES:
        raise ValueError(f"config.replay: expected one of {list(REPLAY_MODES)}, got {config['replay']!r}")
    for key in ("record_low_level", "emergency_braking"):
        if not isinstance(config[key], bool):
            raise ValueError(f"config.{key}: expected true or false, got {config[key]!r}")
    config["costs"] = (
        hmdp.validate_costs(config["costs"])
        if isinstance(config["costs"], dict)
        else _bad("costs", config["costs"])
    )
    if not isinstance(config["mpc"], dict):
        _bad("mpc", config["mpc"])
    config["mpc"] = validate_mpc_config(config["mpc"])
    if abs(config["mpc"]["dt"] * config["simulation_frequency"] - 1.0) > 1e-9:
        raise ValueError(
            f"config.mpc.dt: the MPC plans on the simulation step 1 / simulation_frequency = "
            f"{1.0 / config['simulation_frequency']!r} s, got {config['mpc']['dt']!r}"
        )
    scenarios.validate_settings(config["traffic_settings"], "config.traffic_settings")
    scenarios.validate_kinds(config["adversarial_kinds"], "config.adversarial_kinds")
    _validate_render_config(config)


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


def _validate_render_config(config: dict) -> None:
    """Check the highway-env viewer keys; the error names ``config.<key>``."""
    smallest = {"screen_width": frame_panels.MIN_WIDTH, "screen_height": frame_panels.MIN_HEIGHT}
    for key, low in smallest.items():
        value = config[key]
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise ValueError(
                f"config.{key}: expected an integer number of pixels >= {low} (the frame's road view and "
                f"panels), got {value!r}"
            )
    speed = config["render_speed"]
    if (
        isinstance(speed, bool)
        or not isinstance(speed, (int, float))
        or not math.isfinite(speed)
        or speed < 0
    ):
        raise ValueError(f"config.render_speed: expected a finite number >= 0 (1: real time), got {speed!r}")
    scaling = config["scaling"]
    if (
        isinstance(scaling, bool)
        or not isinstance(scaling, (int, float))
        or not math.isfinite(scaling)
        or scaling <= 0
    ):
        raise ValueError(f"config.scaling: expected a finite number of pixels per metre > 0, got {scaling!r}")
    centering = config["centering_position"]
    if (
        not isinstance(centering, (list, tuple))
        or len(centering) != 2
        or any(
            isinstance(c, bool) or not isinstance(c, (int, float)) or not math.isfinite(c) for c in centering
        )
    ):
        raise ValueError(f"config.centering_position: expected two finite numbers, got {centering!r}")
    for key in ("show_trajectories", "render_agent", "manual_control"):
        if not isinstance(config[key], bool):
            raise ValueError(f"config.{key}: expected true or false, got {config[key]!r}")
    if config["offscreen_rendering"] is not None and not isinstance(config["offscreen_rendering"], bool):
        raise ValueError(
            f"config.offscreen_rendering: expected null, true or false, got {config['offscreen_rendering']!r}"
        )


def _bad(key: str, value: Any) -> None:
    raise ValueError(f"config.{key}: expected a dict, got {value!r}")
