"""What can be run, one line each: the text of ``--list`` in ``hmdp-benchmark`` and ``hmdp-train``."""

from __future__ import annotations

from collections.abc import Sequence

from agents import MODEL_AGENTS, REGISTRY, installed_specs
from agents.evaluation.tasks import SUITE_DESCRIPTIONS
from hmdp_gym import scenarios
from hmdp_gym.config import SCENARIO_KINDS


def _section(title: str, entries: dict[str, str]) -> str:
    width = max(len(name) for name in entries)
    return "\n".join([title, *(f"  {name:<{width}}  {text}" for name, text in entries.items())])


def _settings() -> list[tuple[str, dict[str, str]]]:
    return [
        ("random traffic settings", {n: scenarios.describe_setting(n) for n in scenarios.traffic_settings()}),
        ("adversarial kinds", {n: scenarios.describe_kind(n) for n in scenarios.adversarial_kinds()}),
    ]


def benchmark_catalogue() -> str:
    """Agents, suites, and the settings of the random and adversarial suites (``--settings``)."""
    installed = {name: spec.description for name, spec in installed_specs().items()}
    sections = [
        (
            "agents (--agents; or your own as package.module:Class)",
            {name: spec.description for name, spec in REGISTRY.items()},
        ),
        *([("installed agents (entry-point group hmdp_gym.agents)", installed)] if installed else []),
        ("suites (--suite; or scenario JSON or CommonRoad XML files)", dict(SUITE_DESCRIPTIONS)),
        *((f"{title} (--settings)", entries) for title, entries in _settings()),
    ]
    return "\n\n".join(_section(title, entries) for title, entries in sections)


def _training_line(name: str) -> str:
    text = REGISTRY[name].description
    return (
        f"{text} (--algo {name.removesuffix('-shielded')} --shield)" if name.endswith("-shielded") else text
    )


def training_catalogue(algorithms: Sequence[str] = MODEL_AGENTS) -> str:
    """Algorithms, scenarios, traffic settings (``--traffic-settings``) and adversarial kinds.

    A shielded agent's line says how to train it (``--algo maskable-ppo --shield``).
    """
    (settings_title, settings), (kinds_title, kinds) = _settings()
    sections = [
        ("algorithms (--algo)", {name: _training_line(name) for name in algorithms}),
        (
            "scenarios (--scenario; or a scenario JSON file)",
            {kind: SUITE_DESCRIPTIONS[kind] for kind in SCENARIO_KINDS},
        ),
        (f"{settings_title} (--traffic-settings)", settings),
        (f"{kinds_title} (--env-config '{{\"adversarial_kinds\": [...]}}')", kinds),
    ]
    return "\n\n".join(_section(title, entries) for title, entries in sections)
