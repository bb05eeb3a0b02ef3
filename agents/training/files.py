"""Files of a training run: JSON written atomically, checkpoints, the exported model, the curve."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from agents.rl.loading import algo_class

CHECKPOINT_RE = re.compile(r"^(?P<algo>[a-z_]+)_(?P<steps>\d+)_steps\.zip$")


def write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(jsonable(data), indent=2) + "\n")
    os.replace(tmp, path)


def jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


def atomic_save(model: Any, path: Path) -> None:
    """``model.save(path)`` through a temporary file, so an interruption never leaves half a zip."""
    tmp = path.with_name(path.stem + ".tmp.zip")
    model.save(tmp)
    os.replace(tmp, path)


def save_checkpoint(model: Any, directory: Path, prefix: str, replay_buffer: bool, keep: int) -> Path:
    """Write ``{prefix}_{steps}_steps.zip`` (and the replay buffer) in ``directory``; prune old ones."""
    directory.mkdir(parents=True, exist_ok=True)
    steps = int(model.num_timesteps)
    if replay_buffer:
        buffer = directory / f"{prefix}_replay_buffer_{steps}_steps.pkl"
        tmp = buffer.with_name(buffer.name + ".tmp")
        model.save_replay_buffer(tmp)
        os.replace(tmp, buffer)
    path = directory / f"{prefix}_{steps}_steps.zip"
    atomic_save(model, path)
    for old_steps, old in list_checkpoints(directory)[:-keep] if keep > 0 else []:
        old.unlink(missing_ok=True)
        (directory / f"{prefix}_replay_buffer_{old_steps}_steps.pkl").unlink(missing_ok=True)
    return path


def list_checkpoints(directory: Path) -> list[tuple[int, Path]]:
    """Complete checkpoints in ``directory`` as ``(timesteps, path)``, oldest first."""
    if not directory.is_dir():
        return []
    found = []
    for path in directory.iterdir():
        match = CHECKPOINT_RE.match(path.name)
        if match:
            found.append((int(match["steps"]), path))
    return sorted(found)


def plot_learning_curve(evaluations: list[dict], path: Path, title: str = "") -> None:
    """PNG of validation success / collision rate and mean return against timesteps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [e["timesteps"] for e in evaluations]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(8, 3), dpi=80)
    ax1.plot(steps, [e["success_rate"] for e in evaluations], "o-", label="success")
    ax1.plot(steps, [e["collision_rate"] for e in evaluations], "s--", label="collision")
    ax1.set_ylim(-0.03, 1.03)
    ax1.set_xlabel("timesteps")
    ax1.set_ylabel("rate (validation episodes)")
    ax1.legend(loc="best", fontsize=8)
    ax1.grid(alpha=0.3)
    ax2.plot(steps, [e["mean_return"] for e in evaluations], "o-", color="tab:green")
    ax2.set_xlabel("timesteps")
    ax2.set_ylabel("mean return")
    ax2.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


def plot_learning_curves(curves: dict[str, list[dict]], path: Path) -> None:
    """One PNG of several runs' validation success and collision rates against env steps.

    :param curves: run name -> its validation evaluations (``evaluations.json``'s list)
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6), dpi=90, sharex=True)
    for name, evaluations in curves.items():
        steps = [e["timesteps"] for e in evaluations]
        for ax, key in zip(axes, ("success_rate", "collision_rate"), strict=True):
            ax.plot(steps, [100 * e[key] for e in evaluations], ".-", label=name, linewidth=1.2)
    for ax, title in zip(axes, ("success", "collisions"), strict=True):
        ax.set_title(f"{title} on the validation episodes [%]", fontsize=10)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[0].set_ylim(0, 101)
    axes[1].set_ylim(bottom=0)
    axes[0].legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp)
    plt.close(fig)
    os.replace(tmp, path)


def export_model(src: Path, dst: Path, algo: str) -> Path:
    """Copy a model for shipping: the optimizer's running statistics are dropped (kept: weights).

    A shipped model acts exactly as ``src``; training it further restarts the optimizer's moments.
    """
    model = algo_class(algo).load(src, device="cpu")
    policy = model.policy
    params = policy.q_net.parameters() if algo == "dqn" else policy.parameters()  # DQN: online net only
    policy.optimizer = policy.optimizer_class(params, lr=model.lr_schedule(1.0), **policy.optimizer_kwargs)
    model.ep_info_buffer.clear()
    model.ep_success_buffer.clear()
    dst.parent.mkdir(parents=True, exist_ok=True)
    atomic_save(model, dst)
    return dst


# --------------------------------------------------------------------------- arguments
