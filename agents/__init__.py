"""Decision makers over the five modes of ``hmdp-lane-change-v0``.

``make_agent(name, env, **kwargs)`` builds one by name. :data:`REGISTRY` is the one list of agent
names: each maps to its class (imported only when built, so ``import agents`` loads no torch), the
keyword arguments the name fixes, whether it runs a trained model, and a one-line description.
"""

from __future__ import annotations

import importlib
import inspect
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
    "idm-mobil": AgentSpec(
        "agents.planning.idm_mobil:IDMMobilAgent",
        "the field's standard peer: highway-env's IDM and MOBIL lane-change decision mapped onto the modes",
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
    "maskable-ppo-shielded": AgentSpec(
        "agents.rl.shielded_agent:ShieldedRLAgent",
        "MaskablePPO behind a shield: hmdp-mpc-safe's safety check removes unsafe modes from its mask",
        needs_model=True,
    ),
}
AGENT_NAMES = tuple(REGISTRY)
MODEL_AGENTS = tuple(name for name, spec in REGISTRY.items() if spec.needs_model)


class AgentKeywordError(ValueError, TypeError):
    """A keyword argument the agent does not take (a ``ValueError`` like the package's other errors,
    and a ``TypeError`` as Python's own for an unexpected keyword)."""


def keywords(agent_class: type[Agent]) -> tuple[list[str], str | None]:
    """The keyword parameters of an agent class's constructor after ``env``, and the name of its
    ``**kwargs`` parameter (None if it has none)."""
    parameters = list(inspect.signature(agent_class.__init__).parameters.values())[2:]  # self, env
    named = [p.name for p in parameters if p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)]
    rest = next((p.name for p in parameters if p.kind is p.VAR_KEYWORD), None)
    return named, rest


def make_agent(name: str, env: gym.Env, **kwargs: Any) -> Agent:
    """Build the agent called ``name`` for ``env``; ``kwargs`` go to its constructor.

    :raises AgentKeywordError: a keyword the agent does not take; the message names it and lists
        every keyword the agent accepts (read from its constructor's signature)
    """
    spec = REGISTRY.get(name)
    if spec is None:
        raise ValueError(f"name: unknown agent {name!r}, expected one of {list(AGENT_NAMES)}")
    agent_class = spec.agent_class()
    named, rest = keywords(agent_class)
    unknown = [key for key in kwargs if key not in named]
    accepted = f"agent {name!r} accepts {', '.join(named) or 'no keywords'}"
    if unknown and rest is None:
        raise AgentKeywordError(f"{unknown[0]}: unknown keyword argument; {accepted}")
    try:
        return agent_class(env, **{**spec.kwargs, **kwargs})
    except ValueError as error:
        # A keyword that went into **rest and was refused there: the class's own message names it
        # and what **rest accepts; add the named keywords to it.
        key = next((key for key in unknown if str(error).startswith(f"{key}:")), None)
        if key is None:
            raise
        raise AgentKeywordError(
            f"{key}: unknown keyword argument; {accepted}, and through **{rest} ({str(error)[len(key) + 2 :]})"
        ) from None


__all__ = [
    "AGENT_NAMES",
    "MODEL_AGENTS",
    "REGISTRY",
    "Agent",
    "AgentKeywordError",
    "AgentSpec",
    "keywords",
    "make_agent",
]
