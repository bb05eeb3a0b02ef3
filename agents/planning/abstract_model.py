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

Speed: a decision evaluates a few hundred hypotheses over tens of periods, so numpy's per-call
overhead, not arithmetic, sets the cost. Per-decision quantities are computed once (predicted
positions on the T_l grid, stored vehicle-major so reductions run over the leading axis), and one
decision period of the ego is a handful of whole-array operations: under a constant acceleration
the T_l sub-steps of :func:`hmdp_gym.ego.longitudinal_step` are running sums, which
``np.cumsum`` evaluates in the same order, so the result is bit-identical to stepping.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from hmdp_gym.constants import COMPLETE_TOLERANCE, ELAPSED_DECIMALS, MAX_SPEED, VEHICLE_LENGTH
from hmdp_gym.ego import longitudinal_step
from hmdp_gym.hmdp import GUARDED_RECOVER, TRANSITIONS, Action, Mode, mode_acceleration
from hmdp_gym.observation import Scene

PREDICTIONS = ("constant-acceleration", "interval")
# Mode ids as plain ints: an IntEnum member lookup costs a microsecond in the hot loops.
CRUISE, BRAKING, QLC, ACCELERATION, RETURN = (int(m) for m in Mode)

# allowed[m, m'] is True where f has a transition m -> m' (guards applied separately).
ALLOWED = np.zeros((5, 5), dtype=bool)
for _mode, _row in TRANSITIONS.items():
    for _target in _row.values():
        ALLOWED[_mode, _target] = True
