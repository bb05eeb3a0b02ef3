"""Reproduce the case study of paper section 5.2 (HMDP-MPC against the rule-based method); see ``--help``."""

import sys

from agents.evaluation.case_study import main

if __name__ == "__main__":
    sys.exit(main())
