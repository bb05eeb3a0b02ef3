"""The shipped RL models' learning curves in one figure: validation success and collision rate
against env steps, read from each model's config (``agents/rl/models/NAME.json``, ``evaluations``).

    python scripts/plot_learning_curves.py --out docs/rl_learning_curves.png
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from agents import MODEL_AGENTS
from agents.rl.loading import default_model_path
from agents.training.files import plot_learning_curves


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/rl_learning_curves.png"))
    parser.add_argument("--agents", nargs="+", default=list(MODEL_AGENTS), choices=MODEL_AGENTS)
    args = parser.parse_args(argv)
    curves = {}
    for name in args.agents:
        config_path = default_model_path(name).with_suffix(".json")
        evaluations = (
            json.loads(config_path.read_text()).get("evaluations") if config_path.is_file() else None
        )
        if not evaluations:
            parser.error(f"--agents: {name}: {config_path} has no learning curve ('evaluations')")
        curves[name] = evaluations
    plot_learning_curves(curves, args.out)
    print(f"Wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
