"""Decision makers over the five modes of ``hmdp-lane-change-v0``.

``make_agent(name, env, **kwargs)`` builds one by name. :data:`REGISTRY` is the one list of agent
names: each maps to its class (imported only when built, so ``import agents`` loads no torch), the
keyword arguments the name fixes, whether it runs a trained model, and a one-line description.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from agents.base import Agent


@dataclass(frozen=True)
class AgentSpec:
    """How to build one named agent.

    :param target: ``"module:Class"`` of the agent class
    :param kwargs: keyword arguments the name fixes (``make_agent``'s own override them)
    :param needs_model: it acts with a trained model file (``model_path``, default the shipped one)
    """

    target: str
    description: str
    kwargs: dict = field(default_factory=dict)
    needs_model: bool = False

    def agent_class(self) -> type[Agent]:
        module, _, name = self.target.partition(":")
        return getattr(importlib.import_module(module), name)


REGISTRY: dict[str, AgentSpec] = {
    "hmdp-mpc": AgentSpec(
        "agents.planning.hmdp_mpc:HMDPMPCAgent",
        "the paper's HMDP-MPC planner (Algorithm 1), constant-acceleration prediction",
    ),
    "hmdp-mpc-interval": AgentSpec(
        "agents.planning.hmdp_mpc:HMDPMPCAgent",
        "the same planner predicting others within an acceleration interval",
        {"prediction": "interval"},
    ),
    "hmdp-mpc-safe": AgentSpec(
        "agents.planning.hmdp_mpc_safe:HMDPMPCSafeAgent",
        "HMDP-MPC made fail-safe: every plan keeps a fallback no vehicle can touch under stated bounds",
    ),
    "rule-based": AgentSpec(
        "agents.planning.rule_based:RuleBasedAgent",
        "the paper's comparison: Zhang's rule with Jula's minimum safety spacing",
    ),
    "dqn": AgentSpec(
        "agents.rl.agent:RLAgent", "stable-baselines3 DQN, MLP policy", {"algo": "dqn"}, needs_model=True
    ),
    "ppo": AgentSpec(
        "agents.rl.agent:RLAgent", "stable-baselines3 PPO, MLP policy", {"algo": "ppo"}, needs_model=True
    ),
    "maskable-ppo": AgentSpec(
        "agents.rl.agent:RLAgent",
        "sb3-contrib MaskablePPO with the HMDP's action mask",
        {"algo": "maskable-ppo"},
        needs_model=True,
    ),
}
AGENT_NAMES = tuple(REGISTRY)
MODEL_AGENTS = tuple(name for name, spec in REGISTRY.items() if spec.needs_model)


def make_agent(name: str, env: gym.Env, **kwargs: Any) -> Agent:
    """Build the agent called ``name`` for ``env``; ``kwargs`` go to its constructor."""
    spec = REGISTRY.get(name)
    if spec is None:
        raise ValueError(f"name: unknown agent {name!r}, expected one of {list(AGENT_NAMES)}")
    return spec.agent_class()(env, **{**spec.kwargs, **kwargs})


__all__ = ["AGENT_NAMES", "MODEL_AGENTS", "REGISTRY", "Agent", "AgentSpec", "make_agent"]
