"""``hmdp-lane-change-v0``: the paper's lane change with its five high-level modes as actions.

One env step is one high-level decision (T_h = 0.4 s at the default 2.5 Hz policy frequency): the
agent requests a mode, the HMDP transition function decides whether the request is allowed (the
mode is kept otherwise, ``info["invalid_action"]``), and the low-level controller executes the
mode for 4 simulation steps of T_l = 0.1 s. What follows the goal is ``config["after_goal"]``'s:
by default a post-goal window inside the goal's step (:mod:`hmdp_gym.after_goal`). The manual's
Environment page lists every config key.
"""

from __future__ import annotations

from collections.abc import Callable

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from highway_env.envs.common.abstract import AbstractEnv
from highway_env.road.road import Road
from highway_env.vehicle.kinematics import Vehicle

from hmdp_gym import hmdp, observation, scenarios
from hmdp_gym.config import UNUSED_BASE_KEYS, env_defaults, merge_config, validate_config
from hmdp_gym.hmdp import Mode
from hmdp_gym.lateral import manoeuvre_time
from hmdp_gym.mpc import MPCController
from hmdp_gym.rendering import Renderer
from hmdp_gym.road import RoadScene
from hmdp_gym.scenarios.schema import Scenario, parse_scenario
from hmdp_gym.snapshot import Snapshot
from hmdp_gym.world import World

LowLevelCallback = Callable[["LaneChangeEnv"], None]


