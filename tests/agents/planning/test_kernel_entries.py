"""The kernels' entries and the compiled code that replaces numpy's give what they replace, to the bit.

The planners call their kernels through ``*_entry`` functions that take plain tuples (numba types
those fast); here each entry's results are compared with the kernel's on named data. The
prediction's double integrator and :func:`agents.planning.rule_based.interpolate` are compared
with the numpy expressions they stand for.
"""

from __future__ import annotations

from dataclasses import replace

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym
from agents import make_agent
from agents.planning import ego_kernels as ego
from agents.planning import fail_safe_kernels
from agents.planning import safe_search_kernels as safe_kernels
from agents.planning import search_kernels as kernels
from agents.planning.abstract_model import ALLOWED, RECOVER_GUARDED
from agents.planning.gap_acceptance import GapAcceptancePolicy
from agents.planning.prediction import OthersPrediction
from agents.planning.rule_based import (
    QUINTIC_FRACTION,
    QUINTIC_PROGRESS,
    interpolate,
    rule_mode,
    rule_mode_entry,
    rule_policy,
)
from hmdp_gym.constants import MAX_SPEED

from .test_abstract_models import P, random_scene


def _bits(arrays) -> list[bytes]:
    return [np.ascontiguousarray(a).tobytes() for a in arrays]


def _numpy_double_integrator(x0, v0, a, times, accelerate_for):
    """The prediction's double integrator as numpy computes it on the whole table ``(K + 1, n)``."""
    t1 = np.minimum(times, accelerate_for)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_limit = np.where(a < 0.0, v0 / -a, np.where(a > 0.0, (MAX_SPEED - v0) / a, np.inf))
    t_move = np.minimum(t1, np.maximum(t_limit, 0.0))
    x = x0 + v0 * t_move + 0.5 * a * (t_move * t_move)
    v_end = v0 + a * t_move
    return x + v_end * (times - t_move), np.broadcast_to(v_end, x.shape)


@pytest.mark.parametrize("prediction", ["constant-acceleration", "interval"])
def test_the_prediction_is_numpys_double_integrator_to_the_bit(prediction):
    rng = np.random.default_rng(5)
    edges = np.array([0.0, -0.0, 1e-300, -1e-300, 1e-12, -6.0, 6.0, MAX_SPEED, 44.999999])
    for _ in range(300):
        scene = random_scene(rng)
        n = len(scene.dx)
        pick = rng.random(n) < 0.3  # exact zeros, tiny values and the speed limit, now and then
        acc = np.where(pick, rng.choice(edges, n), scene.others_acceleration)
        scene = replace(scene, others_acceleration=acc)
        steps = int(rng.choice([0, 1, 40, 176]))
        duration, hold = float(rng.choice([0.0, 0.05, 1.6, np.inf])), float(rng.choice([0.1, 1.6, np.inf]))
        others = OthersPrediction(scene, P, steps, prediction, (-6.0, 6.0), duration, hold)
        times = P.dt * np.arange(steps + 1)[:, None]
        x0, v0, a = scene.dx[None, :], scene.others_speed[None, :], acc[None, :]
        if prediction == "constant-acceleration":
            low = high = _numpy_double_integrator(x0, v0, a, times, hold)
        else:
            low = _numpy_double_integrator(x0, v0, np.minimum(a, -6.0), times, duration)
            high = _numpy_double_integrator(x0, v0, np.maximum(a, 6.0), times, duration)
        tables = others.tables()
        expected = [low[0].T, high[0].T, low[1].T, high[1].T]
        assert _bits(tables[:4]) == _bits(expected)
        assert _bits([others.low, others.v_high]) == _bits([low[0], high[1]])


def test_interpolate_is_np_interp_to_the_bit():
    rng = np.random.default_rng(6)
    xs = np.concatenate(
        [rng.random(20000), QUINTIC_FRACTION, np.nextafter(QUINTIC_FRACTION, 2.0), [-1.0, -0.0, 2.0, np.nan]]
    )
    fast = np.array([interpolate(x, QUINTIC_FRACTION, QUINTIC_PROGRESS) for x in xs])
    assert fast.tobytes() == np.interp(xs, QUINTIC_FRACTION, QUINTIC_PROGRESS).tobytes()


def _same(plain, named) -> bool:
    """Two kernels' results are equal to the bit (arrays by their bytes)."""

    def bits(value):
        if not isinstance(value, np.ndarray):
            return value
        if value.dtype.names:  # field by field: a record's padding is not written
            return [np.ascontiguousarray(value[name]).tobytes() for name in value.dtype.names]
        return np.ascontiguousarray(value).tobytes()

    plain, named = (plain, named) if isinstance(plain, tuple) else ((plain,), (named,))
    return [bits(v) for v in plain] == [bits(v) for v in named]


def test_the_entries_give_what_the_kernels_give():
    rng = np.random.default_rng(7)
    env = gym.make(hmdp_gym.ENV_ID)
    mpc, safe = make_agent("hmdp-mpc", env), make_agent("hmdp-mpc-safe", env)
    model = mpc.params.search_model(mpc._cost, mpc._goal_cost)
    safe_model = safe.params.search_model(safe._cost, safe._goal_cost)
    rule, gap = rule_policy(respect_d_safe=True), GapAcceptancePolicy(*safe._policy)
    steps = (mpc.horizon + mpc.rollout_steps) * P.substeps
    for _ in range(40):
        scene = random_scene(rng)
        tables = OthersPrediction(scene, P, steps).tables()
        row, root = ego.ego_row(scene, P), ego.from_scene(scene, P)
        named = kernels.expand(root, 4, True, tables, model)  # pruned: no clearances written
        assert _same(kernels.expand_entry(row, 4, True, tuple(tables), tuple(model))[:4], named[:4])
        plain = kernels.expand_entry(row, 4, False, tuple(tables), tuple(model))
        assert _same(plain, kernels.expand(root, 4, False, tables, model))
        leaves, running = named[0], named[2]
        for entry, policy in ((kernels.rule_rollouts_entry, rule), (kernels.gap_rollouts_entry, gap)):
            plain = entry(leaves, running, 4, 40, tuple(tables), tuple(model), tuple(policy))
            assert _same(plain, kernels.rollouts(leaves, running, 4, 40, tables, model, policy))
        plain = kernels.safe_stops_entry(leaves, 4, 40, tuple(tables), tuple(model))
        assert _same(plain, kernels.safe_stops(leaves, 4, 40, tables, model))
        plain = rule_mode_entry(row.copy(), 0, tuple(tables), tuple(model), tuple(rule))
        assert plain == rule_mode(root.copy(), 0, tables, model, rule)
        safe.check.prepare(scene)
        inputs = safe.check.inputs
        plain = safe_kernels.expand_safe_entry(
            row, 4, True, tuple(tables), tuple(safe_model), *inputs.fields()
        )
        named = safe_kernels.expand_safe(root, 4, True, tables, safe_model, *inputs)
        fallbacks = [[f[:c].tolist() for f, c in zip(out[4], out[5], strict=True)] for out in (plain, named)]
        assert fallbacks[0] == fallbacks[1]  # the rows' ends past their counts are not written
        assert _same(plain[:4] + plain[5:], named[:4] + named[5:])
        plain = fail_safe_kernels.safe_modes_entry(row.copy(), *inputs.fields(), ALLOWED, RECOVER_GUARDED)
        assert _same(plain, fail_safe_kernels.safe_modes(root.copy(), *inputs, ALLOWED, RECOVER_GUARDED))
