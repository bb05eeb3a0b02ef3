"""Benchmark every agent on every scenario suite (same as ``hmdp-benchmark``); see ``--help``."""

from agents.evaluation.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
