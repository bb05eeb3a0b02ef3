"""Decision makers over the five modes of ``hmdp-lane-change-v0``.

``make_agent(name, env, **kwargs)`` builds one by name: see :data:`AGENT_NAMES`.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym

from agents.base import Agent

AGENT_NAMES = ("hmdp-mpc", "hmdp-mpc-interval", "rule-based", "dqn", "ppo", "maskable-ppo")


def make_agent(name: str, env: gym.Env, **kwargs: Any) -> Agent:
    """Build the agent called ``name`` for ``env``; ``kwargs`` go to its constructor.

    ``"hmdp-mpc-interval"`` is ``"hmdp-mpc"`` with ``prediction="interval"`` (the robust variant).
    """
    if name in ("hmdp-mpc", "hmdp-mpc-interval"):
        from agents.planning.hmdp_mpc import HMDPMPCAgent

        if name == "hmdp-mpc-interval":
            kwargs = {"prediction": "interval", **kwargs}
        return HMDPMPCAgent(env, **kwargs)
    if name == "rule-based":
        from agents.planning.rule_based import RuleBasedAgent

        return RuleBasedAgent(env, **kwargs)
    if name in ("dqn", "ppo", "maskable-ppo"):
        from agents.rl.agent import RLAgent

        return RLAgent(env, algo=name, **kwargs)
    raise ValueError(f"name: unknown agent {name!r}, expected one of {list(AGENT_NAMES)}")


__all__ = ["AGENT_NAMES", "Agent", "make_agent"]
