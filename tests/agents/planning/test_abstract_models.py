"""The planner's fast models against straightforward scalar references.

The compiled kernels of :mod:`agents.planning.ego_kernels`, :mod:`agents.planning.prediction`,
:mod:`agents.planning.rule_based` and :mod:`agents.planning.search_kernels` are written for speed
(one hypothesis record at a time, vehicle-major tables, branch and bound with early exits). Each
test here recomputes the same quantity one hypothesis, one vehicle and one T_l step at a time,
the obvious way, and demands agreement: exactly where the fast code claims it, to 1e-9 elsewhere.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np
import pytest

import hmdp_gym  # noqa: F401  (registers the env)
from agents import make_agent
from agents.planning import ego_kernels as ego
from agents.planning import search_kernels as kernels
from agents.planning.abstract_model import ALLOWED, RECOVER_GUARDED, parameters_from_config
from agents.planning.prediction import OthersPrediction
from agents.planning.rule_based import crossing_time, mss, rule_mode, rule_policy
from hmdp_gym.constants import MAX_SPEED, VEHICLE_LENGTH
from hmdp_gym.ego import ModeReference
from hmdp_gym.hmdp import Mode, allowed_modes
from hmdp_gym.lateral import quintic
from hmdp_gym.longitudinal import longitudinal_step
from hmdp_gym.observation import Scene

CONFIG = gym.make("hmdp-lane-change-v0").unwrapped.config
P = parameters_from_config(CONFIG)
W = P.lane_width
MODEL = P.search_model()  # the parameters as the kernels take them


def random_scene(rng: np.random.Generator, n: int | None = None, manoeuvre: bool = True) -> Scene:
    """An observation as the planner decodes it: ego state (possibly mid-change) and n vehicles,
    half the time all 5 m long, else of random lengths (cars to trucks)."""
    n = int(rng.integers(0, 7)) if n is None else n
    mode = Mode(int(rng.integers(0, 5))) if manoeuvre else Mode(int(rng.choice([0, 1, 3])))
    lane, lat, elapsed, duration, start = 0, 0.0, 0.0, 0.0, 0.0
    if mode in (Mode.QLC, Mode.RETURN):
        start = float(rng.uniform(0.0, W))
        target = W if mode == Mode.QLC else 0.0
        duration = P.t_qlc * abs(target - start) / W
        elapsed = float(rng.uniform(0.0, duration + 0.5))
        lat = start + (target - start) * float(quintic(min(elapsed / max(duration, 1e-9), 1.0)))
        lane = int(rng.random() < 0.3) if mode == Mode.RETURN else 0
    elif rng.random() < 0.2:
        lane, lat = 1, W
    lanes = rng.integers(0, 2, n)
    dx = rng.uniform(-80.0, 120.0, n)
    dx = np.where(np.abs(dx) < 6.0, dx + np.sign(dx + 1e-9) * 8.0, dx)
    return Scene(
        lat=lat,
        speed=float(rng.uniform(0.0, 40.0)),
        acceleration=0.0,
        mode=mode,
        lc_elapsed=elapsed,
        lc_duration=duration,
        lc_start_lat=start,
        ref_lane=lane,
        dx=dx,
        dy=lanes * W - lat,
        dv=rng.uniform(-15.0, 15.0, n),
        others_acceleration=rng.uniform(-3.0, 3.0, n),
        others_length=np.full(n, VEHICLE_LENGTH) if rng.random() < 0.5 else rng.uniform(3.5, 15.0, n),
    )


def reach(lengths: np.ndarray, j: int) -> float:
    """Centre distance at which vehicle j's bumper touches the ego's [m]."""
    return 0.5 * (VEHICLE_LENGTH + lengths[j])


# ----------------------------------------------------------------------------- ego dynamics
def test_ego_kernels_step_as_the_envs_ideal_low_level():
    """The ego rows over random mode sequences == hmdp_gym.ego.ModeReference + longitudinal_step,
    one T_l step at a time: the modes f allows, x and v exactly, the lateral reference to 1e-9.
    Speeds are drawn near 0 and near MAX_SPEED so stops and the speed cap happen mid-period."""
    rng = np.random.default_rng(0)
    b, periods = 60, 12
    v0 = np.concatenate(
        [rng.uniform(0.0, 3.0, 20), rng.uniform(38.0, MAX_SPEED, 20), rng.uniform(0.0, 45.0, 20)]
    )
    rows = np.zeros(b, dtype=ego.EGO_STATE)
    rows["x"], rows["speed"] = rng.uniform(-5.0, 5.0, b), v0
    refs = [ModeReference(W, P.t_qlc, P.de, P.ac) for _ in range(b)]
    x, v = rows["x"].copy(), v0.copy()
    mask, xs, lats = np.zeros(5, dtype=bool), np.empty((P.substeps, b)), np.empty((P.substeps, b))
    t = 0.0
    for _ in range(periods):
        for i, ref in enumerate(refs):
            ego.allowed(rows[i], ALLOWED, RECOVER_GUARDED, W, mask)
            ref.update(t)
            expected = np.flatnonzero(allowed_modes(ref.mode, ref.lateral_complete(t), ref.at_target(t)))
            assert set(np.flatnonzero(mask)) == set(expected)
            mode = int(rng.choice(expected))
            ref.start(Mode(mode), t)
            ego.switch(rows[i], mode, W, P.t_qlc)
            ego.advance(rows[i], P.substeps, P.dt, MODEL.acceleration, W, xs[:, i], lats[:, i])
        for k in range(P.substeps):
            t_next = t + (k + 1) * P.dt
            acc = np.array([ref.acceleration for ref in refs])
            stepped = [longitudinal_step(x[i], v[i], acc[i], P.dt) for i in range(b)]
            x, v = np.array([s[0] for s in stepped]), np.array([s[1] for s in stepped])
            assert np.array_equal(xs[k], x), "x is bit-identical to stepping"
            lat = np.array([float(ref.lat(t_next)) for ref in refs])
            np.testing.assert_allclose(lats[k], lat, atol=1e-9)
        t += P.period
        assert np.array_equal(rows["speed"], v)
    assert (v == 0.0).any() and np.isclose(v, MAX_SPEED).any(), "stops and the cap were exercised"


# ----------------------------------------------------------------------------- others
@pytest.mark.parametrize("prediction", ["constant-acceleration", "interval"])
def test_others_prediction_is_a_stepped_double_integrator(prediction):
    rng = np.random.default_rng(1)
    scene = random_scene(rng, n=8)
    steps = 60
    others = OthersPrediction(scene, P, steps, prediction, (-6.0, 6.0), 1.6)
    bounds = [("low", others.a_low), ("high", others.a_high)]
    for name, acc in bounds:
        for j in range(others.n):
            x, v = scene.dx[j], scene.others_speed[j]
            for k in range(steps + 1):
                assert getattr(others, name)[k, j] == pytest.approx(x, abs=1e-9)
                t = k * P.dt
                a = acc[j] if (prediction == "constant-acceleration" or t < 1.6 - 1e-12) else 0.0
                # One exact T_l step of a double integrator held in [0, MAX_SPEED].
                limit = -v / a if a < 0 else (MAX_SPEED - v) / a if a > 0 else math.inf
                move = min(P.dt, max(limit, 0.0))
                x += v * P.dt + 0.5 * a * move**2 + a * move * (P.dt - move)
                v = min(max(v + a * move, 0.0), MAX_SPEED)


# ----------------------------------------------------------------------------- minimum safety spacing
def test_mss_is_the_maximum_over_the_window():
    rng = np.random.default_rng(2)
    dv, da = rng.uniform(-15.0, 15.0, 400), rng.uniform(-8.0, 8.0, 400)
    t0 = rng.uniform(0.0, 1.5, 400)
    t1 = t0 + rng.uniform(0.0, 2.5, 400)
    fast = [mss(*args) for args in zip(dv, da, t0, t1, strict=True)]
    for i in range(len(dv)):
        t = np.linspace(t0[i], t1[i], 20001)
        brute = max(float(np.max(dv[i] * t + 0.5 * da[i] * t**2)), 0.0)
        assert brute - 1e-9 <= fast[i] <= brute + 1e-6


# ----------------------------------------------------------------------------- the rule
def ref_lat(e: dict) -> float:
    if not e["manoeuvring"]:
        return e["lane"] * W
    s = e["elapsed"] / e["duration"] if e["duration"] > 0 else 1.0
    return e["start_lat"] + (e["target_lat"] - e["start_lat"]) * float(quintic(s))


def ref_baseline(e: dict, k: int, others: OthersPrediction, lengths: np.ndarray, respect_d_safe: bool) -> int:
    """Zhang's rule with Jula's MSS for one hypothesis, vehicle by vehicle (``lengths`` [m])."""
    lat = ref_lat(e)
    complete = e["manoeuvring"] and e["elapsed"] >= e["duration"] - 1e-9
    if complete:  # settle
        e["lane"] = int(e["target_lat"] > 0.5 * W)
        e["manoeuvring"] = e["mode"] in (Mode.QLC, Mode.RETURN)
    if e["lane"] == 1 and (not e["manoeuvring"] or e["target_lat"] > 0):
        return Mode.CRUISE
    if e["mode"] == Mode.QLC:
        return Mode.CRUISE if complete else Mode.QLC
    x, v = e["x"], e["speed"]
    duration = P.t_qlc * max(W - lat, 0.0) / W
    t_c = crossing_time(lat, MODEL, rule_policy(respect_d_safe))
    ok, lead = True, None
    for lane, ahead in ((1, True), (1, False), (0, True)):
        best = None
        for j in range(others.n):
            if others.lane[j] != lane:
                continue
            dx = (others.low if ahead else others.high)[k, j] - x
            if (dx >= 0) == ahead and (best is None or abs(dx) < abs(best[1])):
                best = (j, dx)
        if best is None:
            continue
        j, dx = best
        gap = abs(dx) - reach(lengths, j)
        if ahead:
            v_j, a_j = others.v_low[k, j], others.a_low[j]
            dv, da = v - v_j, -a_j
        else:
            v_j, a_j = others.v_high[k, j], others.a_high[j]
            dv, da = v_j - v, a_j
        t0, t1 = (t_c, max(duration, t_c)) if lane == 1 else (0.0, t_c)
        ok &= bool(gap >= mss(dv, da, t0, t1))
        if lane == 0:
            lead = (gap, v_j, min(a_j, 0.0))
    if respect_d_safe:
        for j in range(others.n):
            if others.lane[j] == 1:
                dist = max(others.low[k, j] - x, x - others.high[k, j], 0.0) - reach(lengths, j)
                ok &= dist > P.d_safe
    initiate = ok and ALLOWED[e["mode"], Mode.QLC]
    if e["mode"] == Mode.RETURN:
        return Mode.QLC if initiate else (Mode.CRUISE if complete else Mode.RETURN)
    if initiate:
        return Mode.QLC
    if lead is None:
        return Mode.BRAKING
    gap, v_or, a_or = lead
    t_stop = v / -P.de
    travel = (
        min(v_or * t_stop + 0.5 * a_or * t_stop**2, v_or**2 / max(-2 * a_or, 1e-9))
        if a_or < 0
        else v_or * t_stop
    )
    can_stop = gap + max(travel, 0.0) - v**2 / (-2.0 * P.de) >= P.d_safe
    return Mode.BRAKING if can_stop else Mode.ACCELERATION


@pytest.mark.parametrize("prediction", ["constant-acceleration", "interval"])
def test_the_compiled_rule_matches_the_scalar_rule(prediction):
    rng = np.random.default_rng(3)
    checked = set()
    for _ in range(25):
        scene = random_scene(rng)
        others = OthersPrediction(scene, P, 40, prediction)
        # Many hypotheses: random positions, speeds and manoeuvre progress.
        b = 40
        rows = np.full(b, ego.from_scene(scene, P), dtype=ego.EGO_STATE)
        rows["x"], rows["speed"] = rng.uniform(-40.0, 40.0, b), rng.uniform(0.0, 40.0, b)
        rows["elapsed"] += rng.uniform(0.0, 1.0, b) * rows["manoeuvring"]
        k = int(rng.integers(0, 40))
        for respect in (True, False):
            states = [dict(zip(ego.EGO_STATE.names, row.item(), strict=True)) for row in rows]
            tables = others.tables()
            policy = rule_policy(respect)
            fast = [rule_mode(row.copy(), k, tables, MODEL, policy) for row in rows]
            slow = [ref_baseline(s, k, others, scene.others_length, respect) for s in states]
            assert fast == [int(m) for m in slow]
            checked.update(slow)
    assert checked == set(Mode), "every branch of the rule was exercised"


# ----------------------------------------------------------------------------- constraints
def test_constraints_match_a_vehicle_by_vehicle_check():
    rng = np.random.default_rng(4)
    half = 0.5 * P.vehicle_width
    for _ in range(30):
        scene = random_scene(rng, n=int(rng.integers(1, 8)))
        others = OthersPrediction(scene, P, 40, str(rng.choice(["constant-acceleration", "interval"])))
        b, k0 = 30, 4 * int(rng.integers(0, 8))
        xs = np.sort(rng.uniform(-60.0, 60.0, (P.substeps, b)), axis=0)
        lats = rng.uniform(-0.2, W + 0.2, (P.substeps, b))
        settled = rng.integers(-1, 2, b)
        tables = others.tables()
        for i in range(b):
            column = np.ascontiguousarray(xs[:, i]), np.ascontiguousarray(lats[:, i]), int(settled[i])
            fast = kernels.violated(k0, *column, tables, MODEL)
            clear = kernels.clearance(k0, *column, tables, MODEL)
            blocked = kernels.qlc_blocked(k0, xs[0, i], tables, P.d_safe)
            bad, gaps = False, [math.inf]
            for kk in range(P.substeps):
                x, lat, k = xs[kk, i], lats[kk, i], k0 + 1 + kk
                for j in range(others.n):
                    right = others.lane[j] == 0
                    overlapped = (lat - half < 0.5 * W) if right else (lat + half > 0.5 * W)
                    follower = not others.ahead[j] and others.lane[j] == settled[i]
                    r = reach(scene.others_length, j)
                    gap = max(others.low[k, j] - x, x - others.high[k, j], 0.0) - r
                    signed = (others.low[k, j] - x if others.ahead[j] else x - others.high[k, j]) - r
                    if overlapped and not follower:
                        bad |= gap < P.collision_margin
                        gaps.append(signed)
                    if right and others.ahead[j] and lat < 0.5 * W and others.high[k, j] >= x:
                        bad |= others.low[k, j] - x - r < P.d_safe
            assert fast == bad
            assert clear == min(gaps)
            near = [
                max(others.low[k0, j] - xs[0, i], xs[0, i] - others.high[k0, j], 0.0)
                - reach(scene.others_length, j)
                <= P.d_safe
                for j in range(others.n)
                if others.lane[j] == 1
            ]
            assert blocked == any(near)


# ----------------------------------------------------------------------------- branch and bound
def exhaustive_plan(agent, scene: Scene):
    """Every safe leaf rolled out by π̄ to the goal or the cap, stepwise, nothing pruned; on the
    way, the planner's lower bound on the cost to go is checked against the actual one."""
    p = agent.params
    others = OthersPrediction(
        scene, p, (agent.horizon + agent.rollout_steps) * p.substeps, agent.prediction,
        agent.acceleration_range, agent.interval_duration,
    )  # fmt: skip
    tables, model = others.tables(), p.search_model(agent._cost, agent._goal_cost)
    root = ego.from_scene(scene, p)
    leaves, sequences, running, goal_step, _, _ = kernels.expand(root, agent.horizon, True, tables, model)
    xs, lats = np.empty(p.substeps), np.empty(p.substeps)
    values, goals = [], []
    policy = rule_policy(respect_d_safe=True)
    for i in range(len(leaves)):
        e = leaves[i].copy()
        total, goal, k = 0.0, math.inf, agent.horizon * p.substeps
        bounds = []  # (cost so far, lower bound on the rest) at each step
        if ego.at_goal(e):
            goal = agent.horizon
        for step in range(agent.rollout_steps):
            if goal < math.inf:
                break
            bounds.append((total, kernels.cost_to_go_bound(e, model)))
            total += agent._cost[e["mode"]]
            mode = rule_mode(e, k, tables, model, policy)
            unsafe = mode == Mode.QLC and kernels.qlc_blocked(k, e["x"], tables, p.d_safe)
            ego.switch(e, mode, p.lane_width, p.t_qlc)
            settled = ego.advance(e, p.substeps, p.dt, model.acceleration, p.lane_width, xs, lats)
            if unsafe or kernels.violated(k, xs, lats, settled, tables, model):
                total = math.inf
                break
            if ego.at_goal(e):
                goal = agent.horizon + step + 1
            k += p.substeps
        if goal < math.inf and np.isfinite(total):
            assert all(bound <= total - before + 1e-9 for before, bound in bounds), "admissible bound"
        values.append(running[i] + (total if goal < math.inf else math.inf))
        goals.append(min(goal_step[i], goal))
    if not values or not np.isfinite(values).any():
        return None
    best = min(range(len(values)), key=lambda i: (values[i], goals[i], running[i], i))
    return sequences[best].tolist(), values[best], goals[best]


@pytest.mark.parametrize("prediction", ["constant-acceleration", "interval"])
def test_branch_and_bound_equals_exhaustive_evaluation(prediction):
    env = gym.make("hmdp-lane-change-v0")
    agent = make_agent("hmdp-mpc", env, prediction=prediction)
    rng = np.random.default_rng(5)
    feasible = 0
    for _ in range(16):
        scene = random_scene(rng, manoeuvre=rng.random() < 0.5)
        expected = exhaustive_plan(agent, scene)
        plan = agent.plan(scene)
        if expected is None:
            assert not plan.feasible
            continue
        feasible += 1
        assert plan.feasible
        assert (plan.modes, plan.value, plan.goal_step) == expected
    assert feasible >= 4
