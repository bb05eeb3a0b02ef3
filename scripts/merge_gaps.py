"""The smallest gaps hmdp-mpc-safe (or its shield) merges into, per speed; see ``--help``.

python scripts/merge_gaps.py
python scripts/merge_gaps.py --speeds 15 25 --assumptions '{"surprise": 2.0}'
"""

from agents.evaluation.merge_gaps import main

if __name__ == "__main__":
    raise SystemExit(main())
