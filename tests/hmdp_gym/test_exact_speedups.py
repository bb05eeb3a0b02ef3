"""The world's compiled models give the bits of their plain formulation: each against a reference.

Each model (the IDM, braking, the longitudinal step, the bicycle step, the lateral path and its
timing, the observed vehicles, collisions) is one compiled function that the env, the traffic
and the planners call. The golden episodes (``test_env_golden.py``) pin whole trajectories; here
every model meets a plain numpy or Python version of its arithmetic (kept below, the only place
such references live) on drawn inputs, ties and signed zeros included.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hmdp_gym import elementary
from hmdp_gym.bicycle import bicycle_step
from hmdp_gym.braking import (
    LEADER_MAX_DECELERATION,
    STOP_MARGIN,
    braking_acceleration,
    emergency_acceleration,
)
from hmdp_gym.collision import first_hit
from hmdp_gym.constants import ELAPSED_DECIMALS, MAX_SPEED, MIN_SPEED, VEHICLE_LENGTH
from hmdp_gym.ego import LateralManoeuvre
from hmdp_gym.idm import COMFORT_DECELERATION, JAM_DISTANCE, TIME_HEADWAY, idm_acceleration
from hmdp_gym.lateral import manoeuvre_time
from hmdp_gym.longitudinal import longitudinal_step
from hmdp_gym.observation import N_EGO, N_VEHICLE, encode


def same_bits(a, b) -> bool:
    return np.asarray(a, dtype=float).tobytes() == np.asarray(b, dtype=float).tobytes()


# ---------------------------------------------------------------- the reference formulations
def manoeuvre_time_reference(t, start):
    return np.round(np.asarray(t, dtype=float) - start, ELAPSED_DECIMALS)


def quintic_reference(s):
    s = np.clip(s, 0.0, 1.0)
    return s * s * s * (10.0 - 15.0 * s + 6.0 * (s * s))


def quintic_rate_reference(s):
    inside = (np.asarray(s) >= 0.0) & (np.asarray(s) <= 1.0)
    return np.where(inside, 30.0 * (s * s) * ((1.0 - s) * (1.0 - s)), 0.0)


def lateral_reference(m: LateralManoeuvre, t):
    """LateralManoeuvre.lat and lat_rate in numpy (a float t gives numpy scalars)."""
    s = manoeuvre_time_reference(t, m.start_time) / m.duration
    lat = m.start_lat + (m.target_lat - m.start_lat) * quintic_reference(s)
    return lat, (m.target_lat - m.start_lat) * quintic_rate_reference(s) / m.duration


def bicycle_reference(state, steering, acceleration, dt):
    x, lat, heading, speed = state.tolist()
    beta = elementary.atan(0.5 * elementary.tan(steering))
    x = x + speed * elementary.cos(heading + beta) * dt
    lat = lat + speed * elementary.sin(heading + beta) * dt
    heading = heading + speed * elementary.sin(beta) / (VEHICLE_LENGTH / 2) * dt
    speed = min(max(speed + acceleration * dt, MIN_SPEED), MAX_SPEED)
    return np.array([x, lat, heading, speed])


def longitudinal_reference(x, v, a, dt):
    """The ideal longitudinal step in numpy arrays: exact double integrator, standstill stop."""
    x, v, a = (np.asarray(value, dtype=float) for value in (x, v, a))
    a = np.where(a > 0.0, np.minimum(a, (MAX_SPEED - v) / dt), a)
    stops = (a < 0.0) & (v + a * dt < 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_move = np.where(stops, v / -a, dt)
    x_next = x + v * t_move + 0.5 * a * (t_move * t_move)
    v_next = np.where(stops, 0.0, v + a * dt)
    return x_next, v_next, (v_next - v) / dt


def room_reference(gap, leader_speed):
    return (
        np.asarray(gap, dtype=float)
        - STOP_MARGIN
        + leader_speed * leader_speed / (2.0 * LEADER_MAX_DECELERATION)
    )


def braking_reference(speed, gap, leader_speed, de, emergency):
    speed, room = np.asarray(speed, dtype=float), room_reference(gap, leader_speed)
    with np.errstate(divide="ignore", invalid="ignore"):
        needed = np.where(room > 0.0, -(speed * speed) / (2.0 * room), emergency)
    return np.maximum(emergency, np.minimum(de, needed))


def emergency_reference(acceleration, speed, gap, leader_speed, dt, emergency):
    acceleration, speed = np.asarray(acceleration, dtype=float), np.asarray(speed, dtype=float)
    after = np.maximum(speed + acceleration * dt, 0.0)
    room = room_reference(gap, leader_speed) - 0.5 * (speed + after) * dt
    with np.errstate(divide="ignore", invalid="ignore"):
        late = (room <= 0.0) | (after * after > 2.0 * abs(emergency) * room)
    return np.where(late & (speed > 0.0), np.minimum(acceleration, emergency), acceleration)


def idm_reference(speed, target, gap, lead_speed, acc_max, brake):
    """The IDM as numpy arrays of one element compute it (numpy's maximum / minimum rules)."""
    v = np.maximum(np.array([speed]), 0.0)
    ratio = v / np.maximum(target, 1e-3)
    acc = acc_max * (1.0 - (ratio * ratio) * (ratio * ratio))
    desired = (
        JAM_DISTANCE
        + v * TIME_HEADWAY
        + v * (v - lead_speed) / (2.0 * np.sqrt(acc_max * COMFORT_DECELERATION))
    )
    interaction = desired / np.maximum(gap, 1e-2)
    acc = acc - acc_max * (interaction * interaction)
    return float(np.minimum(np.maximum(acc, -brake), acc_max)[0])


def observed_reference(dx, lat, perception_distance, count):
    in_range = np.flatnonzero(np.abs(dx) <= perception_distance)
    by_distance = in_range[np.argsort(np.abs(dx[in_range]), kind="stable")]
    lane = np.rint(lat[by_distance] / 3.8)
    ahead = dx[by_distance] >= 0.0
    chosen: list[int] = []
    for lane_mask in (lane == 0, lane == 1):
        for side in (ahead, ~ahead):
            first = np.flatnonzero(lane_mask & side)
            if first.size:
                chosen.append(int(by_distance[first[0]]))
    chosen = chosen[:count]
    for index in by_distance:
        if len(chosen) >= count:
            break
        if index not in chosen:
            chosen.append(int(index))
    chosen_array = np.array(chosen, dtype=np.int64)
    return chosen_array[np.argsort(np.abs(dx[chosen_array]), kind="stable")]


def first_hit_reference(ego, ego_size, rows):
    """collision.first_hit in Python, as it was (separating axes over corner lists)."""
    ego_x, ego_lat, heading = ego[0], ego[1], ego[2]
    ego_length, ego_width = ego_size
    c, s = elementary.cos(heading), elementary.sin(heading)
    for index, x, lat, length, width in rows:
        dx, dy = x - ego_x, lat - ego_lat
        reach = 0.5 * (ego_length + ego_width + length + width)
        if not (abs(dx) < reach and abs(dy) < reach):
            continue
        hl, hw = 0.5 * ego_length, 0.5 * ego_width
        ego_corners = [
            (c * a - s * b, s * a + c * b) for a, b in ((hl, hw), (hl, -hw), (-hl, hw), (-hl, -hw))
        ]
        hl, hw = 0.5 * length, 0.5 * width
        other = [(dx + a, dy + b) for a, b in ((hl, hw), (hl, -hw), (-hl, hw), (-hl, -hw))]
        apart = False
        for ax, ay in ((1.0, 0.0), (0.0, 1.0), (c, s), (-s, c)):
            p1 = [ax * x1 + ay * y1 for x1, y1 in ego_corners]
            p2 = [ax * x2 + ay * y2 for x2, y2 in other]
            apart = apart or max(p1) <= min(p2) or max(p2) <= min(p1)
        if not apart:
            return index
    return None


# ---------------------------------------------------------------- strategies
times = st.floats(0.0, 30.0, allow_nan=False)
decis = st.integers(0, 300).map(lambda k: k / 10)  # on the T_l grid, where ties happen
speeds = st.one_of(st.floats(0.0, 45.0), st.sampled_from([0.0, 0.4, 10.0, 45.0]))
gaps = st.one_of(st.floats(-3.0, 200.0), st.just(math.inf), st.sampled_from([0.0, 2.0]))


@settings(max_examples=300, deadline=None)
@given(st.one_of(times, decis), st.one_of(times, decis))
def test_manoeuvre_time_on_floats(t, start):
    assert same_bits(manoeuvre_time(t, start), manoeuvre_time_reference(t, start))


@settings(max_examples=300, deadline=None)
@given(
    st.floats(-1.0, 4.8),
    st.sampled_from([0.0, 3.8]),
    st.one_of(times, decis),
    st.floats(0.05, 2.4),
    st.lists(
        st.one_of(st.floats(-0.5, 3.0), st.integers(0, 30).map(lambda k: k / 10)), min_size=1, max_size=6
    ),
)
def test_the_quintic_reference_on_floats_and_arrays(start_lat, target_lat, start, duration, offsets):
    m = LateralManoeuvre(start_lat, target_lat, start, duration)
    for offset in offsets:  # a float time: Python floats
        lat, rate = lateral_reference(m, start + offset)
        assert same_bits(m.lat(start + offset), lat) and same_bits(m.lat_rate(start + offset), rate)
    t = start + np.array(offsets)  # an array: the compiled profile
    lat, rate = lateral_reference(m, t)
    assert same_bits(m.profile(t)[0], lat) and same_bits(m.profile(t)[1], rate)


@settings(max_examples=300, deadline=None)
@given(speeds, gaps, speeds, st.sampled_from([-4.0, -3.0]), st.sampled_from([-8.0, -6.0]))
def test_braking_on_floats(speed, gap, leader_speed, de, emergency):
    expected = braking_reference(speed, gap, leader_speed, de, emergency)
    assert same_bits(braking_acceleration(speed, gap, leader_speed, de, emergency), expected)


@settings(max_examples=300, deadline=None)
@given(st.sampled_from([-4.0, 0.0, 4.0, -8.0]), speeds, gaps, speeds, st.sampled_from([-8.0, -6.0]))
def test_emergency_braking_on_floats(acceleration, speed, gap, leader_speed, emergency):
    expected = emergency_reference(acceleration, speed, gap, leader_speed, 0.1, emergency)
    assert same_bits(emergency_acceleration(acceleration, speed, gap, leader_speed, 0.1, emergency), expected)


@settings(max_examples=300, deadline=None)
@given(st.floats(-1e3, 1e3), speeds, st.one_of(st.floats(-10.0, 10.0), st.sampled_from([-4.0, 0.0, 4.0])))
def test_the_ideal_longitudinal_step_on_floats(x, v, acc):
    expected = longitudinal_reference(x, v, acc, 0.1)
    assert all(same_bits(a, b) for a, b in zip(longitudinal_step(x, v, acc, 0.1), expected, strict=True))


@settings(max_examples=300, deadline=None)
@given(speeds, st.floats(1e-3, 45.0), gaps, speeds, st.sampled_from([3.0, 8.0]), st.sampled_from([8.0, 9.0]))
def test_idm_on_floats(speed, target, gap, lead_speed, acc_max, brake):
    expected = idm_reference(speed, target, gap, lead_speed, acc_max, brake)
    assert same_bits(idm_acceleration(speed, target, gap, lead_speed, acc_max, brake), expected)
    assert same_bits(idm_acceleration.py_func(speed, target, gap, lead_speed, acc_max, brake), expected)


@settings(max_examples=300, deadline=None)
@given(
    st.tuples(st.floats(-100, 100), st.floats(-1.0, 4.8), st.floats(-0.3, 0.3), speeds),
    st.floats(-0.5, 0.5),
    st.floats(-8.0, 6.0),
)
def test_the_bicycle_step_on_floats(state, steering, acceleration):
    state = np.array(state)
    assert same_bits(
        bicycle_step(*state, steering, acceleration, 0.1),
        bicycle_reference(state, steering, acceleration, 0.1),
    )


vehicles = st.lists(
    st.tuples(
        st.one_of(st.floats(-250.0, 250.0), st.integers(-25, 25).map(lambda k: k * 10.0)),
        st.sampled_from([0.0, 3.8]),
        speeds,
        st.floats(-9.0, 9.0),
        st.sampled_from([4.0, 5.0, 12.0]),
    ),
    max_size=14,
)


@settings(max_examples=300, deadline=None)
@given(vehicles, st.floats(-5.0, 5.0), st.integers(1, 10))
def test_the_observed_vehicles(rows, ego_x, count):
    others = np.array([row[:4] for row in rows]).reshape(-1, 4)
    lengths = np.array([row[4] for row in rows])
    obs = encode(np.array([ego_x, 0.4, 0.0, 20.0]), 0, (0.0, 0.0, 0.0), 0, 0.0, others, lengths, count, 200.0)
    rows_got = obs[N_EGO:].reshape(count, N_VEHICLE)
    near = observed_reference(others[:, 0] - ego_x, others[:, 1], 200.0, count) if len(others) else []
    assert int(rows_got[:, 0].sum()) == len(near)
    for k, j in enumerate(near):
        expected = [
            1.0,
            others[j, 0] - ego_x,
            others[j, 1] - 0.4,
            others[j, 2] - 20.0,
            others[j, 3],
            lengths[j],
            0.0,  # lateral speed (none given)
            2.5,  # width (the default)
        ]
        assert same_bits(rows_got[k], expected)


@settings(max_examples=300, deadline=None)
@given(
    st.tuples(st.floats(-8.0, 8.0), st.floats(-2.0, 6.0), st.floats(-0.6, 0.6)),
    st.lists(
        st.tuples(
            st.floats(-9.0, 9.0), st.sampled_from([0.0, 3.8]), st.floats(3.0, 15.0), st.floats(1.5, 3.0)
        ),
        max_size=8,
    ),
)
def test_first_hit(ego, others):
    rows = [(i, x, lat, length, width) for i, (x, lat, length, width) in enumerate(others)]
    expected = first_hit_reference((*ego, 20.0), (VEHICLE_LENGTH, 2.5), rows)
    columns = np.array([row[1:] for row in rows]).reshape(-1, 4).T
    x, lat, length, width = columns
    got = first_hit(
        np.array([*ego, 20.0]),
        VEHICLE_LENGTH,
        2.5,
        np.arange(len(rows)),
        x,
        lat,
        np.zeros(len(rows)),
        length,
        width,
    )
    assert (None if got < 0 else got) == expected
