"""MOBIL, the lane-change decision of highway-env's ``IDMVehicle`` (Kesting, Treiber & Helbing 2007).

A driver changes into a neighbouring lane when the new follower would not have to brake harder than
``max_braking`` and the change gains at least ``gain``: its own acceleration gain plus
``politeness`` times its old and new followers' (highway-env's ``IDMVehicle.mobil`` without a
route). Accelerations are the IDM's (:func:`hmdp_gym.idm.idm_acceleration`) with the vehicles as
they are and as they would be after the change; the traffic's kernels compute them and call
:func:`mobil_accepts`. Compiled (numba, cached; callable from Python).
"""

from __future__ import annotations

from numba import njit

DECISION_PERIOD = 1.0
"""How often a driver considers a lane change [s] (highway-env's ``LANE_CHANGE_DELAY``)."""
MIN_SPEED_TO_CHANGE = 1.0
"""A driver slower than this keeps its lane [m/s] (highway-env's ``change_lane_policy``)."""


@njit(cache=True)
def mobil_accepts(
    own_now,
    own_after,
    new_follower_now,
    new_follower_after,
    old_follower_now,
    old_follower_after,
    politeness,
    gain,
    max_braking,
):
    """Whether MOBIL recommends the change.

    :param own_now, own_after: the driver's IDM acceleration behind its leader now and behind the
        target lane's leader [m/s²]
    :param new_follower_now, new_follower_after: the target lane's follower's, behind its leader now
        and behind the driver after the change (0 without one) [m/s²]
    :param old_follower_now, old_follower_after: the current lane's follower's, behind the driver now
        and behind the driver's leader after the change (0 without one) [m/s²]
    :param politeness: weight of the followers' gains [-]; ``gain``: least gain [m/s²];
        ``max_braking``: hardest braking imposed on the new follower [m/s²]
    """
    if new_follower_after < -max_braking:
        return False
    total = (
        own_after
        - own_now
        + politeness * (new_follower_after - new_follower_now + old_follower_after - old_follower_now)
    )
    return not total < gain