RECOVER_GUARDED = np.zeros(5, dtype=bool)
RECOVER_GUARDED[list(GUARDED_RECOVER)] = True
LATERAL = np.zeros(5, dtype=bool)  # modes that carry a lateral manoeuvre (QLC, Return)
LATERAL[[QLC, RETURN]] = True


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

    @cached_property
    def acceleration(self) -> np.ndarray:
        """Longitudinal acceleration per mode [m/s²], shape ``(5,)``."""
        values = np.array([mode_acceleration(m, self.de, self.ac) for m in Mode])
        values.flags.writeable = False
        return values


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
        active = scene.mode in (QLC, RETURN) and scene.lc_duration > 0.0
        target = p.lane_width if scene.mode == QLC else 0.0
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
        """The hypotheses at ``index`` (integer indices or a boolean mask, ``(B,)``)."""
        if index.dtype == bool:
            index = index.nonzero()[0]
        return EgoBatch(self.lane_width, **{name: getattr(self, name).take(index) for name in self.FIELDS})

    # ------------------------------------------------------------- lateral reference
    def lateral_complete(self) -> np.ndarray:
        return self.m_active & (self.m_elapsed >= self.m_duration - COMPLETE_TOLERANCE)

    def lat(self, extra_time: np.ndarray | float = 0.0) -> np.ndarray:
        """Reference lateral position [m] now (or ``extra_time`` later, shape broadcast)."""
        held = self.lane * self.lane_width
        if not np.count_nonzero(self.m_active):
            return np.broadcast_to(held, np.broadcast(held, extra_time).shape) * 1.0
        return self._lat_at(self.m_elapsed + extra_time, held)

    def _lat_at(self, elapsed: np.ndarray, held: np.ndarray) -> np.ndarray:
        """Reference lateral position [m] at manoeuvre time ``elapsed``, ``(B,)`` or ``(K, B)``."""
        positive = self.m_duration > 0.0
        duration = np.where(positive, self.m_duration, 1.0)
        s = np.where(positive, np.round(elapsed, ELAPSED_DECIMALS) / duration, 1.0)
        moving = self.m_start + (self.m_target - self.m_start) * _quintic(s)
        return np.where(self.m_active, moving, held)

    def settle(self, p: ModelParameters) -> None:
        """A completed manoeuvre sets the held lane; it is dropped once the mode leaves it."""
        done = self.lateral_complete()
        if np.count_nonzero(done):
            self.lane = np.where(done, (self.m_target > 0.5 * p.lane_width).astype(np.int64), self.lane)
            self.m_active = self.m_active & (~done | LATERAL[self.mode])

    def settled_lane(self) -> np.ndarray:
        """The lane held with no lateral motion pending, or -1 during a lane change, ``(B,)``."""
        return np.where(~self.m_active | self.lateral_complete(), self.lane, -1)

    def at_target(self, p: ModelParameters) -> np.ndarray:
        return (self.lane == 1) & (~self.m_active | (self.m_target > 0.0))

    def allowed(self, p: ModelParameters) -> np.ndarray:
        """Mask of the modes f allows next, shape ``(B, 5)`` (hmdp.allowed_modes, batched)."""
        self.settle(p)
        mask = ALLOWED[self.mode]
        guard_open = self.lateral_complete()
        mask[:, CRUISE] &= ~(RECOVER_GUARDED[self.mode] & ~guard_open)
        mask[:, QLC] &= ~(self.at_target(p) & (self.mode != QLC))
        return mask

    # ------------------------------------------------------------- dynamics
    def switch(self, new_mode: np.ndarray, p: ModelParameters) -> None:
        """Enter ``new_mode`` (B,) now: a QLC or Return starts a quintic from the reference."""
        self.settle(p)
        starts = LATERAL[new_mode] & (new_mode != self.mode)
        if np.count_nonzero(starts):
            lat_now = self.lat()
            target = np.where(new_mode == QLC, p.lane_width, 0.0)
            self.m_start = np.where(starts, lat_now, self.m_start)
            self.m_target = np.where(starts, target, self.m_target)
            self.m_elapsed = np.where(starts, 0.0, self.m_elapsed)
            self.m_duration = np.where(
                starts, p.t_qlc * np.abs(target - lat_now) / p.lane_width, self.m_duration
            )
            self.m_active = self.m_active | starts
        self.mode = new_mode

    def advance(self, p: ModelParameters) -> tuple[np.ndarray, np.ndarray]:
        """Step one decision period in T_l sub-steps; returns sub-step x and lat, ``(substeps, B)``.

        Bit-identical to ``substeps`` calls of :func:`hmdp_gym.ego.longitudinal_step` (see
        :func:`constant_acceleration`).
        """
        n, dt = p.substeps, p.dt
        xs, self.v = constant_acceleration(self.x, self.v, p.acceleration[self.mode], n, dt)
        self.x = xs[-1]
        held = self.lane * self.lane_width
        if np.count_nonzero(self.m_active):
            elapsed = np.empty((n + 1, len(self)))
            elapsed[0] = self.m_elapsed
            elapsed[1:] = dt
            elapsed = np.round(np.cumsum(elapsed, axis=0)[1:], ELAPSED_DECIMALS)  # e + dt, step by step
            elapsed = np.where(self.m_active, elapsed, self.m_elapsed)
            lats = self._lat_at(elapsed, held)
            self.m_elapsed = elapsed[-1]
        else:
            lats = np.broadcast_to(held * 1.0, xs.shape)
        self.settle(p)
        return xs, lats


def _quintic(s: np.ndarray) -> np.ndarray:
    """:func:`hmdp_gym.ego.quintic`, the same arithmetic without ``np.clip``'s call overhead."""
    s = np.minimum(np.maximum(s, 0.0), 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s**2)


def indices(mask: np.ndarray) -> np.ndarray:
    """``np.flatnonzero`` of a 1-D boolean mask, without its Python-level wrapper."""
    return mask.nonzero()[0]


