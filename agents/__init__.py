"""Decision makers over the five modes of ``hmdp-lane-change-v0``.

``make_agent(name, env, **kwargs)`` builds one by name. :data:`REGISTRY` is the one list of the
shipped agents: each maps to its class (imported only when built, so ``import agents`` loads no
torch), the keyword arguments the name fixes, whether it runs a trained model, and a one-line
description. Agents from outside the package (:mod:`agents.outside`) are known too: the names that
installed packages declare in the entry-point group ``hmdp_gym.agents``, and any ``module:Class``
(:func:`agent_spec`).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from typing import Any

import gymnasium as gym

from agents.base import Agent
from agents.outside import ENTRY_POINT_GROUP, AgentClassError, installed_agents, load_agent_class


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

    def agent_class(self, name: str | None = None) -> type[Agent]:
        """The class, imported now; :class:`~agents.outside.AgentClassError` names what is wrong
        (``name`` is the agent's name in the message, default the target)."""
        return load_agent_class(self.target, name)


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
"""The shipped agents."""
MODEL_AGENTS = tuple(name for name, spec in REGISTRY.items() if spec.needs_model)


def installed_specs() -> dict[str, AgentSpec]:
    """The agents installed packages add (entry-point group ``hmdp_gym.agents``), by name; a
    shipped agent's name is not taken over."""
    return {
        name: AgentSpec(target, f"from the installed package {distribution} ({target})")
        for name, (target, distribution) in installed_agents().items()
        if name not in REGISTRY
    }


def agent_names() -> tuple[str, ...]:
    """The shipped agents, then the installed ones."""
    return (*AGENT_NAMES, *installed_specs())


def agent_spec(name: str) -> AgentSpec:
    """How to build the agent ``name``: a shipped agent, an installed one, or ``module:Class``.

    :raises ValueError: an unknown name, listing the known ones
    """
    spec = REGISTRY.get(name)
    if spec is not None:
        return spec
    installed = installed_specs()
    if name in installed:
        return installed[name]
    if ":" in name:
        return AgentSpec(name, f"the class {name}")
    raise ValueError(
        f"name: unknown agent {name!r}, expected one of {[*AGENT_NAMES, *installed]} or package.module:Class"
    )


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
    """Build the agent called ``name`` (:func:`agent_spec`) for ``env``; ``kwargs`` go to its constructor.

    :raises AgentClassError: a ``module:Class`` that cannot be imported or is not an agent
    :raises AgentKeywordError: a keyword the agent does not take; the message names it and lists
        every keyword the agent accepts (read from its constructor's signature)
    """
    spec = agent_spec(name)
    agent_class = spec.agent_class(name)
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
    "ENTRY_POINT_GROUP",
    "MODEL_AGENTS",
    "REGISTRY",
    "Agent",
    "AgentClassError",
    "AgentKeywordError",
    "AgentSpec",
    "agent_names",
    "agent_spec",
    "installed_specs",
    "keywords",
    "make_agent",
]
