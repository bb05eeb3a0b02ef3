"""A small real benchmark run shared by the benchmark and report tests."""

from __future__ import annotations

import contextlib
import io
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from agents.evaluation.cli import main

# Tiny but real: two agents, one random setting and one adversarial kind, two episodes each.
RUN = [
    "--agents", "rule-based", "hmdp-mpc",
    "--suite", "random", "adversarial",
    "--settings", "dense-sudden-stopped", "emerging-rear",
    "--episodes", "2",
    "--low-level", "ideal",
    "--seed", "7",
    "--no-progress",
]  # fmt: skip
N_EPISODES = 2 * 2 * 2
STDOUT = "stdout.txt"  # what the reference run printed, beside its outputs


@pytest.fixture(scope="session")
def small_run() -> SimpleNamespace:
    """The reference run's arguments (``args``) and its number of episodes (``episodes``)."""
    return SimpleNamespace(args=list(RUN), episodes=N_EPISODES)


@pytest.fixture(scope="session")
def reference(tmp_path_factory) -> Path:
    """An uninterrupted run in one process, with a video of each agent's worst episode; what it
    printed on stdout is in ``STDOUT`` beside its outputs."""
    out = tmp_path_factory.mktemp("reference")
    start = time.perf_counter()
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main([*RUN, "--workers", "1", "--video", "1", "--out", str(out)]) == 0
    (out / STDOUT).write_text(printed.getvalue())
    print(f"\nreference run (1 worker, with plots and videos): {time.perf_counter() - start:.1f} s")
    return out
