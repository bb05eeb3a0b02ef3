"""Decision time of the planners against one node expansion of a simulator-copy planner; see ``--help``.

python scripts/bench_planner.py                    # 200 episodes per agent
python scripts/bench_planner.py --episodes 20 --low-level mpc
"""

from agents.evaluation.decision_time import main

if __name__ == "__main__":
    raise SystemExit(main())
