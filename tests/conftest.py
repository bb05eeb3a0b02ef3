"""Shared test set-up: headless SDL, the repository root, env factories that close what they open."""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import gymnasium as gym
import pytest

import hmdp_gym

# No display: SDL's dummy video driver, as on a server or in CI.
os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo() -> Path:
    """The repository root."""
    return REPO


@pytest.fixture
def make_env() -> Iterator[Callable[..., gym.Env]]:
    """``make_env(config=None, render_mode=None)``: an ``hmdp-lane-change-v0``, closed after the test."""
    made: list[gym.Env] = []

    def make(config: dict | None = None, render_mode: str | None = None) -> gym.Env:
        env = gym.make(hmdp_gym.ENV_ID, config=config or {}, render_mode=render_mode)
        made.append(env)
        return env

    yield make
    for env in made:
        env.close()


@pytest.fixture(scope="module")
def env() -> Iterator[gym.Env]:
    """A default ``hmdp-lane-change-v0`` shared by a module's tests."""
    env = gym.make(hmdp_gym.ENV_ID)
    yield env
    env.close()
