"""How far torch's action scores move with its kernels, against the fixed-order evaluation.

The shipped RL models are played on ``{"scenario": "random"}`` (seeds 0..N-1, each model its own
greedy episodes); every model input met is kept. Then, each in a fresh process, torch scores all
of them under a kernel choice — the machine's own, ``ATEN_CPU_CAPABILITY=default`` (ATen's
scalar kernels), ``MKL_CBWR=COMPATIBLE`` (MKL's reproducible code path) and
``MKL_ENABLE_INSTRUCTIONS=SSE4_2`` — and the table gives, per model, the largest score difference
to the machine's own, how many greedy actions differ, and the same for
:class:`agents.rl.policy_network.PolicyNetwork` (float64, fixed order), the evaluation the agents
act with. The smallest gap between the best and the second-best score says how close a flip is.

    python scripts/score_spread.py                 # 40 episodes per model
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import gymnasium as gym
import numpy as np

import hmdp_gym
from agents import MODEL_AGENTS, make_agent

KERNEL_CHOICES = {
    "own": {},
    "ATEN_CPU_CAPABILITY=default": {"ATEN_CPU_CAPABILITY": "default"},
    "MKL_CBWR=COMPATIBLE": {"MKL_CBWR": "COMPATIBLE"},
    "MKL_ENABLE_INSTRUCTIONS=SSE4_2": {"MKL_ENABLE_INSTRUCTIONS": "SSE4_2"},
}
"""Environment variables of each torch kernel choice compared."""


def model_inputs(episodes: int) -> dict[str, np.ndarray]:
    """Every model input of each shipped model's greedy episodes, ``(decisions, n_in)`` float32."""
    env = gym.make(hmdp_gym.ENV_ID, config={"scenario": "random"})
    inputs = {}
    for name in MODEL_AGENTS:
        agent, rows = make_agent(name, env), []
        for seed in range(episodes):
            obs, info = env.reset(seed=seed)
            agent.reset(seed=seed)
            done = False
            while not done:
                rows.append(agent.model_input(obs))
                obs, _, terminated, truncated, info = env.step(agent.act(obs, info))
                done = terminated or truncated
        inputs[name] = np.array(rows)
    env.close()
    return inputs


def torch_scores(inputs_file: str, out_file: str) -> None:
    """Score every input of ``inputs_file`` with torch (run in a child process per kernel choice)."""
    import torch

    env = gym.make(hmdp_gym.ENV_ID)
    data, scores = np.load(inputs_file), {}
    for name in MODEL_AGENTS:
        policy = make_agent(name, env).model.policy
        x = torch.as_tensor(data[name])
        with torch.no_grad():
            if hasattr(policy, "q_net"):
                y = policy.q_net(x)
            else:
                y = policy.action_net(policy.mlp_extractor.forward_actor(policy.extract_features(x)))
        scores[name] = y.numpy().astype(np.float64)
    np.savez(out_file, **scores)


def spread(reference: np.ndarray, other: np.ndarray) -> dict:
    """Largest score difference and how many greedy actions differ between two score tables."""
    return {
        "max_difference": float(np.abs(reference - other).max()),
        "actions_differ": int((reference.argmax(1) != other.argmax(1)).sum()),
    }


def measure(episodes: int) -> dict:
    """The table of the module's docstring, as a dict per model."""
    inputs = model_inputs(episodes)
    with tempfile.TemporaryDirectory() as folder:
        inputs_file = str(Path(folder) / "inputs.npz")
        np.savez(inputs_file, **inputs)
        scores = {}
        for label, variables in KERNEL_CHOICES.items():
            out = str(Path(folder) / f"{len(scores)}.npz")
            code = f"from agents.evaluation.score_spread import torch_scores; torch_scores({inputs_file!r}, {out!r})"
            subprocess.run([sys.executable, "-c", code], env={**os.environ, **variables}, check=True)
            with np.load(out) as data:
                scores[label] = dict(data)
    env = gym.make(hmdp_gym.ENV_ID)
    table = {}
    for name in MODEL_AGENTS:
        own = scores["own"][name]
        network = make_agent(name, env).network
        fixed = np.array([network.scores(x) for x in inputs[name]])
        ordered = np.sort(own, axis=1)
        table[name] = {
            "decisions": len(own),
            "smallest_top_two_gap": float((ordered[:, -1] - ordered[:, -2]).min()),
            **{label: spread(own, scores[label][name]) for label in KERNEL_CHOICES if label != "own"},
            "fixed-order float64": spread(own, fixed),
        }
    return table


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=40, help="greedy episodes per model (default 40)")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes: expected a positive number, got {args.episodes}")
    table = measure(args.episodes)
    print(
        f"{'model':24} {'decisions':>9} {'top-2 gap':>10}  against torch's own kernels: max |Δ score| / actions that differ"
    )
    for name, row in table.items():
        cells = [f"{label}: {row[label]['max_difference']:.2g} / {row[label]['actions_differ']}" for label in row if isinstance(row[label], dict)]  # fmt: skip
        print(f"{name:24} {row['decisions']:>9} {row['smallest_top_two_gap']:>10.2g}  " + "; ".join(cells))
    print(json.dumps(table))
