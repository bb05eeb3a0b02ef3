"""Cost curves: decision time against vehicles and horizon, env step time against vehicles, benchmark
wall time against workers, a worker's peak memory; plots and a table. See ``--help``.

python scripts/cost_curves.py                      # a few minutes, into results/speed/
"""

from agents.evaluation.cost_curves import main

if __name__ == "__main__":
    raise SystemExit(main())
