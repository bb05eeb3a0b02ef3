"""``hmdp-lane-change-v0``: the paper's lane change with its five high-level modes as actions.

One env step is one high-level decision (T_h = 0.4 s at the default 2.5 Hz policy frequency): the
agent requests a mode, the HMDP transition function decides whether the request is allowed (the
mode is kept otherwise, ``info["invalid_action"]``), and the low-level controller executes the
mode for 4 simulation steps of T_l = 0.1 s. What follows the goal is ``config["after_goal"]``'s:
by default a post-goal window inside the goal's step (:mod:`hmdp_gym.after_goal`). The manual's
Environment page lists every config key.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv

from hmdp_gym import hmdp, observation, scenarios
from hmdp_gym.after_goal import EgoFollower
from hmdp_gym.config import (
    UNUSED_BASE_KEYS,
    env_defaults,
    merge_config,
    parse_scenario_config,
    validate_config,
)
from hmdp_gym.constants import VEHICLE_LENGTH
from hmdp_gym.ego import ModeReference
from hmdp_gym.hmdp import Mode
from hmdp_gym.lateral import manoeuvre_time
from hmdp_gym.low_level import LowLevel
from hmdp_gym.metrics import EpisodeMetrics
from hmdp_gym.mpc import MPCController
from hmdp_gym.rendering import Renderer, Snapshot
from hmdp_gym.scenarios.schema import Scenario, parse_scenario
from hmdp_gym.scenarios.vehicle_schema import LANE_NAMES
from hmdp_gym.surroundings import Surroundings
from hmdp_gym.traffic import Traffic

LowLevelCallback = Callable[["LaneChangeEnv"], None]


class LaneChangeEnv(LowLevel, AbstractEnv):
    """Two-lane road, an obstacle ahead, a lane change to make among moving traffic.

    Action space: ``Discrete(5)``, the mode requested next (0 Cruise, 1 Braking, 2 QLC,
    3 Acceleration, 4 Return). Observation: see :mod:`hmdp_gym.observation`.
    """

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 10}

    @classmethod
    def default_config(cls) -> dict:
        config = super().default_config()
        for key in UNUSED_BASE_KEYS:
            del config[key]
        config.update(env_defaults())
        return config

    def __init__(self, config: dict | None = None, render_mode: str | None = None) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode: expected one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        self._scenario_fixed: Scenario | None = None
        self.scenario: Scenario | None = None
        self.traffic_setting: str | None = None
        self._renderer = None
        self._low_level_callback: LowLevelCallback | None = None
        super().__init__(config, render_mode)

    # ----------------------------------------------------------------- configuration
    def configure(self, config: dict | None) -> None:
        """Merge ``config`` into the current one; every key and value is checked first."""
        merged = merge_config(self.config, config) if config else self.config
        validate_config(merged)
        self._scenario_fixed = parse_scenario_config(merged["scenario"])
        self.config = merged
        if self.config["offscreen_rendering"] is None:
            self.config["offscreen_rendering"] = self.render_mode != "human"

    def define_spaces(self) -> None:
        size = observation.observation_size(self.config["vehicles_count"])
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(size,), dtype=np.float64)
        self.action_space = spaces.Discrete(hmdp.N_MODES)

    # ----------------------------------------------------------------- properties
    @property
    def dt(self) -> float:
        """Low-level step T_l [s]."""
        return 1.0 / self.config["simulation_frequency"]

    @property
    def decision_period(self) -> float:
        """High-level step T_h [s]."""
        return 1.0 / self.config["policy_frequency"]

    @property
    def episode_duration(self) -> float:
        return float(self.config["duration"] or self.scenario.duration)

    # ----------------------------------------------------------------- episode
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        gym.Env.reset(self, seed=seed)
        if options and "config" in options:
            self.configure(options["config"])
        self.define_spaces()
        self.scenario = self._draw_scenario()
        self.time = 0.0
        self.steps = 0
        self.ended: str | None = None  # how the episode ended, e.g. "terminated: a collision"; None while on
        cfg = self.config
        self.reference = ModeReference(cfg["lane_width"], cfg["t_qlc"], cfg["de"], cfg["ac"])
        self.mode = Mode.CRUISE
        self.ego_state = np.array([self.scenario.ego_x, 0.0, 0.0, self.scenario.ego_speed])
        self.ego_acceleration = 0.0
        self.ref_speed = self.scenario.ego_speed
        self.traffic = Traffic(self.scenario, cfg["replay"])
        self._lane_lat = self.traffic.lane * cfg["lane_width"]  # lanes never change [m]
        self._surroundings: Surroundings | None = None
        self._mask_key: tuple | None = None  # (time, mode, lane, manoeuvre) of the cached action mask
        self.crashed = False
        self._last_hit: int | None = None
        self.goal_reached = False
        self.follower: EgoFollower | None = None  # the ego's driver in the post-goal window
        self.controller = self._controller() if cfg["low_level"] == "mpc" else None
        self.metrics = EpisodeMetrics(cfg["lane_width"], VEHICLE_LENGTH, cfg["vehicle_width"], self.dt)
        self._window_end = self.scenario.duration if self.scenario.recorded else math.inf  # [s]
        if self._renderer is not None:
            self._renderer.reset()
        obs = self._observe()
        info = self._info(hmdp_action=None, invalid=False)
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _controller(self) -> MPCController:
        """The MPC controller, set up once per config and reset (warm start cleared) per episode."""
        cached = getattr(self, "_mpc_cache", None)
        settings = {**self.config["mpc"], "dt": self.dt}  # the MPC steps at T_l, always
        if cached is None or cached[0] != settings:
            cached = (settings, MPCController(settings))
            self._mpc_cache = cached
        cached[1].reset()
        return cached[1]

    def _draw_scenario(self) -> Scenario:
        if self._scenario_fixed is not None:
            self.traffic_setting = None
            return self._scenario_fixed
        kind = self.config["scenario"]
        if kind == "nominal":
            self.traffic_setting = None
            return parse_scenario(scenarios.nominal_scenario(self.np_random), name="nominal")
        if kind == "adversarial":
            kinds = scenarios.validate_kinds(self.config["adversarial_kinds"])
            self.traffic_setting = kinds[int(self.np_random.integers(len(kinds)))]
            return parse_scenario(scenarios.adversarial_scenario(self.traffic_setting, self.np_random))
        settings = scenarios.validate_settings(self.config["traffic_settings"])
        self.traffic_setting = settings[int(self.np_random.integers(len(settings)))]
        data = scenarios.random_scenario(self.np_random, self.traffic_setting)
        return parse_scenario(data, name=self.traffic_setting)

    def action_masks(self) -> np.ndarray:
        """Boolean mask of the modes f allows next (sb3-contrib's MaskablePPO convention)."""
        reference = self.reference
        key = (self.time, self.mode, reference.lane, reference.manoeuvre)
        if self._mask_key != key:  # asked for 2-3 times per decision at the same instant
            lateral_complete, at_target = (
                reference.lateral_complete(self.time),
                reference.at_target(self.time),
            )
            self._mask = hmdp.allowed_modes(self.mode, lateral_complete=lateral_complete, at_target=at_target)
            self._mask_key = (self.time, self.mode, reference.lane, reference.manoeuvre)
        return self._mask.copy()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.scenario is None:
            raise RuntimeError("call reset() before step()")
        if self.ended is not None:
            raise RuntimeError(
                f"step: the episode ended at t = {self.time:.1f} s ({self.ended}); call reset() before stepping again"
            )
        requested = hmdp.as_mode(action)
        mask = self.action_masks()
        invalid = not mask[requested]
        previous = self.mode
        if not invalid and requested != self.mode:
            self.reference.start(requested, self.time)
            self.ref_speed = float(self.ego_state[3])
            self.mode = requested
        hmdp_action = hmdp.action_for(previous, self.mode)
        frames = int(round(self.config["simulation_frequency"] / self.config["policy_frequency"]))
        self._trace: list[dict] = []
        for _ in range(frames):
            self._low_level_step()
            if self.crashed:
                break
        self.steps += 1
        at_target = self.reference.at_target(self.time)
        at_goal = hmdp.is_goal(self.mode, at_target)
        cost = hmdp.mode_cost(self.mode, at_goal, self.config["costs"])
        self.metrics.update_decision(cost, hmdp_action == hmdp.Action.ABANDON)
        if at_goal and not self.crashed and not self.goal_reached:
            self.goal_reached = True
            self.metrics.record_goal(self.time)
            if self.config["after_goal"] == "idm":
                self._post_goal_window()
        reward = -cost + (self.config["collision_reward"] if self.crashed else 0.0)
        terminated = self._is_terminated()
        truncated = not terminated and self.time >= self.episode_duration - 1e-9
        obs = self._observe()
        info = self._info(hmdp_action=hmdp_action, invalid=invalid)
        if self.config["record_low_level"]:
            info["low_level"] = self._trace
        if terminated or truncated:
            info["metrics"] = self.metrics.summary()
            self.ended = (
                "truncated: its duration is over"
                if truncated
                else "terminated: a collision"
                if self.crashed
                else "terminated: the goal was reached"
            )
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(terminated), bool(truncated), info

    # ----------------------------------------------------------------- low-level hooks
    def set_low_level_callback(self, callback: LowLevelCallback | None) -> None:
        """Call ``callback(env)`` after every low-level step (T_l) from now on; None removes it.

        The callback sees the env after the step, as :meth:`snapshot` and :meth:`render` show it
        (a video frame every T_l, say); it must not change the env.
        """
        if callback is not None and not callable(callback):
            raise ValueError(f"callback: expected a callable or None, got {callback!r}")
        self._low_level_callback = callback

    # ----------------------------------------------------------------- observation / info
    def _manoeuvre_features(self) -> tuple[float, float, float]:
        m = self.reference.manoeuvre
        if m is None or self.mode not in (Mode.QLC, Mode.RETURN):
            return (0.0, 0.0, 0.0)
        return (min(manoeuvre_time(self.time, m.start_time), m.duration), m.duration, m.start_lat)

    def _observe(self) -> np.ndarray:
        view = self._view()
        return observation.encode(
            self.ego_state,
            self.mode,
            self._manoeuvre_features(),
            self.reference.lane,
            self.ego_acceleration,
            view.table,
            view.length,
            self.config["vehicles_count"],
            self.config["perception_distance"],
        )

    def _info(self, hmdp_action: hmdp.Action | None, invalid: bool) -> dict:
        lane_w = self.config["lane_width"]
        gaps = self._view().gaps(float(self.ego_state[0]))
        return {
            "mode": self.mode.label,
            "hmdp_action": None if hmdp_action is None else hmdp_action.label,
            "invalid_action": invalid,
            "action_mask": self.action_masks(),
            "crashed": self.crashed,
            "success": self.goal_reached and not self.crashed,
            "time": round(self.time, 10),
            "ego": {
                "x": float(self.ego_state[0]),
                "y": float(self.ego_state[1]),
                "speed": float(self.ego_state[3]),
                "lane": LANE_NAMES[int(self.ego_state[1] > 0.5 * lane_w)],
            },
            "gaps": gaps,
            "scenario": self.scenario.name,
            "traffic_setting": self.traffic_setting,
        }

    def _reward(self, action: int) -> float:  # AbstractEnv's hook; the reward is computed in step
        raise NotImplementedError

    def _is_terminated(self) -> bool:
        return self.crashed or (self.goal_reached and self.config["after_goal"] != "agent")

    def _is_truncated(self) -> bool:
        return self.time >= self.episode_duration - 1e-9

    # ----------------------------------------------------------------- rendering
    def snapshot(self) -> Snapshot:
        """The state of this instant as a frame shows it (a copy: later steps do not change it)."""
        traffic, active = self.traffic, self.traffic.active
        crashed = traffic.crashed.copy()
        if self.crashed and self._last_hit is not None:
            crashed[self._last_hit] = True
        return Snapshot(
            time=self.time,
            mode=self.mode.label,
            ego=tuple(float(v) for v in self.ego_state),
            ego_crashed=self.crashed,
            goal_reached=self.goal_reached,
            after_goal=self.follower is not None,
            names=tuple(traffic.names[i] for i in active.tolist()),
            x=traffic.x[active],
            lane=traffic.lane[active],
            speed=traffic.speed[active],
            length=traffic.length[active],
            width=traffic.width[active],
            crashed=crashed[active],
            gaps=self._view().gaps(float(self.ego_state[0])),
            lane_width=self.config["lane_width"],
            vehicle_width=self.config["vehicle_width"],
        )

    def render(self) -> np.ndarray | None:
        """Draw the road through highway-env's viewer, with the mode and time on the frame."""
        if self.render_mode is None:
            gym.logger.warn('render() called without a render_mode; use render_mode="rgb_array" or "human"')
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.config, self.render_mode)
        return self._renderer.draw(self.snapshot())

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()
