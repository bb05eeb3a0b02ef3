"""The abstract models the planners predict with (paper eqs. exaegomodel, accupdate, yupdate,
exasurroundingmodel), batched in numpy over many hypotheses at once.

* :class:`EgoBatch`: B copies of the ego, each with its own mode history: longitudinal double
  integrator with the mode's acceleration (the same step as the env's ideal low level) and the
  quintic lateral reference, stepped at the low-level period T_l.
* :class:`OthersPrediction`: the surrounding vehicles as double integrators with their sensed
  acceleration (``"constant-acceleration"``, the paper's) or with any acceleration in a stated
  range for a stated time (``"interval"``: lower and upper position bounds).
* :class:`Constraints`: the safety constraints of paper 5.1.3 plus a collision check.

Positions are relative to the ego's position at the decision instant (x = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmdp_gym.ego import MAX_SPEED, longitudinal_step, quintic
from hmdp_gym.hmdp import GUARDED_RECOVER, TRANSITIONS, Action, Mode, mode_acceleration
from hmdp_gym.observation import Scene

LENGTH = 5.0  # vehicle length [m]
PREDICTIONS = ("constant-acceleration", "interval")

# allowed[m, m'] is True where f has a transition m -> m' (guards applied separately).
ALLOWED = np.zeros((5, 5), dtype=bool)
for _mode, _row in TRANSITIONS.items():
    for _target in _row.values():
        ALLOWED[_mode, _target] = True
RECOVER_GUARDED = np.zeros(5, dtype=bool)
RECOVER_GUARDED[list(GUARDED_RECOVER)] = True


@dataclass(frozen=True)
class ModelParameters:
    """Static parameters of the abstract models (from the env config and the agent's kwargs)."""

    lane_width: float
    vehicle_width: float
    t_qlc: float
    de: float
    ac: float
    d_safe: float
    dt: float  # T_l [s]
    substeps: int  # T_h / T_l
    collision_margin: float  # extra bumper-to-bumper clearance demanded at every sub-step [m]

    @property
    def period(self) -> float:
        return self.dt * self.substeps

    @property
    def acceleration(self) -> np.ndarray:
        return np.array([mode_acceleration(m, self.de, self.ac) for m in Mode])


def parameters_from_config(config: dict, **overrides) -> ModelParameters:
    """Model parameters from an env config; ``overrides`` replace d_safe, t_qlc, de, ac, ..."""
    substeps = int(round(config["simulation_frequency"] / config["policy_frequency"]))
    values = {
        "lane_width": float(config["lane_width"]),
        "vehicle_width": float(config["vehicle_width"]),
        "t_qlc": float(config["t_qlc"]),
        "de": float(config["de"]),
        "ac": float(config["ac"]),
        "d_safe": float(config["d_safe"]),
        "dt": 1.0 / config["simulation_frequency"],
        "substeps": substeps,
        "collision_margin": 0.5,
    }
    for key, value in overrides.items():
        if key not in values:
            raise ValueError(f"{key}: unknown model parameter, expected one of {sorted(values)}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
            raise ValueError(f"{key}: expected a finite number, got {value!r}")
        values[key] = float(value)
    for key in ("lane_width", "t_qlc", "dt"):
        if values[key] <= 0:
            raise ValueError(f"{key}: must be > 0, got {values[key]!r}")
    for key in ("d_safe", "collision_margin"):
        if values[key] < 0:
            raise ValueError(f"{key}: must be >= 0, got {values[key]!r}")
    if values["de"] >= 0 or values["ac"] <= 0:
        key = "de" if values["de"] >= 0 else "ac"
        raise ValueError(f"{key}: de must be < 0 and ac > 0, got {values[key]!r}")
    values["substeps"] = int(values["substeps"])
    return ModelParameters(**values)


class EgoBatch:
    """B hypotheses of the ego; every field is an array of shape ``(B,)``.

    ``lane`` is the lane centre the reference holds (0 right, 1 left); a manoeuvre in progress is
    ``m_active`` with its start and target lateral positions, elapsed time and duration.
    """

    FIELDS = ("x", "v", "mode", "lane", "m_active", "m_start", "m_target", "m_elapsed", "m_duration")

    def __init__(self, lane_width: float, **arrays: np.ndarray) -> None:
        self.lane_width = lane_width
        for name in self.FIELDS:
            setattr(self, name, arrays[name])

    @classmethod
    def from_scene(cls, scene: Scene, p: ModelParameters) -> EgoBatch:
        active = scene.mode in (Mode.QLC, Mode.RETURN) and scene.lc_duration > 0.0
        target = p.lane_width if scene.mode == Mode.QLC else 0.0
        return cls(
            p.lane_width,
            x=np.zeros(1),
            v=np.array([scene.speed]),
            mode=np.array([int(scene.mode)]),
            lane=np.array([scene.ref_lane]),
            m_active=np.array([active]),
            m_start=np.array([scene.lc_start_lat if active else 0.0]),
            m_target=np.array([target if active else 0.0]),
            m_elapsed=np.array([scene.lc_elapsed if active else 0.0]),
            m_duration=np.array([scene.lc_duration if active else 0.0]),
        )

    def __len__(self) -> int:
        return len(self.x)

    def take(self, index: np.ndarray) -> EgoBatch:
        return EgoBatch(self.lane_width, **{name: getattr(self, name)[index] for name in self.FIELDS})

    # ------------------------------------------------------------- lateral reference
    def lateral_complete(self) -> np.ndarray:
        return self.m_active & (self.m_elapsed >= self.m_duration - 1e-9)

    def lat(self, extra_time: np.ndarray | float = 0.0) -> np.ndarray:
        """Reference lateral position [m] now (or ``extra_time`` later, shape broadcast)."""
        held = self.lane * self.lane_width
        if not self.m_active.any():
            return np.broadcast_to(held, np.broadcast(held, extra_time).shape) * 1.0
        duration = np.where(self.m_duration > 0.0, self.m_duration, 1.0)
        s = (self.m_elapsed + extra_time) / duration
        s = np.where(self.m_duration > 0.0, s, 1.0)
        moving = self.m_start + (self.m_target - self.m_start) * quintic(s)
        return np.where(self.m_active, moving, held)

    def settle(self, p: ModelParameters) -> None:
        """A completed manoeuvre sets the held lane; it is dropped once the mode leaves it."""
        done = self.lateral_complete()
        self.lane = np.where(done, (self.m_target > 0.5 * p.lane_width).astype(np.int64), self.lane)
        keep = ~done | (self.mode == Mode.QLC) | (self.mode == Mode.RETURN)
        self.m_active = self.m_active & keep

    def settled_lane(self) -> np.ndarray:
        """The lane held with no lateral motion pending, or -1 during a lane change, ``(B,)``."""
        return np.where(~self.m_active | self.lateral_complete(), self.lane, -1)

    def at_target(self, p: ModelParameters) -> np.ndarray:
        return (self.lane == 1) & (~self.m_active | (self.m_target > 0.0))

    def allowed(self, p: ModelParameters) -> np.ndarray:
        """Mask of the modes f allows next, shape ``(B, 5)`` (hmdp.allowed_modes, batched)."""
        self.settle(p)
        mask = ALLOWED[self.mode].copy()
        guard_open = self.lateral_complete()
        mask[:, Mode.CRUISE] &= ~(RECOVER_GUARDED[self.mode] & ~guard_open)
        at_target = self.at_target(p)
        mask[:, Mode.QLC] &= ~(at_target & (self.mode != Mode.QLC))
        return mask

    # ------------------------------------------------------------- dynamics
    def switch(self, new_mode: np.ndarray, p: ModelParameters) -> None:
        """Enter ``new_mode`` (B,) now: a QLC or Return starts a quintic from the reference."""
        self.settle(p)
        lat_now = self.lat()
        qlc = (new_mode == Mode.QLC) & (self.mode != Mode.QLC)
        ret = (new_mode == Mode.RETURN) & (self.mode != Mode.RETURN)
        starts = qlc | ret
        if starts.any():
            target = np.where(qlc, p.lane_width, 0.0)
            self.m_start = np.where(starts, lat_now, self.m_start)
            self.m_target = np.where(starts, target, self.m_target)
            self.m_elapsed = np.where(starts, 0.0, self.m_elapsed)
            self.m_duration = np.where(starts, p.t_qlc * np.abs(target - lat_now) / p.lane_width, self.m_duration)
            self.m_active = self.m_active | starts
        self.mode = new_mode

    def advance(self, p: ModelParameters) -> tuple[np.ndarray, np.ndarray]:
        """Step one decision period in T_l sub-steps; returns sub-step x and lat, ``(B, substeps)``."""
        acc = p.acceleration[self.mode]
        xs = np.empty((len(self), p.substeps))
        lats = np.empty((len(self), p.substeps))
        for k in range(p.substeps):
            self.x, self.v, _ = longitudinal_step(self.x, self.v, acc, p.dt)
            self.m_elapsed = np.where(self.m_active, self.m_elapsed + p.dt, self.m_elapsed)
            xs[:, k] = self.x
            lats[:, k] = self.lat()
        self.settle(p)
        return xs, lats


class OthersPrediction:
    """Predicted longitudinal positions of the surrounding vehicles on the T_l grid.

    ``low[k, j]`` and ``high[k, j]`` bound vehicle j's centre at time k·T_l [m]; they coincide for
    the constant-acceleration model. ``lane`` (n,) and ``ahead`` (n,) (ahead of the ego now) are
    fixed: vehicles keep their lanes.
    """

    def __init__(
        self,
        scene: Scene,
        p: ModelParameters,
        steps: int,
        prediction: str = "constant-acceleration",
        acceleration_range: tuple[float, float] = (-6.0, 6.0),
        interval_duration: float = 1.6,
    ) -> None:
        self.lane = scene.lanes(p.lane_width)
        self.ahead = scene.dx >= 0.0
        self.n = len(scene.dx)
        times = p.dt * np.arange(steps + 1)[:, None]
        x0, v0, a = scene.dx[None, :], scene.others_speed[None, :], scene.others_acceleration[None, :]
        if prediction == "constant-acceleration":
            self.a_low = self.a_high = a[0]
            self.low, self.v_low = _double_integrator(x0, v0, a, times, np.inf)
            self.high, self.v_high = self.low, self.v_low
        else:
            a_low = np.minimum(a, acceleration_range[0])
            a_high = np.maximum(a, acceleration_range[1])
            self.a_low, self.a_high = a_low[0], a_high[0]
            self.low, self.v_low = _double_integrator(x0, v0, a_low, times, interval_duration)
            self.high, self.v_high = _double_integrator(x0, v0, a_high, times, interval_duration)

    def distance(self, k: int | np.ndarray, ego_x: np.ndarray) -> np.ndarray:
        """Smallest possible |x_j - x_ego| at grid index k; ego_x ``(B,)`` or ``(B, K)``."""
        low, high = self.low[k], self.high[k]
        if np.ndim(k) == 1:  # ego_x (B, K): low/high (K, n)
            ego = ego_x[:, :, None]
            low, high = low[None], high[None]
        else:
            ego = ego_x[:, None]
        return np.maximum(np.maximum(low - ego, ego - high), 0.0)

    def gap_ahead(self, k: np.ndarray, ego_x: np.ndarray) -> np.ndarray:
        """Worst-case bumper gap to each vehicle, as a leader, ``(B, K, n)``."""
        return self.low[k][None] - ego_x[:, :, None] - LENGTH


def _double_integrator(x0, v0, a, times, accelerate_for: float) -> tuple[np.ndarray, np.ndarray]:
    """(x(t), v(t)) for acceleration ``a`` held ``accelerate_for`` seconds, then constant speed;
    speed stays in [0, MAX_SPEED] (a vehicle that stops stays stopped)."""
    t1 = np.minimum(times, accelerate_for)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_limit = np.where(a < 0.0, v0 / -a, np.where(a > 0.0, (MAX_SPEED - v0) / a, np.inf))
    t_limit = np.maximum(t_limit, 0.0)
    t_move = np.minimum(t1, t_limit)
    x = x0 + v0 * t_move + 0.5 * a * t_move**2
    v_end = v0 + a * t_move
    return x + v_end * (times - t_move), np.broadcast_to(v_end, x.shape).copy()


class Constraints:
    """Safety constraints evaluated on predicted states (paper 5.1.3, DESIGN §2).

    * C1: while the ego's centre is in the original lane, the gap to every vehicle ahead in that
      lane is at least d_safe (bumper to bumper);
    * C2: if a target-lane vehicle is within d_safe (|gap| <= d_safe) at step i, s(i+1) != QLC;
    * C3: in every lane the ego's body overlaps, no vehicle comes closer than the collision margin
      (checked at every low-level sub-step, so vehicles cannot pass through each other unseen).
    """

    def __init__(self, others: OthersPrediction, p: ModelParameters) -> None:
        self.others = others
        self.p = p
        self.right = others.lane == 0
        self.left = others.lane == 1
        self.right_ahead = self.right & others.ahead

    def qlc_blocked(self, k: int, ego_x: np.ndarray) -> np.ndarray:
        """C2 at grid index k: (B,) True where a target-lane vehicle is within d_safe."""
        if not self.left.any():
            return np.zeros(len(ego_x), dtype=bool)
        gap = self.others.distance(k, ego_x)[:, self.left] - LENGTH
        return (gap <= self.p.d_safe).any(axis=1)

    def followers(self, settled_lane: np.ndarray) -> np.ndarray:
        """Vehicles behind the ego in the lane it holds without moving laterally, ``(B, n)``.

        They are left out of C3: being rear-ended while wholly in one's lane is the follower's
        fault (the env's ``collision_at_fault`` uses the same rule), and no action of the ego
        could prevent it under a worst-case prediction of the follower.
        """
        return (~self.others.ahead & (self.others.lane[None, :] == settled_lane[:, None]))

    def violated(self, k0: int, xs: np.ndarray, lats: np.ndarray, settled_lane: np.ndarray) -> np.ndarray:
        """C1 or C3 violated over sub-steps k0+1 .. k0+K: (B,) bool; xs, lats ``(B, K)``.

        :param settled_lane: per hypothesis, the lane held without lateral motion over the
            period, or -1 while changing lanes, ``(B,)``
        """
        p = self.p
        if self.others.n == 0:
            return np.zeros(len(xs), dtype=bool)
        k = k0 + 1 + np.arange(xs.shape[1])
        gap = self.others.distance(k, xs) - LENGTH  # (B, K, n)
        relevant = self.overlapped(lats) & ~self.followers(settled_lane)[:, None, :]
        bad = (relevant & (gap < p.collision_margin)).any(axis=(1, 2))
        if self.right_ahead.any():
            centre_in_right = lats < 0.5 * p.lane_width
            lead_gap = self.others.gap_ahead(k, xs)[:, :, self.right_ahead]
            still_ahead = self.others.high[k][None][:, :, self.right_ahead] >= xs[:, :, None]
            bad |= (centre_in_right[:, :, None] & still_ahead & (lead_gap < p.d_safe)).any(axis=(1, 2))
        return bad

    def overlapped(self, lats: np.ndarray) -> np.ndarray:
        """Whether the ego's body overlaps each vehicle's lane, ``(B, K, n)`` from lats ``(B, K)``."""
        half = 0.5 * self.p.vehicle_width
        in_right = lats - half < 0.5 * self.p.lane_width
        in_left = lats + half > 0.5 * self.p.lane_width
        return np.where(self.right[None, None, :], in_right[:, :, None], in_left[:, :, None])

    def clearance(self, k0: int, xs: np.ndarray, lats: np.ndarray, settled_lane: np.ndarray) -> np.ndarray:
        """Smallest bumper gap [m] to a vehicle that C3 watches over the period, ``(B,)``."""
        if self.others.n == 0:
            return np.full(len(xs), np.inf)
        k = k0 + 1 + np.arange(xs.shape[1])
        gap = self.others.distance(k, xs) - LENGTH
        relevant = self.overlapped(lats) & ~self.followers(settled_lane)[:, None, :]
        return np.where(relevant, gap, np.inf).min(axis=(1, 2))


def action_labels(modes: list[int], start: int) -> list[str]:
    """HMDP action names of a mode sequence starting from mode ``start``."""
    from hmdp_gym.hmdp import action_for

    labels, current = [], Mode(start)
    for m in modes:
        action = action_for(current, Mode(m))
        labels.append(Action(action).label if action is not None else "?")
        current = Mode(m)
    return labels
