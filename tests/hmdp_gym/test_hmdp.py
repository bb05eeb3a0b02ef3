"""The HMDP table of the manual (docs/hmdp.md): transition function f, Recover guards, costs, goal and mask."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from hmdp_gym import hmdp
from hmdp_gym.hmdp import Action, Mode

C, B, Q, A, R = Mode.CRUISE, Mode.BRAKING, Mode.QLC, Mode.ACCELERATION, Mode.RETURN
SPEED_UP, WAIT, INITIATE, RECOVER, ABANDON, MAINTAIN = Action

# The manual's table, written out independently of hmdp.TRANSITIONS: row = from, columns in Action order.
README_TABLE = {
    C: (A, B, Q, None, None, C),
    B: (A, B, Q, C, None, B),
    Q: (None, None, None, C, R, Q),
    A: (A, B, Q, C, None, A),
    R: (None, None, Q, C, None, R),
}


def test_paper_ids_and_labels():
    assert [m.paper_id for m in Mode] == [1, 2, 3, 4, 5]
    assert [a.paper_id for a in Action] == [6, 7, 8, 9, 10, 11]
    assert [m.label for m in Mode] == ["Cruise", "Braking", "QLC", "Acceleration", "Return"]
    assert [a.label for a in Action] == ["Speed up", "Wait", "Initiate", "Recover", "Abandon", "Maintain"]


@pytest.mark.parametrize("mode, action", list(itertools.product(Mode, Action)))
def test_transition_function_is_the_design_table(mode, action):
    assert hmdp.transition(mode, action) == README_TABLE[mode][action]


def test_action_for_labels_each_allowed_pair_once():
    for source, target in itertools.product(Mode, Mode):
        action = hmdp.action_for(source, target)
        if source == target:
            assert action == MAINTAIN
            continue
        matching = [a for a in Action if README_TABLE[source][a] == target]
        if matching:
            assert action in matching and hmdp.transition(source, action) == target
        else:
            assert action is None


def _expected_mask(mode: Mode, lateral_complete: bool, at_target: bool) -> np.ndarray:
    mask = np.zeros(5, dtype=bool)
    for action, target in enumerate(README_TABLE[mode]):
        if target is None:
            continue
        if action == RECOVER and mode in (Q, R) and not lateral_complete:
            continue  # the hybrid guard: the lateral path must be complete
        if target == Q and mode != Q and at_target:
            continue  # nothing left to change
        mask[target] = True
    return mask


@pytest.mark.parametrize(
    "mode, lateral_complete, at_target", list(itertools.product(Mode, (False, True), (False, True)))
)
def test_allowed_modes(mode, lateral_complete, at_target):
    mask = hmdp.allowed_modes(mode, lateral_complete, at_target)
    assert mask.dtype == bool and mask.shape == (5,)
    np.testing.assert_array_equal(mask, _expected_mask(mode, lateral_complete, at_target))
    assert mask[mode], "Maintain is always allowed"


def test_recover_guards():
    assert not hmdp.allowed_modes(Q, lateral_complete=False, at_target=False)[C]
    assert hmdp.allowed_modes(Q, lateral_complete=True, at_target=True)[C]
    assert not hmdp.allowed_modes(R, lateral_complete=False, at_target=False)[C]
    assert hmdp.allowed_modes(R, lateral_complete=True, at_target=False)[C]
    # Braking and Acceleration recover to Cruise with no guard.
    assert hmdp.allowed_modes(B, lateral_complete=False, at_target=False)[C]
    assert hmdp.allowed_modes(A, lateral_complete=False, at_target=False)[C]
    # A Return is carried through: no braking or acceleration from it.
    mask = hmdp.allowed_modes(R, lateral_complete=False, at_target=False)
    assert not mask[B] and not mask[A]


def test_costs_and_goal():
    costs = hmdp.DEFAULT_COSTS
    assert (costs["c1"], costs["c2"], costs["c3"], costs["c4"], costs["c5"]) == (0.0, 3.0, 2.0, 10.0, 5.0)
    assert hmdp.mode_cost(C, at_goal=True) == 0.0
    assert hmdp.mode_cost(C, at_goal=False) == costs["c0"] > 0.0
    for mode, key in ((B, "c2"), (Q, "c3"), (A, "c4"), (R, "c5")):
        assert hmdp.mode_cost(mode, at_goal=False) == hmdp.mode_cost(mode, at_goal=True) == costs[key]
    np.testing.assert_array_equal(hmdp.cost_vector(), [costs["c0"], 3.0, 2.0, 10.0, 5.0])
    custom = hmdp.validate_costs({"c0": 0.5, "c4": 7.0})
    assert hmdp.mode_cost(C, False, custom) == 0.5 and hmdp.mode_cost(A, False, custom) == 7.0
    # J = 0 iff goal (paper eq. 5 and Theorem 2).
    for mode, at_target in itertools.product(Mode, (False, True)):
        goal = hmdp.is_goal(mode, at_target)
        assert goal == (mode == C and at_target)
        assert (hmdp.mode_cost(mode, goal) == 0.0) == goal


def test_mode_acceleration():
    assert hmdp.mode_acceleration(B) == hmdp.DE == -4.0
    assert hmdp.mode_acceleration(A) == hmdp.AC == 4.0
    for mode in (C, Q, R):
        assert hmdp.mode_acceleration(mode) == 0.0
    assert hmdp.mode_acceleration(B, de=-2.5, ac=1.0) == -2.5


@pytest.mark.parametrize(
    "costs, message",
    [
        ({"c9": 1.0}, "costs.c9"),
        ({"c2": -1.0}, "costs.c2"),
        ({"c3": math.nan}, "costs.c3"),
        ({"c4": "ten"}, "costs.c4"),
        ({"c5": True}, "costs.c5"),
        ({"c1": 1.0}, "costs.c1"),
        ({"c0": 0.0}, "costs.c0"),
    ],
)
def test_bad_costs_name_the_key(costs, message):
    with pytest.raises(ValueError, match=message.replace(".", r"\.")):
        hmdp.validate_costs(costs)