def constant_acceleration(x, v, acc, n: int, dt: float, every_speed: bool = False):
    """n steps of :func:`hmdp_gym.ego.longitudinal_step` at acceleration ``acc`` (B,), bit for bit.

    Returns x after each step ``(n, B)`` and the final speed ``(B,)`` (with ``every_speed``, the
    speed after each step, ``(n, B)``). The steps are running sums (``v + a·dt``, then
    ``(x + v·dt) + ½a·dt²``), which ``np.cumsum`` adds in the same order; a hypothesis that comes
    to a standstill within the n steps gets the stopping step in closed form (``t = v / -a``),
    one that would exceed MAX_SPEED is stepped.
    """
    b = len(x)
    speeds = np.empty((n + 1, b))
    speeds[0] = v
    speeds[1:] = acc * dt
    speeds = np.cumsum(speeds, axis=0)  # v + a·dt, step by step
    path = np.empty((2 * n + 1, b))
    path[0] = x
    path[1::2] = speeds[:-1] * dt
    path[2::2] = 0.5 * acc * dt**2
    xs = np.cumsum(path, axis=0)[2::2]  # (x + v·dt) + ½a·dt², step by step
    vs = speeds[1:]
    if speeds[-1].min() < 0.0:  # some stop within the n steps: frozen from the stopping step on
        negative = vs < 0.0  # (n, B); only braking hypotheses go below zero
        stopping = negative.any(axis=0)
        first = np.argmax(negative, axis=0)  # the step in which the speed reaches zero
        cols = indices(stopping)
        i = first[cols]
        a = acc[cols]
        v_before = speeds[i, cols]
        x_before = np.where(i > 0, xs[np.maximum(i - 1, 0), cols], x[cols])
        t_move = v_before / -a
        x_stop = x_before + v_before * t_move + 0.5 * a * t_move**2
        frozen = np.arange(n)[:, None] >= i[None, :]
        xs[:, cols] = np.where(frozen, x_stop[None, :], xs[:, cols])
        vs = np.where(negative.cumsum(axis=0) > 0, 0.0, vs)
    if np.count_nonzero(acc > 0.0):
        capped = indices((acc > 0.0) & ((MAX_SPEED - speeds[:-1]) / dt < acc).any(axis=0))
        if len(capped):
            vs = vs.copy()
            xi, vi, ai = x[capped], v[capped], acc[capped]
            for k in range(n):
                xi, vi, _ = longitudinal_step(xi, vi, ai, dt)
                xs[k, capped], vs[k, capped] = xi, vi
    return (xs, vs) if every_speed else (xs, vs[-1].copy())


class OthersPrediction:
    """Predicted longitudinal positions of the surrounding vehicles on the T_l grid.

    ``low[k, j]`` and ``high[k, j]`` bound vehicle j's centre at time k·T_l [m]; they coincide for
    the constant-acceleration model. ``lane`` (n,) and ``ahead`` (n,) (ahead of the ego now) are
    fixed: vehicles keep their lanes. Bumpers touch at the centre distance ``reach`` (n,), (ego
    length + vehicle j's length) / 2 [m]. ``low_t`` / ``high_t`` are the same bounds vehicle-major,
    ``(n, steps + 1)``.
    """

    def __init__(
        self,
        scene: Scene,
        p: ModelParameters,
        steps: int,
        prediction: str = "constant-acceleration",
        acceleration_range: tuple[float, float] = (-6.0, 6.0),
        interval_duration: float = 1.6,
        hold: float = np.inf,
    ) -> None:
        """:param hold: constant-acceleration: how long the sensed acceleration is held, then the
        speed [s] (the paper's model: for ever)"""
        self.hold = hold if prediction == "constant-acceleration" else interval_duration
        self.dt = p.dt
        self.lane = scene.lanes(p.lane_width)
        self.ahead = scene.dx >= 0.0
        self.n = len(scene.dx)
        self.reach = 0.5 * (VEHICLE_LENGTH + scene.others_length)
        times = p.dt * np.arange(steps + 1)[:, None]
        x0, v0, a = scene.dx[None, :], scene.others_speed[None, :], scene.others_acceleration[None, :]
        if prediction == "constant-acceleration":
            self.a_low = self.a_high = a[0]
            self.low, self.v_low = _double_integrator(x0, v0, a, times, hold)
            self.high, self.v_high = self.low, self.v_low
        else:
            a_low = np.minimum(a, acceleration_range[0])
            a_high = np.maximum(a, acceleration_range[1])
            self.a_low, self.a_high = a_low[0], a_high[0]
            self.low, self.v_low = _double_integrator(x0, v0, a_low, times, interval_duration)
            self.high, self.v_high = _double_integrator(x0, v0, a_high, times, interval_duration)
        self.low_t = np.ascontiguousarray(self.low.T)
        self.high_t = self.low_t if self.high is self.low else np.ascontiguousarray(self.high.T)

    def lane_view(self, lane: int) -> LaneView:
        """The vehicles of one lane, vehicle-major (cached)."""
        views = self.__dict__.setdefault("_views", {})
        if lane not in views:
            views[lane] = LaneView(self, np.flatnonzero(self.lane == lane))
        return views[lane]


