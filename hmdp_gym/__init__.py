"""hmdp-gym: the HMDP-MPC lane change of Wang, Jiang & Chen (IEEE T-Cyb 2025) on highway-env.

``import hmdp_gym`` registers ``hmdp-lane-change-v0`` with Gymnasium::

    import gymnasium as gym
    import hmdp_gym

    env = gym.make("hmdp-lane-change-v0", config={"scenario": "paper"})
"""

from __future__ import annotations

from pathlib import Path

from gymnasium.envs.registration import register, registry

from hmdp_gym.kernel_cache import drop_stale

# The env's kernels inline constants and functions of other modules of the package.
drop_stale(Path(__file__).parent, Path(__file__).parent)

from hmdp_gym.hmdp import Action, Mode  # noqa: E402

__version__ = "0.1.0"
ENV_ID = "hmdp-lane-change-v0"

__all__ = ["ENV_ID", "Action", "Mode", "__version__"]


def _register() -> None:
    if ENV_ID not in registry:
        register(id=ENV_ID, entry_point="hmdp_gym.lane_change_env:LaneChangeEnv")


_register()
