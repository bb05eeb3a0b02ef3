"""Throughput of hmdp-lane-change-v0 against highway-env's highway-fast-v0, in one process; see ``--help``.

python scripts/bench_env.py                 # ~4 s per environment
python scripts/bench_env.py --seconds 10 --profile
"""

from agents.evaluation.env_throughput import main

if __name__ == "__main__":
    main()
