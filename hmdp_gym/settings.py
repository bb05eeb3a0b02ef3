"""Every setting of the env, declared once: its default, type, bounds or choices, unit and meaning.

:data:`ENV_SETTINGS` are the env's own keys, :data:`VIEWER_SETTINGS` the frame's (highway-env's
viewer keys among them), :data:`MPC_SETTINGS` the entries of the env's ``mpc`` dict and of
:class:`~hmdp_gym.mpc.MPCController`'s config. The env's defaults, its checks
(:mod:`hmdp_gym.config`), the commands' ``choices=`` and the manual's config tables
(``docs/hooks/config_table.py``) are made from them; the choices the commands offer are the tuples
below.
"""

from __future__ import annotations

import math
import numbers
from typing import Any

from hmdp_gym import frame_panels, hmdp, scenarios
from hmdp_gym.constants import D_SAFE, EMERGENCY_DECELERATION, LANE_WIDTH, T_QLC, VEHICLE_WIDTH
from hmdp_gym.validation import Setting, check_all, defaults

SCENARIO_KINDS = ("paper", "random", "nominal", "adversarial")
"""The scenarios a name gives: the paper's case study or one drawn per episode."""
LOW_LEVELS = ("mpc", "ideal")
"""The low levels: the paper's MPC path planner, or the reference executed exactly."""
AFTER_GOAL = ("idm", "terminate", "agent")
"""What follows the goal: a post-goal window with the ego on IDM, the end, or the agent deciding on."""
REPLAY_MODES = ("reactive", "log")
"""How recorded vehicles are replayed: IDM once the ego cuts in, or the recording whatever happens."""


def _kept(check):
    """A check of the value that stores the value as given."""

    def kept(value: Any, path: str) -> Any:
        check(value, path)
        return value

    return kept


def _costs(value: dict, path: str) -> dict[str, float]:
    return hmdp.validate_costs(value)


def _two_numbers(value: Any, path: str) -> Any:
    pair = isinstance(value, (list, tuple)) and len(value) == 2
    if not pair or any(
        isinstance(c, bool) or not isinstance(c, numbers.Real) or not math.isfinite(c) for c in value
    ):
        raise ValueError(f"{path}: expected two finite numbers, got {value!r}")
    return value


MPC_SETTINGS: tuple[Setting, ...] = (
    Setting("horizon", 3, int, "N_l, prediction steps", at_least=1),
    Setting("dt", 0.1, float, "T_l, the low-level step (the env's: 1 / simulation_frequency)", unit="s", above=0.0),
    Setting("weight_lat", 200.0, float, "lateral position error", unit="1/m²", at_least=0.0),
    Setting("weight_heading", 100.0, float, "heading error", unit="1/rad²", at_least=0.0),
    Setting("weight_speed", 10.0, float, "speed error", unit="s²/m²", at_least=0.0),
    Setting("weight_steering", 1.0, float, "steering", unit="1/rad²", at_least=0.0),
    Setting("weight_acceleration", 0.05, float, "acceleration minus the reference's", unit="s⁴/m²", at_least=0.0),
    Setting("weight_steering_rate", 100.0, float, "steering change per step", unit="1/rad²", at_least=0.0),
    Setting("weight_acceleration_rate", 0.01, float, "acceleration change per step", unit="s⁴/m²", at_least=0.0),
    Setting("max_steering", 0.5, float, "front wheel angle bound", unit="rad", above=0.0, below=math.pi / 2,
            why="must be > 0 and < pi/2 rad"),
    Setting("max_lateral_acceleration", 8.0, float, "tightens the steering bound at speed", unit="m/s²",
            above=0.0),
    Setting("min_acceleration", EMERGENCY_DECELERATION, float, "lower acceleration bound", unit="m/s²",
            at_most=0.0),
    Setting("max_acceleration", 6.0, float, "upper acceleration bound", unit="m/s²", at_least=0.0),
    Setting("ellipse_longitudinal", 7.0, float, "safety ellipse semi-axis A along the road", unit="m",
            above=0.0),
    Setting("ellipse_lateral", 3.0, float, "safety ellipse semi-axis B across the road", unit="m", above=0.0),
    Setting("ellipse_range", 50.0, float, "obstacles farther than this along the road are ignored", unit="m",
            at_least=0.0),
    Setting("max_obstacles", 6, int, "constraint slots; the nearest obstacles in range are kept", at_least=0),
    Setting("slack_weight", 1.0e4, float, "ρ, quadratic penalty on the ellipse slacks", unit="1/m²", above=0.0),
    Setting("solver_eps", 1.0e-5, float, "OSQP eps_abs = eps_rel", above=0.0, below=1.0),
    Setting("solver_max_iter", 400, int, "OSQP iteration cap", at_least=1),
    Setting("solver_accept_residual", 0.05, float, "largest primal residual of an iterate still applied when "
            "OSQP stops at the cap (a worse one: the fallback input)", unit="rad, m/s², m", above=0.0),
)  # fmt: skip
MPC_DEFAULTS: dict[str, Any] = defaults(MPC_SETTINGS)
"""The MPC's config by default."""


def validate_mpc(values: dict | None, path: str = "mpc") -> dict[str, Any]:
    """``values`` merged into :data:`MPC_DEFAULTS` and checked, numbers as floats and integers as
    ints; a bad entry raises ValueError naming ``{path}.<key>``."""
    return check_all(MPC_SETTINGS, values or {}, path, floats=True)


