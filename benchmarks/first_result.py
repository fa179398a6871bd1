"""SLIL's first result (SLIL against BC on Walker2d-v4 and Hopper-v4) now runs on the sweep runner as the
``first_result`` experiment (``benchmarks/runner/experiments/first_result.py``); this script is kept so the old
command still works.  Its arguments are ``sweep.py``'s (``--report-only``, ``--workers``, ``--dry-run``, ...).

    python benchmarks/first_result.py [--report-only]      # same as: python benchmarks/sweep.py first_result
"""

from __future__ import annotations

import sys

from sweep import main

if __name__ == "__main__":
    sys.exit(main(["first_result", *sys.argv[1:]]))
