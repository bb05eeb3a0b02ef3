"""The MPC tracking bounds of ``SafetyAssumptions`` cover what ``scripts/measure_tracking.py``
measures of the MPC low level, and the speeds below which the check verifies no lateral motion
are those where the MPC does not track a lane change."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from agents.planning.safety import SafetyAssumptions

SCRIPT = Path(__file__).resolve().parents[3] / "scripts" / "measure_tracking.py"
ASSUMED = SafetyAssumptions()


@pytest.fixture(scope="module")
def measure():
    spec = importlib.util.spec_from_file_location("measure_tracking", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module.measure


@pytest.mark.parametrize("speed", [8.0, 23.0, 33.0])
def test_the_stated_bounds_cover_the_measured_errors(measure, speed):
    m = measure(speed, 100)
    floor, gain, _ = m["longitudinal"]["braking"]
    assert m["lateral_plain"] <= ASSUMED.tracking_lateral
    assert m["c"] <= ASSUMED.tracking_reversal_gain
    assert floor <= ASSUMED.tracking_longitudinal and gain <= ASSUMED.tracking_longitudinal_gain
    assert m["longitudinal"]["behind"][0] <= ASSUMED.tracking_longitudinal_behind
    assert m["longitudinal"]["lane change"][2] * speed <= ASSUMED.tracking_lane_change
    assert m["longitudinal"]["reversal"][2] <= ASSUMED.tracking_reversal_longitudinal


def test_below_the_tracking_speeds_the_mpc_does_not_track_a_lane_change(measure):
    slow = measure(ASSUMED.tracking_speed - 1.0, 100)
    assert slow["lateral_plain"] > 10 * ASSUMED.tracking_lateral
    reversing = measure(ASSUMED.tracking_reversal_speed - 2.0, 100)
    assert reversing["longitudinal"]["reversal"][2] > 2 * ASSUMED.tracking_reversal_longitudinal
