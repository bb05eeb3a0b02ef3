"""How far torch's action scores move with its kernels, against the fixed-order evaluation; see ``--help``.

python scripts/score_spread.py              # 40 greedy episodes per shipped RL model
"""

from agents.evaluation.score_spread import main

if __name__ == "__main__":
    main()
