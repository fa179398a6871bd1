"""The expert table (expert and random returns of every bundled expert, foundation issue) now runs on the sweep
runner as the ``expert_table`` experiment (``benchmarks/runner/experiments/expert_table.py``); this script is
kept so the old command still works.

``--env ID`` (repeatable) is ``--only task=ID,...``, ``--episodes N`` is ``--set episodes=N`` and ``--seed S``
``--set seed=S``; any other argument is ``sweep.py``'s (``--report-only``, ``--dry-run``, ...).  Unlike before,
the bundled statistics (package data) are written only with ``--set install=true``.  ``--force`` is gone: the
runner has no rerun of finished cells.  It skips the cells that the current package version has finished and
runs a cell afresh when its settings differ (other ``--episodes`` or ``--seed``, ``--set install=true``) or
``sb3_slil/`` has changed; rows from before the runner are never "finished", so they are measured again.

    python benchmarks/expert_table.py [--env ID ...] [--episodes 50] [--seed 1000] [--set install=true]
"""

from __future__ import annotations

import argparse
import sys

from sweep import main


class ForceGone(Exception):
    pass


def sweep_args(argv) -> list:
    """``sweep.py`` arguments for this script's (old) arguments; :class:`ForceGone` for ``--force``."""
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--env", action="append", default=None)
    parser.add_argument("--episodes", default=None)
    parser.add_argument("--seed", default=None)
    parser.add_argument("--force", action="store_true")
    args, rest = parser.parse_known_args(argv)
    if args.force:
        raise ForceGone("--force is gone: the runner skips cells this package version has finished; other "
                        "--episodes/--seed, or a change to sb3_slil/, runs them afresh")
    out = ["expert_table"]
    if args.env:
        out += ["--only", f"task={','.join(args.env)}"]
    if args.episodes is not None:
        out += ["--set", f"episodes={args.episodes}"]
    if args.seed is not None:
        out += ["--set", f"seed={args.seed}"]
    return [*out, *rest]


if __name__ == "__main__":
    if "-h" in sys.argv[1:] or "--help" in sys.argv[1:]:
        print(__doc__)
        sys.exit(0)
    try:
        forwarded = sweep_args(sys.argv[1:])
    except ForceGone as exc:
        print(f"expert_table.py: error: {exc}", file=sys.stderr)
        sys.exit(2)
    sys.exit(main(forwarded))