class LaneChangeEnv(AbstractEnv):
    """A straight road of 2 to 5 lanes, an obstacle ahead, a lane change to make among moving traffic.

    Action space: ``Discrete(5)``, the mode requested next (0 Cruise, 1 Braking, 2 QLC,
    3 Acceleration, 4 Return). Observation: see :mod:`hmdp_gym.observation`.

    The simulated state is :attr:`world` (:class:`~hmdp_gym.world.World`), made anew by every
    reset; :attr:`road` and :attr:`vehicle` show it as highway-env's objects.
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
        self.world: World | None = None
        self._road_scene: RoadScene | None = None
        self._renderer = None
        self._low_level_callback: LowLevelCallback | None = None
        super().__init__(config, render_mode)

    # ----------------------------------------------------------------- configuration
    def configure(self, config: dict | None) -> None:
        """Merge ``config`` into the current one; every key and value is checked first."""
        merged = merge_config(self.config, config) if config else self.config
        self._scenario_fixed = validate_config(merged)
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

    @property
    def road(self) -> Road | None:
        """highway-env's ``Road`` of the scenario's lanes and the vehicles as they are now
        (:mod:`hmdp_gym.road`; a copy of the world, synced when read); None before a reset."""
        if self.world is None:
            return None
        return self._scene().sync(self.world.snapshot())

    @road.setter
    def road(self, value: None) -> None:
        # AbstractEnv.__init__ clears the road before the first reset; the world makes it after.
        if value is not None:
            raise AttributeError("road: the env's road mirrors its world; it cannot be replaced")

    @property
    def vehicle(self) -> Vehicle | None:
        """The ego as a highway-env ``Vehicle`` of :attr:`road`, as it is now; None before a reset."""
        return None if self.road is None else self._scene().ego

    # ----------------------------------------------------------------- episode
    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        gym.Env.reset(self, seed=seed)
        if options and "config" in options:
            self.configure(options["config"])
        self.define_spaces()
        self.scenario = self._draw_scenario()
        self.time = 0.0  # highway-env's: the time of the last decision [s] (the clock is world.time)
        self.steps = 0
        self.ended: str | None = None  # how the episode ended, e.g. "terminated: a collision"; None while on
        controller = self._controller() if self.config["low_level"] == "mpc" else None
        self.world = World(self.scenario, self.config, controller)
        self._hook_observer()
        self._road_scene = None  # made when the road is first read or drawn
        self._trace: list[dict] = []  # info["low_level"] of the step running
        self._mask_key: tuple | None = None  # (time, mode, lane, manoeuvre) of the cached action mask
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
        time, ego = self.world.time, self.world.ego
        reference = ego.reference
        key = (time, ego.mode, reference.lane, reference.manoeuvre)
        if self._mask_key != key:  # asked for 2-3 times per decision at the same instant
            lateral_complete, at_target = reference.lateral_complete(time), reference.at_target(time)
            self._mask = hmdp.allowed_modes(ego.mode, lateral_complete=lateral_complete, at_target=at_target)
            self._mask_key = (time, ego.mode, reference.lane, reference.manoeuvre)
        return self._mask.copy()

    def step(self, action: int) -> tuple[np.ndarray, float, bool, bool, dict]:
        if self.scenario is None:
            raise RuntimeError("call reset() before step()")
        world, cfg = self.world, self.config
        if self.ended is not None:
            raise RuntimeError(
                f"step: the episode ended at t = {world.time:.1f} s ({self.ended}); call reset() before stepping again"
            )
        requested = hmdp.as_mode(action)
        invalid = not self.action_masks()[requested]
        previous = world.ego.mode
        if not invalid and requested != previous:
            world.ego.switch(requested, world.time)
        mode = world.ego.mode
        hmdp_action = hmdp.action_for(previous, mode)
        self._trace = []
        for _ in range(int(round(cfg["simulation_frequency"] / cfg["policy_frequency"]))):
            world.step()
            if world.crashed:
                break
        self.steps += 1
        at_goal = hmdp.is_goal(mode, world.ego.reference.at_target(world.time))
        cost = hmdp.mode_cost(mode, at_goal, cfg["costs"])
        world.metrics.update_decision(cost, hmdp_action == hmdp.Action.ABANDON)
        if at_goal and not world.crashed and not world.goal_reached:
            world.reach_goal()
            if cfg["after_goal"] == "idm":
                world.post_goal_window()
        self.time = world.time
        reward = -cost + (cfg["collision_reward"] if world.crashed else 0.0)
        terminated = self._is_terminated()
        truncated = not terminated and self._is_truncated()
        obs = self._observe()
        info = self._info(hmdp_action=hmdp_action, invalid=invalid)
        if cfg["record_low_level"]:
            info["low_level"] = self._trace
        if terminated or truncated:
            info["metrics"] = world.metrics.summary()
            self.ended = (
                "truncated: its duration is over"
                if truncated
                else "terminated: a collision"
                if world.crashed
                else "terminated: the goal was reached"
            )
        if self.render_mode == "human":
            self.render()
        return obs, float(reward), bool(terminated), bool(truncated), info

    # ----------------------------------------------------------------- low-level hooks
    def set_low_level_callback(self, callback: LowLevelCallback | None) -> None:
        """Call ``callback(env)`` after every low-level step (T_l) from now on; None removes it.

        The callback sees the env after the step, as :attr:`world`, :meth:`snapshot` and
        :meth:`render` show it (a video frame every T_l, say); it must not change the env.
        """
        if callback is not None and not callable(callback):
            raise ValueError(f"callback: expected a callable or None, got {callback!r}")
        self._low_level_callback = callback
        self._hook_observer()

    def _hook_observer(self) -> None:
        """The world calls :meth:`_after_low_level_step` when something looks at every T_l step."""
        looking = (
            self.config["record_low_level"]
            or self._low_level_callback is not None
            or self.render_mode == "human"
        )
        self.world.observer = self._after_low_level_step if looking else None

    def _after_low_level_step(self, world: World) -> None:
        """The world's observer: ``info["low_level"]``'s record, the callback, the human window."""
        if self.config["record_low_level"]:
            self._trace.append(world.record())
        if self._low_level_callback is not None:
            self._low_level_callback(self)
        if self.render_mode == "human":  # a frame per T_l, shown in real time
            self.render()

    # ----------------------------------------------------------------- observation / info
    def _manoeuvre_features(self) -> tuple[float, float, float]:
        ego = self.world.ego
        m = ego.reference.manoeuvre
        if m is None or ego.mode not in (Mode.QLC, Mode.RETURN):
            return (0.0, 0.0, 0.0)
        return (min(manoeuvre_time(self.world.time, m.start_time), m.duration), m.duration, m.start_lat)

    def _observe(self) -> np.ndarray:
        ego, near = self.world.ego, self.world.surroundings()
        return observation.encode(
            ego.state,
            ego.mode,
            self._manoeuvre_features(),
            ego.reference.lane,
            ego.acceleration,
            near.table,
            near.length,
            self.config["vehicles_count"],
            self.config["perception_distance"],
            near.lateral_speed,
            near.width,
            self.world.lanes_around(),
            self.config["lane_width"],
        )

    def _info(self, hmdp_action: hmdp.Action | None, invalid: bool) -> dict:
        world = self.world
        state = world.ego.state
        gaps = world.surroundings().gaps(float(state[0]))
        return {
            "mode": world.ego.mode.label,
            "hmdp_action": None if hmdp_action is None else hmdp_action.label,
            "invalid_action": invalid,
            "action_mask": self.action_masks(),
            "crashed": world.crashed,
            "success": world.goal_reached and not world.crashed,
            "time": round(world.time, 10),
            "ego": {
                "x": float(state[0]),
                "y": world.road_lateral(float(state[1])),
                "lat": float(state[1]),
                "speed": float(state[3]),
                "lane": world.ego_lane(),
            },
            "gaps": gaps,
            "scenario": self.scenario.name,
            "traffic_setting": self.traffic_setting,
        }

    def _reward(self, action: int) -> float:  # AbstractEnv's hook; the reward is computed in step
        raise NotImplementedError

    def _is_terminated(self) -> bool:
        world = self.world
        return world.crashed or (world.goal_reached and self.config["after_goal"] != "agent")

    def _is_truncated(self) -> bool:
        return self.world.time >= self.episode_duration - 1e-9

    # ----------------------------------------------------------------- rendering
    def snapshot(self) -> Snapshot:
        """This instant as a frame shows it (a copy: later steps do not change it)."""
        return self.world.snapshot()

    def render(self) -> np.ndarray | None:
        """Draw the road through highway-env's viewer, with the mode and time on the frame."""
        if self.render_mode is None:
            gym.logger.warn('render() called without a render_mode; use render_mode="rgb_array" or "human"')
            return None
        if self._renderer is None:
            self._renderer = Renderer(self.config, self.render_mode)
        return self._renderer.draw(self.world.snapshot(), self._scene())

    def _scene(self) -> RoadScene:
        """This episode's highway-env road, made at its first use (making one takes about 0.2 ms)."""
        if self._road_scene is None:
            self._road_scene = RoadScene(
                self.config["lane_width"], self.config["show_trajectories"], self.scenario.lanes_count
            )
        return self._road_scene

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()
