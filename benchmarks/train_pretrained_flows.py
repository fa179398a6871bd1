"""The bundled flows are now trained on the sweep runner as the ``pretrained_flows`` experiment
(``benchmarks/runner/experiments/pretrained_flows.py``); this script is kept so the old command still works.

As before, it trains the flow of each task that has no bundled flow yet and installs it in the package data
(``--set install=true``), skips the tasks that have one, and redraws the table; ``--force`` retrains those too and
replaces their bundled flows (``--set install=overwrite``).  ``--env`` picks tasks, ``--iterations N`` is
``--set iterations=N``, ``--threads`` is gone (one thread per cell); any other argument is ``sweep.py``'s.

    python benchmarks/train_pretrained_flows.py [--env ID ...] [--iterations 2000] [--force]
"""

from __future__ import annotations

import argparse
import sys

from sweep import main


def sweep_args(argv) -> list:
    """``sweep.py`` arguments for this script's (old) arguments."""
    from sb3_slil.flows.pretrained import pretrained_path
    from sb3_slil.tasks import TASK_IDS

    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("--env", action="append", default=None)
    parser.add_argument("--iterations", default=None)
    parser.add_argument("--threads", default=None)
    parser.add_argument("--force", action="store_true")
    args, rest = parser.parse_known_args(argv)
    out = ["pretrained_flows"]
    if args.iterations is not None:
        out += ["--set", f"iterations={args.iterations}"]
    tasks = args.env or TASK_IDS
    if not args.force:
        tasks = [task for task in tasks if not pretrained_path(task).is_file()]
        if not tasks:  # every flow exists: nothing to train, as before; the table is redrawn
            return [*out, "--report-only", *rest]
    return [*out, "--only", f"task={','.join(tasks)}", "--set",
            "install=overwrite" if args.force else "install=true", *rest]


if __name__ == "__main__":
    if "-h" in sys.argv[1:] or "--help" in sys.argv[1:]:
        print(__doc__)
    sys.exit(main(sweep_args(sys.argv[1:])))