class LaneView:
    """The predictions of the vehicles of one lane, vehicle-major: ``low[j, k]``, ``(m, steps + 1)``."""

    def __init__(self, others: OthersPrediction, index: np.ndarray) -> None:
        self.index = index
        self.m = len(index)
        self.low = others.low_t[index]
        self.high = self.low if others.high_t is others.low_t else others.high_t[index]
        self.v_low = np.ascontiguousarray(others.v_low.T[index])
        self.v_high = (
            self.v_low if others.v_high is others.v_low else np.ascontiguousarray(others.v_high.T[index])
        )
        self.a_low = others.a_low[index]
        self.a_high = others.a_high[index]
        self.ahead = others.ahead[index]
        self.reach = others.reach[index]
        self.hold, self.dt = others.hold, others.dt

    def acceleration_at(self, k) -> np.ndarray:
        """The predicted (lower) acceleration at grid index k [m/s²]: 0 once it is no longer held,
        ``(m,)``, or ``(m, B)`` for k ``(B,)``."""
        held = np.asarray(k) * self.dt < self.hold - 1e-9
        a = self.a_low if np.ndim(k) == 0 else self.a_low[:, None]
        return np.where(held, a, 0.0)

    def distance(self, k: int | np.ndarray, ego_x: np.ndarray) -> np.ndarray:
        """Smallest possible |x_j - x_ego| at grid index k (an int, or one per hypothesis ``(B,)``),
        ``(m, B)`` from ego_x ``(B,)``."""
        ego = ego_x[None, :]
        return np.maximum(np.maximum(at_step(self.low, k) - ego, ego - at_step(self.high, k)), 0.0)


