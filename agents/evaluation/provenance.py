"""Provenance: what produced a result (git state, package versions, the env's sources and config)."""

from __future__ import annotations

import hashlib
import importlib.metadata
import json
import platform
import subprocess
from pathlib import Path

import gymnasium as gym

import hmdp_gym

VERSIONED_PACKAGES = (
    "hmdp-gym",
    "torch",
    "stable-baselines3",
    "sb3-contrib",
    "gymnasium",
    "highway-env",
    "numpy",
    "osqp",
)
"""Packages whose versions determine a result or a trained model."""


def git_state() -> tuple[str | None, bool | None]:
    """(commit, has uncommitted changes) of the checkout the package runs from, or (None, None)."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        status = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout
    except (OSError, subprocess.SubprocessError):
        return None, None
    return commit or None, bool(status.strip())


def env_config_snapshot(low_level: str, after_goal: str) -> dict:
    """The env's resolved config for a benchmark's settings, without the per-suite scenario keys."""
    env = gym.make(hmdp_gym.ENV_ID, config={"low_level": low_level, "after_goal": after_goal})
    config = {
        k: v
        for k, v in env.unwrapped.config.items()
        if k not in ("scenario", "traffic_settings", "adversarial_kinds")
    }
    env.close()
    return json.loads(json.dumps(config, default=str))


def versions() -> dict[str, str]:
    """Python, platform and :data:`VERSIONED_PACKAGES` versions, and the digest of the env's sources."""
    found = {"python": platform.python_version(), "platform": platform.platform()}
    for name in VERSIONED_PACKAGES:
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            found[name] = "not installed"
    found["hmdp_gym_sources_sha256"] = env_source_digest()
    return found


def env_source_digest() -> str:
    """SHA-256 over the ``hmdp_gym`` sources: tells whether the env changed since a model was trained."""
    root = Path(hmdp_gym.__file__).parent
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()
