"""Physical constants and defaults shared by the env, the scenarios and the agents, each stated once.

The env's config carries the values a user may change (lane width, d_safe, t_qlc, ...); the
defaults here are what its ``default_config`` starts from and what the scenario generators assume.
"""

from __future__ import annotations

VEHICLE_LENGTH = 5.0
"""Length of a vehicle [m] (highway-env's ``Vehicle.LENGTH``); the ego's, and the default of others."""
VEHICLE_WIDTH = 2.5
"""Width of a vehicle [m] (paper 5.2)."""
LANE_WIDTH = 3.8
"""Width of a lane [m] (paper 5.2)."""
MIN_SPEED = 0.0
"""Lowest speed of any vehicle [m/s]: nothing reverses."""
MAX_SPEED = 45.0
"""Highest speed of any vehicle [m/s]."""
EMERGENCY_DECELERATION = -8.0
"""The ego's hardest braking [m/s²]: the low-level MPC's lower acceleration bound."""
T_QLC = 2.4
"""Duration of a full quick lane change [s]."""
IDM_MAX_ACCELERATION = 3.0
"""IDM a_max of a vehicle that states none [m/s²] (highway-env's ``IDMVehicle.COMFORT_ACC_MAX``)."""
D_SAFE = 15.0
"""Safety distance of the paper's constraints, bumper to bumper [m] (paper 5.2)."""
ELAPSED_DECIMALS = 9
"""Manoeuvre time is rounded to 1 ns [decimals of a second], so env and planner agree to the bit."""
COMPLETE_TOLERANCE = 1e-9
"""A lateral manoeuvre is complete this close to its duration [s] (the Recover guard)."""