def at_step(table: np.ndarray, k: int | np.ndarray) -> np.ndarray:
    """Column k of a vehicle-major table ``(m, steps + 1)``: ``(m, 1)``, or ``(m, B)`` for k ``(B,)``."""
    return table[:, k, None] if np.ndim(k) == 0 else table[:, k]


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
    """Safety constraints evaluated on predicted states (paper 5.1.3; README, HMDP-MPC).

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
        self.left_view = others.lane_view(1)
        # Vehicle-major helpers for C1 and C3.
        self._right_column = self.right[:, None, None]  # (n, 1, 1)
        self._behind = ~others.ahead[:, None]  # (n, 1)
        self._lane_column = others.lane[:, None]
        self._lead = np.flatnonzero(self.right_ahead)
        self._reach = others.reach[:, None, None]  # (n, 1, 1)

    def qlc_blocked(self, k: int, ego_x: np.ndarray) -> np.ndarray:
        """C2 at grid index k: (B,) True where a target-lane vehicle is within d_safe."""
        view = self.left_view
        if view.m == 0:
            return np.zeros(len(ego_x), dtype=bool)
        gap = view.distance(k, ego_x) - view.reach[:, None]
        return np.logical_or.reduce(gap <= self.p.d_safe, axis=0)

    def followers(self, settled_lane: np.ndarray) -> np.ndarray:
        """Vehicles behind the ego in the lane it holds without moving laterally, ``(B, n)``.

        They are left out of C3: being rear-ended while wholly in one's lane is the follower's
        fault (the env's ``collision_at_fault`` uses the same rule), and no action of the ego
        could prevent it under a worst-case prediction of the follower.
        """
        return ~self.others.ahead & (self.others.lane[None, :] == settled_lane[:, None])

    def _gaps(self, k0: int, xs: np.ndarray) -> np.ndarray:
        """Bumper gap lower bound to every vehicle at sub-steps k0+1 .. k0+K, ``(n, K, B)``."""
        steps = slice(k0 + 1, k0 + 1 + len(xs))
        low, high = self.others.low_t[:, steps, None], self.others.high_t[:, steps, None]
        return np.maximum(np.maximum(low - xs, xs - high), 0.0) - self._reach

    def _watched(self, lats: np.ndarray, settled_lane: np.ndarray) -> np.ndarray:
        """The vehicles C3 watches at each sub-step, ``(n, K, B)``: lane overlapped, not a follower.

        :param settled_lane: ``(B,)``, or ``(K, B)`` when it changes between sub-steps
        """
        p = self.p
        half = 0.5 * p.vehicle_width
        in_right = lats - half < 0.5 * p.lane_width  # (K, B)
        in_left = lats + half > 0.5 * p.lane_width
        overlapped = np.where(self._right_column, in_right, in_left)
        settled = settled_lane if settled_lane.ndim == 2 else settled_lane[None, :]
        follower = self._behind[:, :, None] & (self._lane_column[:, :, None] == settled)  # (n, 1|K, B)
        return overlapped & ~follower

    def violations(self, k0: int, xs: np.ndarray, lats: np.ndarray, settled_lane: np.ndarray) -> np.ndarray:
        """C1 or C3 violated at each sub-step k0+1 .. k0+K: ``(K, B)`` bool; xs, lats ``(K, B)``.

        :param settled_lane: per hypothesis, the lane held without lateral motion over the
            period, or -1 while changing lanes, ``(B,)`` (or ``(K, B)``, per sub-step)
        """
        p = self.p
        if self.others.n == 0:
            return np.zeros(xs.shape, dtype=bool)
        close = self._watched(lats, settled_lane) & (self._gaps(k0, xs) < p.collision_margin)
        bad = np.logical_or.reduce(close, axis=0)
        if len(self._lead):
            steps = slice(k0 + 1, k0 + 1 + len(xs))
            low = self.others.low_t[self._lead, steps, None]
            high = self.others.high_t[self._lead, steps, None]
            lead_gap = low - xs - self._reach[self._lead]
            near = (lats < 0.5 * p.lane_width) & (high >= xs) & (lead_gap < p.d_safe)
            bad |= np.logical_or.reduce(near, axis=0)
        return bad

    def violated(self, k0: int, xs: np.ndarray, lats: np.ndarray, settled_lane: np.ndarray) -> np.ndarray:
        """C1 or C3 violated over sub-steps k0+1 .. k0+K: (B,) bool; xs, lats ``(K, B)``.

        :param settled_lane: per hypothesis, the lane held without lateral motion over the
            period, or -1 while changing lanes, ``(B,)``
        """
        return np.logical_or.reduce(self.violations(k0, xs, lats, settled_lane), axis=0)

    def clearance(self, k0: int, xs: np.ndarray, lats: np.ndarray, settled_lane: np.ndarray) -> np.ndarray:
        """Smallest signed bumper gap [m] to a vehicle that C3 watches over the period, ``(B,)``.

        Signed by the side the vehicle was on at the decision: driving into (or through) a
        vehicle ahead makes the gap ever more negative, so deeper collisions rank worse.
        """
        b = xs.shape[1]
        if self.others.n == 0:
            return np.full(b, np.inf)
        steps = slice(k0 + 1, k0 + 1 + len(xs))
        low, high = self.others.low_t[:, steps, None], self.others.high_t[:, steps, None]
        signed = np.where(self._behind[:, :, None], xs - high, low - xs) - self._reach
        gap = np.where(self._watched(lats, settled_lane), signed, np.inf)
        return np.minimum.reduce(gap.reshape(-1, b), axis=0)


def action_labels(modes: list[int], start: int) -> list[str]:
    """HMDP action names of a mode sequence starting from mode ``start``."""
    from hmdp_gym.hmdp import action_for

    labels, current = [], Mode(start)
    for m in modes:
        action = action_for(current, Mode(m))
        labels.append(Action(action).label if action is not None else "?")
        current = Mode(m)
    return labels
