"""Agents from outside the package: any importable ``module:Class``, and the entry-point group
``hmdp_gym.agents`` through which an installed package adds named agents.

:func:`load_agent_class` imports a ``module:Class`` target and checks that it is an agent: a
subclass of :class:`agents.base.Agent` whose constructor takes the env first. Each way it can
fail is an :class:`AgentClassError` (a ``ValueError``) that names the agent and what is wrong.
:func:`installed_agents` reads the entry points (``importlib.metadata``), without importing them.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import inspect
from pathlib import Path
from types import ModuleType

from agents.base import Agent

ENTRY_POINT_GROUP = "hmdp_gym.agents"
"""The entry-point group of installed agents: ``name = "package.module:Class"``."""


class AgentClassError(ValueError):
    """An agent's ``module:Class`` that cannot be imported, or that is not an agent."""


def _import_module(name: str, module: str):
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as error:
        if error.name is not None and module.startswith(error.name):  # the module itself, not one it imports
            raise AgentClassError(
                f"agent {name!r}: no module named {error.name!r} (is its folder on PYTHONPATH, or its package installed?)"
            ) from None
        raise AgentClassError(f"agent {name!r}: importing {module} failed: {error}") from error
    except Exception as error:
        raise AgentClassError(
            f"agent {name!r}: importing {module} failed: {type(error).__name__}: {error}"
        ) from error


def _agent_classes(module) -> list[str]:
    return sorted(
        key
        for key, value in vars(module).items()
        if inspect.isclass(value) and issubclass(value, Agent) and value is not Agent
    )


def _check_constructor(name: str, agent_class: type) -> None:
    """The constructor must take the env as its first argument (after ``self``): a positional
    parameter without a default (or ``*args``)."""
    try:
        parameters = list(inspect.signature(agent_class.__init__).parameters.values())[1:]
    except (TypeError, ValueError):  # pragma: no cover - a constructor without a signature
        return
    first = parameters[0] if parameters else None
    positional = (inspect.Parameter.POSITIONAL_ONLY, inspect.Parameter.POSITIONAL_OR_KEYWORD)
    takes_env = first is not None and (
        (first.kind in positional and first.default is inspect.Parameter.empty)
        or first.kind is inspect.Parameter.VAR_POSITIONAL
    )
    if not takes_env:
        shown = ", ".join(str(p) for p in parameters) or "no arguments"
        raise AgentClassError(
            f"agent {name!r}: its constructor must take the env as its first argument, "
            f"like Agent.__init__(self, env); {agent_class.__name__}.__init__ takes {shown}"
        )


def load_agent_class(target: str, name: str | None = None) -> type[Agent]:
    """The agent class ``target`` (``"package.module:Class"``, the class may be dotted) names.

    :param name: the agent's name in the messages (default ``target``)
    :raises AgentClassError: the module is not found or fails to import, it has no such class, the
        object is not a subclass of :class:`agents.base.Agent`, or its constructor does not take the env
    """
    name = target if name is None else name
    module_name, colon, attribute = target.partition(":")
    if not colon or not module_name or not attribute:
        raise AgentClassError(f"agent {name!r}: expected package.module:Class, got {target!r}")
    module = _import_module(name, module_name)
    found = module
    for part in attribute.split("."):
        if not hasattr(found, part):
            defined = _agent_classes(module)
            raise AgentClassError(
                f"agent {name!r}: module {module_name} has no {attribute!r}; "
                f"its agent classes: {', '.join(defined) or 'none'}"
            )
        found = getattr(found, part)
    if not inspect.isclass(found) or not issubclass(found, Agent):
        what = (
            f"a class deriving from {', '.join(b.__name__ for b in found.__mro__[1:])}"
            if inspect.isclass(found)
            else f"a {type(found).__name__}"
        )
        raise AgentClassError(
            f"agent {name!r}: {module_name}.{attribute} is not an agents.Agent (it is {what}); "
            "derive it from agents.Agent and implement act(obs, info)"
        )
    if inspect.isabstract(found):
        missing = ", ".join(sorted(found.__abstractmethods__))
        raise AgentClassError(f"agent {name!r}: {module_name}.{attribute} does not implement {missing}")
    _check_constructor(name, found)
    return found


def installed_agents() -> dict[str, tuple[str, str]]:
    """Name -> (``module:Class``, the distribution that declares it) of every entry point in
    :data:`ENTRY_POINT_GROUP` (the first of a name wins); nothing is imported."""
    found: dict[str, tuple[str, str]] = {}
    for point in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        distribution = point.dist.name if point.dist is not None else "an installed package"
        found.setdefault(point.name, (point.value, distribution))
    return found


def local_module(target: str) -> ModuleType | None:
    """The top-level module of ``target`` (``module:Class``) if it is not installed (not in
    site-packages): what Ray must ship to its workers (``runtime_env["py_modules"]``); else None."""
    top = target.partition(":")[0].split(".")[0]
    module = importlib.import_module(top)
    location = getattr(module, "__file__", None)
    if location is None:
        return None
    parts = Path(location).resolve().parts
    return None if "site-packages" in parts or "dist-packages" in parts else module
