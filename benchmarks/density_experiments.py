"""The density experiments (Fig. 9 and Table 1) now run on the sweep runner as the ``density`` experiment
(``benchmarks/runner/experiments/density.py``); this script is kept so the old commands still work.  Its old
options become ``sweep.py`` selections (``--env``, ``--trajectories``, ``--variants``, ``--seeds`` pick cells of
the grid; ``--iterations N`` is ``--set iterations=N``; ``--threads`` is gone: each cell runs on one thread, and
``--workers`` sets how many run at once); any other argument is ``sweep.py``'s.

    python benchmarks/density_experiments.py [--env Hopper-v4 --env Walker2d-v4] [--seeds 0 1 2]
    python benchmarks/density_experiments.py --report-only      # same as: python benchmarks/sweep.py density ...
"""

from __future__ import annotations

import argparse
import sys

from sweep import main


def sweep_args(argv) -> list:
    """``sweep.py`` arguments for this script's (old) arguments."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--env", action="append", default=None)
    parser.add_argument("--trajectories", nargs="+", default=None)
    parser.add_argument("--variants", nargs="+", default=None)
    parser.add_argument("--seeds", nargs="+", default=None)
    parser.add_argument("--iterations", default=None)
    parser.add_argument("--threads", default=None)
    args, rest = parser.parse_known_args(argv)
    out = ["density"]
    for field, values in (("task", args.env), ("n_demonstrations", args.trajectories), ("method", args.variants),
                          ("seed", args.seeds)):
        if values:
            out += ["--only", f"{field}={','.join(values)}"]
    if args.iterations is not None:
        out += ["--set", f"iterations={args.iterations}"]
    return out + rest


if __name__ == "__main__":
    if "-h" in sys.argv[1:] or "--help" in sys.argv[1:]:
        print(__doc__)
    sys.exit(main(sweep_args(sys.argv[1:])))