ENV_SETTINGS: tuple[Setting, ...] = (
    Setting("scenario", "random", object, "a kind drawn per episode, the paper's case study, or a fixed scenario",
            values=", ".join(f'`"{k}"`' for k in SCENARIO_KINDS) + ", a path to a JSON file or a scenario dict"),
    Setting("traffic_settings", None, object, "the traffic settings random scenarios are drawn from",
            nullable=True, check=_kept(scenarios.validate_settings),
            values=f"`None` (all {len(scenarios.traffic_settings())}), a name or a list of names"),
    Setting("adversarial_kinds", None, object, "the kinds adversarial scenarios are drawn from",
            nullable=True, check=_kept(scenarios.validate_kinds),
            values=f"`None` (all {len(scenarios.adversarial_kinds())}), a kind or a list of kinds"),
    Setting("duration", None, float, "episode length; None takes the scenario's (random 15 s, paper 11 s)",
            unit="s", above=0.0, nullable=True),
    Setting("low_level", "mpc", str, "the paper's MPC path planner, or the mode's reference executed exactly",
            choices=LOW_LEVELS),
    Setting("simulation_frequency", 10, float, "1 / T_l, the low-level rate", unit="Hz", above=0.0),
    Setting("policy_frequency", 2.5, float, "1 / T_h, the decision rate; simulation / policy must be a whole "
            "number", unit="Hz", above=0.0),
    Setting("lane_width", LANE_WIDTH, float, "width of each of the two lanes", unit="m", above=0.0),
    Setting("vehicle_width", VEHICLE_WIDTH, float, "the ego's width (< lane_width)", unit="m", above=0.0),
    Setting("t_qlc", T_QLC, float, "duration of a full lane change", unit="s", above=0.0),
    Setting("de", hmdp.DE, float, "Braking's acceleration", unit="m/s²", below=0.0,
            why="Braking must decelerate (< 0)"),
    Setting("ac", hmdp.AC, float, "Acceleration's acceleration", unit="m/s²", above=0.0,
            why="Acceleration must accelerate (> 0)"),
    Setting("emergency_deceleration", EMERGENCY_DECELERATION, float, "the hardest braking of the emergency "
            "rules (<= de)", unit="m/s²"),
    Setting("emergency_braking", True, bool, "Braking stops in time and every mode brakes at the limit as a "
            "last resort; False: the paper's mode accelerations exactly"),
    Setting("d_safe", D_SAFE, float, "safety distance, bumper to bumper (read by the planners)", unit="m",
            at_least=0.0),
    Setting("costs", dict(hmdp.DEFAULT_COSTS), dict, "J per mode (merged into the current ones): c0 Cruise "
            "before the goal, c1 at it (0), c2..c5 Braking, QLC, Acceleration, Return (> 0)", check=_costs),
    Setting("collision_reward", -100.0, float, "added to the reward on a collision"),
    Setting("after_goal", "idm", str, "at the goal: a post-goal window with the ego on IDM then the end, the "
            "end, or the agent decides until duration", choices=AFTER_GOAL),
    Setting("after_goal_duration", 5.0, float, "length of the post-goal window (rounded up to whole T_l "
            "steps)", unit="s", above=0.0),
    Setting("replay", "reactive", str, 'how "replay" vehicles are replayed: IDM once the ego cuts in front, '
            "or the recording", choices=REPLAY_MODES),
    Setting("vehicles_count", 8, int, "K nearest vehicles in the observation", at_least=1),
    Setting("perception_distance", 200.0, float, "vehicles farther than this are not observed", unit="m",
            above=0.0),
    Setting("record_low_level", False, bool, 'add every T_l step to info["low_level"] (plots)'),
    Setting("mpc", MPC_DEFAULTS, dict, "the low-level MPC's settings (merged into the current ones)",
            check=validate_mpc),
)  # fmt: skip
"""The env's own keys."""

VIEWER_SETTINGS: tuple[Setting, ...] = (
    Setting("screen_width", 900, int, "the frame's width", unit="px", at_least=frame_panels.MIN_WIDTH,
            why=f"expected an integer number of pixels >= {frame_panels.MIN_WIDTH} (the frame's road view and "
            "panels)"),
    Setting("screen_height", 240, int, "the frame's height: header, road view, overview, legend", unit="px",
            at_least=frame_panels.MIN_HEIGHT,
            why=f"expected an integer number of pixels >= {frame_panels.MIN_HEIGHT} (the frame's road view and "
            "panels)"),
    Setting("scaling", 5.0, float, "the road view's scale", unit="px/m", above=0.0,
            why="expected a finite number of pixels per metre > 0"),
    Setting("render_speed", 1.0, float, 'render_mode="human": simulated seconds per wall-clock second (0: no '
            "waiting)", unit="s/s", at_least=0.0, why="expected a finite number >= 0 (1: real time)"),
    Setting("centering_position", [0.3, 0.5], object, "highway-env's: where the ego sits in the road view",
            unit="fraction", values="two numbers", check=_two_numbers),
    Setting("show_trajectories", False, bool, "highway-env's: draw the vehicles' past positions"),
    Setting("render_agent", True, bool, "highway-env's: draw the agent's view in human mode"),
    Setting("offscreen_rendering", None, bool, "highway-env's: draw without a window (None: unless human "
            "mode)", nullable=True),
    Setting("manual_control", False, bool, "highway-env's: drive the ego with the keyboard"),
)  # fmt: skip
"""The frame's keys: ours and the highway-env viewer's that apply."""
