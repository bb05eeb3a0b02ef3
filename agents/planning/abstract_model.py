"""The abstract models the planners predict with (paper eqs. exaegomodel, accupdate, yupdate,
exasurroundingmodel), batched in numpy over many hypotheses at once.

* :class:`EgoBatch`: B copies of the ego, each with its own mode history: longitudinal double
  integrator with the mode's acceleration (the same step as the env's ideal low level) and the
  quintic lateral reference, stepped at the low-level period T_l.
* :class:`~agents.planning.prediction.OthersPrediction` (``prediction.py``): the surrounding
  vehicles.
* :class:`~agents.planning.constraints.Constraints` (``constraints.py``): the safety
  constraints of paper 5.1.3 plus a collision check.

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

from hmdp_gym.constants import COMPLETE_TOLERANCE, ELAPSED_DECIMALS, MAX_SPEED
from hmdp_gym.ego import longitudinal_step
from hmdp_gym.hmdp import GUARDED_RECOVER, TRANSITIONS, Action, Mode, mode_acceleration
from hmdp_gym.observation import Scene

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


def action_labels(modes: list[int], start: int) -> list[str]:
    """HMDP action names of a mode sequence starting from mode ``start``."""
    from hmdp_gym.hmdp import action_for

    labels, current = [], Mode(start)
    for m in modes:
        action = action_for(current, Mode(m))
        labels.append(Action(action).label if action is not None else "?")
        current = Mode(m)
    return labels
