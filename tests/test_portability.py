"""The same episode on every machine: golden records replayed with the CPU's choices taken away.

A subprocess replays golden episodes of the env, the MPC, the planners and the shipped RL models
with every run-time choice by CPU that could reach them switched to its plainest variant: numba
compiles for a generic x86-64 (``NUMBA_CPU_NAME=generic``: no AVX, no FMA), numpy's SIMD dispatch
is off (``NPY_DISABLE_CPU_FEATURES``), the C library takes its variants for processors without
FMA or AVX2 (``GLIBC_TUNABLES``; they round differently, so any ``sin`` or ``pow`` of libm left
on the path would show), and torch its default kernels (``ATEN_CPU_CAPABILITY=default``). The
records were made with the machine's own choices, so passing here means they did not matter.
OpenBLAS's kernel (``OPENBLAS_CORETYPE``) is left alone on purpose: some machines set it because
older OpenBLAS builds misbehave on them (by hand, ``OPENBLAS_CORETYPE=Prescott python -m pytest
tests/hmdp_gym/test_env_golden.py`` shows that no BLAS kernel is on the path either).
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

GOLDEN_TESTS = [
    "tests/hmdp_gym/test_env_golden.py",
    "tests/hmdp_gym/test_mpc_golden.py",
    "tests/agents/planning/test_planner_golden.py::test_the_planners_make_the_recorded_decisions[random-1-hmdp-mpc-safe]",
    "tests/agents/planning/test_planner_golden.py::test_the_planners_make_the_recorded_decisions[paper-hmdp-mpc]",
    "tests/agents/planning/test_planner_golden.py::test_the_planners_make_the_recorded_decisions[emerging-rear-hmdp-mpc-interval]",
    "tests/agents/rl/test_agent.py::test_shipped_models_act_as_recorded",
]
"""Every env and MPC golden episode, a sample of each planner's, every shipped RL model."""


def plainest_machine() -> dict[str, str]:
    """Environment variables that turn every run-time choice by CPU to its plainest variant."""
    dispatch = getattr(np._core._multiarray_umath, "__cpu_dispatch__", ["X86_V3", "X86_V4"])
    return {
        "NUMBA_CPU_NAME": "generic",
        "NPY_DISABLE_CPU_FEATURES": " ".join(dispatch),
        "GLIBC_TUNABLES": "glibc.cpu.hwcaps=-AVX2,-FMA,-AVX512F",
        "ATEN_CPU_CAPABILITY": "default",
    }


@pytest.mark.slow
def test_golden_records_hold_on_the_plainest_machine(repo):
    env = {**os.environ, **plainest_machine()}
    options = ["-o", "addopts=--import-mode=importlib", "-q", "-p", "no:cacheprovider"]
    command = [sys.executable, "-m", "pytest", *options, *GOLDEN_TESTS]
    result = subprocess.run(command, cwd=repo, env=env, capture_output=True, text=True, timeout=900)
    assert result.returncode == 0, result.stdout[-6000:] + result.stderr[-3000:]
    summary = result.stdout.strip().splitlines()[-1]
    assert re.fullmatch(r"=* ?\d+ passed in [\d.]+s( \(.*\))? ?=*", summary), summary


def test_the_variables_reach_what_they_name():
    """Each variable changes what it is meant to: the test above would otherwise prove nothing."""
    env = {**os.environ, **plainest_machine()}
    probe = (
        "import math, struct, hashlib, numba;"
        "from numpy._core._multiarray_umath import __cpu_features__ as f;"
        "h = hashlib.sha256(b''.join(struct.pack('d', math.sin(x / 7.0)) for x in range(1, 20000)));"
        "print(numba.config.CPU_NAME, bool(f.get('X86_V3')), h.hexdigest())"
    )
    plain = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, check=True)
    own = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, check=True)
    cpu_name, numpy_v3, libm = plain.stdout.split()
    assert cpu_name == "generic" and numpy_v3 == "False"
    if "fma" in Path("/proc/cpuinfo").read_text().split():  # the C library's sin changes variant
        assert libm != own.stdout.split()[2]
