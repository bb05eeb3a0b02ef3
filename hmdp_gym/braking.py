"""The low level's longitudinal safety: Braking that stops in time, and emergency braking in every mode.

The paper's Braking (ζ2) decelerates at de = −4 m/s² and calls it emergency braking: it is the mode
chosen when a lane change is not possible. A deceleration fixed at de cannot answer a vehicle
ahead that brakes harder, while the vehicle can brake at 8 m/s²; and in a lane change (QLC,
Return) the transition function f allows no Braking at all, while the paper's MPC path planner
keeps elliptic safety constraints to the vehicles around it. So the low level:

* in Braking, decelerates at de unless stopping at de would carry the ego past the point where
  the vehicle ahead in its lane stops if that vehicle brakes as hard as any vehicle can
  (:data:`LEADER_MAX_DECELERATION`); then it brakes just hard enough to stop :data:`STOP_MARGIN`
  behind that point, at most at the emergency limit (:func:`braking_acceleration`);
* in every mode, brakes at the emergency limit when one more step at the mode's acceleration
  would leave it unable to stop behind that point of the nearest vehicle ahead in a lane its
  body overlaps (:func:`emergency_acceleration`): an automatic emergency brake, the last resort.

The env's low level and the planners' worst-case driver call these compiled functions (numba,
cached; callable from Python), so both agree.
"""

from __future__ import annotations

from numba import njit

from hmdp_gym.numpy_rules import np_max, np_min

LEADER_MAX_DECELERATION = 10.0
"""Hardest braking of any vehicle [m/s²]: the scenario schema's bound on scripted profiles."""
STOP_MARGIN = 2.0
"""Bumper gap kept to the worst-case stopping point of the vehicle ahead [m]."""


@njit(cache=True)
def braking_acceleration(speed, gap, leader_speed, de, emergency):
    """Acceleration of the Braking mode [m/s²].

    :param speed: the ego's speed [m/s]
    :param gap: bumper gap to the nearest vehicle ahead in the ego's lane [m] (inf if none)
    :param leader_speed: that vehicle's speed [m/s]
    :param de: the nominal deceleration (< 0) [m/s²]
    :param emergency: the hardest deceleration (<= de) [m/s²]
    """
    room = gap - STOP_MARGIN + leader_speed * leader_speed / (2.0 * LEADER_MAX_DECELERATION)
    needed = -(speed * speed) / (2.0 * room) if room > 0.0 else emergency
    return np_max(emergency, np_min(de, needed))


@njit(cache=True)
def emergency_acceleration(acceleration, speed, gap, leader_speed, dt, emergency):
    """The mode's ``acceleration``, or ``emergency`` when the vehicle ahead leaves no later chance.

    Keeping ``acceleration`` for one more step of ``dt`` [s] must leave a stop at ``emergency``
    short of the worst-case stopping point of the vehicle ahead (``gap`` [m] bumper to bumper, inf
    if none, ``leader_speed`` [m/s]); otherwise brake at the limit now [m/s²].
    """
    after = np_max(speed + acceleration * dt, 0.0)
    room = gap - STOP_MARGIN + leader_speed * leader_speed / (2.0 * LEADER_MAX_DECELERATION)
    room = room - 0.5 * (speed + after) * dt
    late = room <= 0.0 or after * after > 2.0 * abs(emergency) * room
    return np_min(acceleration, emergency) if late and speed > 0.0 else acceleration
