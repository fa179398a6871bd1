"""The density-reward search now runs on the sweep runner as the ``reward_search`` experiment
(``benchmarks/runner/experiments/reward_search.py``); this script is kept so the old command still works.  Its
arguments are ``sweep.py``'s (``--report-only``, ``--only task=Walker2d-v4``, ``--workers``, ``--dry-run``, ...).

    python benchmarks/reward_search.py [--report-only]     # same as: python benchmarks/sweep.py reward_search
"""

from __future__ import annotations

import sys

from sweep import main

if __name__ == "__main__":
    sys.exit(main(["reward_search", *sys.argv[1:]]))
