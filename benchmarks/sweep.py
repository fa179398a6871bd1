"""One runner for every benchmark: the cells of an experiment, resumable, on a process pool or a Ray cluster.

    python benchmarks/sweep.py EXPERIMENT [--backend process|ray] [--address ADDR] [--workers N]
                               [--shard I/N] [--only FIELD=VALUE[,VALUE...] ...] [--set KEY=VALUE ...]
                               [--dry-run] [--report-only]

Finished cells' rows go to ``benchmarks/results/<experiment>.csv`` (failed attempts, with their error line, to
``<experiment>.failures.csv``), each cell's rows in one atomic replace; a rerun skips the cells that the current
package version has finished and resumes the others from their last checkpoint.  Each cell's folder
(``$SB3_SLIL_CACHE/sweeps/<experiment>/<cell id>-<package version>``, default cache ``~/.cache/sb3_slil``)
holds its log, checkpoints and TensorBoard logs.  Then the experiment's report redraws its RESULTS.md section
and plots.  A cell whose worker died is run once more.  The exit status is the number of cells that failed in
the end (at most 255); 2 for bad input or a damaged results file (one line naming it); 128 + the signal when
stopped by SIGTERM or SIGINT.  A results file's cut last line is moved to ``<file>.damaged`` (with a message)
and its cell run again.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from pathlib import Path

from runner.execute import PACKAGE_ENV
from runner.provenance import code_version
from runner.reporting import RESULTS_DIR


class _CliError(Exception):
    pass


def _parse_shard(text: str):
    try:
        index, count = (int(part) for part in text.split("/"))
    except ValueError:
        raise _CliError(f"--shard {text!r}: expected I/N, e.g. 0/2") from None
    if not 0 <= index < count:
        raise _CliError(f"--shard {text!r}: need 0 <= I < N")
    return index, count


def _whole_number(text: str, key: str, value, least: int) -> int:
    """``value`` as an int when it is a whole number (``1e5`` too) of at least ``least``, else the flag's error
    (a cell field that is not one would fail in every cell, or run a nonsense budget and file its rows)."""
    if isinstance(value, float) and value.is_integer():
        value = int(value)
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise _CliError(f"--set {text!r}: {key} must be a whole number of at least {least}")
    return value


def _parse_override(text: str, experiment):
    """``KEY=VALUE``, VALUE read as JSON (``1e-3``, ``true``, ``[64, 64]``, ``{"net_arch": [16]}``) or a string."""
    key, sep, raw = text.partition("=")
    if not sep or not key.isidentifier():
        raise _CliError(f"--set {text!r}: expected KEY=VALUE with KEY a name, e.g. --set lambda_gate=3")
    try:
        value = json.loads(raw)
    except json.JSONDecodeError:
        value = raw
    if key == "timesteps":
        value = _whole_number(text, key, value, 0)
    elif key == "n_demonstrations":
        value = None if value in (None, "all") else _whole_number(text, key, value, 1)
    if key not in ("timesteps", "n_demonstrations") and experiment.check_override is not None:
        try:
            experiment.check_override(key, value)
        except ValueError as exc:
            raise _CliError(f"--set {text!r}: {exc}") from None
    return key, value


#: cell fields ``--only`` selects by
FILTER_FIELDS = ("task", "method", "variant", "n_demonstrations", "seed", "timesteps")


def _field(cell, key: str, experiment=None) -> str:
    if key == "variant":  # the experiment's name for a method with overrides (its method without one)
        return experiment.variant_name(cell) if experiment is not None else cell.method
    value = getattr(cell, key)
    return "all" if value is None else str(value)


def _select(cells, texts, experiment=None):
    """The cells whose fields take one of the values ``--only FIELD=V1,V2`` names (every ``--only`` must hold)."""
    for text in texts:
        key, sep, raw = text.partition("=")
        if not sep or key not in FILTER_FIELDS or not raw:
            raise _CliError(f"--only {text!r}: expected FIELD=VALUE[,VALUE...] with FIELD one of "
                            f"{', '.join(FILTER_FIELDS)}")
        values = set(raw.split(","))
        selected = [cell for cell in cells if _field(cell, key, experiment) in values]
        if not selected:
            known = ", ".join(dict.fromkeys(_field(cell, key, experiment) for cell in cells))
            raise _CliError(f"--only {text!r}: no cell left; {key} values here: {known}")
        cells = selected
    return cells


def _apply(cells, overrides):
    """Overrides on every cell: ``timesteps`` and ``n_demonstrations`` replace those fields, others join the
    learner kwargs (and so the cell id). A cell with ``timesteps`` 0 (BC, an expert's statistics: no env-step
    budget) keeps it: a new budget would not change what it runs, only its id, so it would run again."""
    from runner.cells import Cell

    out = []
    for cell in cells:
        fields = {"timesteps": cell.timesteps, "n_demonstrations": cell.n_demonstrations}
        extra = dict(cell.overrides)
        for key, value in overrides:
            if key == "timesteps" and not cell.timesteps:
                continue
            if key in fields:
                fields[key] = value
            else:
                extra[key] = value
        out.append(Cell.make(cell.experiment, cell.task, cell.method, fields["n_demonstrations"], cell.seed,
                             fields["timesteps"], extra))
    return out


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("experiment", help="an experiment's name (an unknown one lists the known ones)")
    parser.add_argument("--backend", choices=["process", "ray"], default="process")
    parser.add_argument("--address", default=None, help="Ray cluster address ('auto': the running cluster)")
    parser.add_argument("--workers", type=int, default=None, help="cells at once, at least 1 (default: all CPUs)")
    parser.add_argument("--shard", default=None, metavar="I/N", help="run only share I of N of the grid")
    parser.add_argument("--only", action="append", default=[], metavar="FIELD=VALUE[,VALUE...]",
                        help=f"run only the cells with one of these values (repeatable; FIELD: "
                             f"{', '.join(FILTER_FIELDS)}; n_demonstrations 'all' for all demonstrations)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", dest="overrides",
                        help="override on every cell (repeatable); timesteps / n_demonstrations, or a learner "
                             "argument (value read as JSON)")
    parser.add_argument("--dry-run", action="store_true", help="list the cells, done or pending, and a CPU "
                                                                "time estimate; run nothing")
    parser.add_argument("--report-only", action="store_true", help="redraw the report from the rows on file")
    parser.add_argument("--results-dir", type=Path, default=RESULTS_DIR, help="CSV, RESULTS.md and plots")
    parser.add_argument("--no-progress", action="store_true")
    parser.add_argument("--rekey-packages", action="store_true",
                        help="first rename the rows' package versions as runner.provenance.package_version names "
                             "them now (after its definition changed), so rows of an equal package count as done; "
                             "it rewrites the CSV files, --dry-run or not")
    return parser


def main(argv=None) -> int:
    from runner import experiments
    from runner.dispatch import Terminated, shard
    from runner.store import DamagedCSV, ResultStore

    args = build_parser().parse_args(argv)
    version = code_version()  # fixed now: the code this process imported
    try:
        if args.workers is not None and args.workers < 1:  # 0 would read as "all CPUs", -1 fail in the pool
            raise _CliError(f"--workers {args.workers}: need at least 1 (leave it out for all CPUs)")
        experiment = experiments.get(args.experiment)
        overrides = [_parse_override(text, experiment) for text in args.overrides]
        cells = _select(_apply(experiment.grid(), overrides), args.only, experiment)
        if args.shard:
            cells = shard(cells, *_parse_shard(args.shard))
        store = ResultStore(args.results_dir, experiment.name)
        for message in store.set_aside_cut_line():  # a cut last line: its cell is then run again
            print(f"sweep.py: {message}", file=sys.stderr)
        if args.rekey_packages:
            from runner.provenance import renamed_version

            try:
                renamed = store.rekey(renamed_version)
            except ValueError as exc:  # two rows of one evaluation would share a version
                raise _CliError(str(exc)) from None
            for old, new in sorted(renamed.items()):
                print(f"sweep.py: {store.path.name}: rows of package {old} are now keyed {new}", file=sys.stderr)
        return _sweep(args, experiment, cells, store, version)
    except (experiments.UnknownExperimentError, _CliError, DamagedCSV) as exc:
        print(f"sweep.py: error: {exc}", file=sys.stderr)
        return 2
    except (KeyboardInterrupt, Terminated) as exc:
        signum = exc.args[0] if isinstance(exc, Terminated) else signal.SIGINT
        print(f"sweep.py: stopped by {signal.Signals(signum).name}; a rerun resumes the unfinished cells",
              file=sys.stderr)
        return 128 + signum


def _sweep(args, experiment, cells, store, version) -> int:
    """Run the pending cells (or list them, for ``--dry-run``), then redraw the report; the exit status."""
    from runner.dispatch import default_workroot, estimate_seconds, run_sweep, stamp

    package = os.environ.get(PACKAGE_ENV) or version["package"]
    counts = {"failed": 0}
    if not args.report_only:
        done = store.done_ids(package)
        pending = [cell for cell in cells if cell.id not in done]
        if args.dry_run:
            finished = store.rows()
            failed = {r["cell_id"] for r in store.failures() if r.get("package") == package}
            total = 0.0
            for cell in cells:
                status = "done" if cell.id in done else ("failed before" if cell.id in failed else "pending")
                seconds = 0.0 if cell.id in done else estimate_seconds(experiment, cell, finished)
                total += seconds
                print(f"{status:13s} {seconds:9.0f} s  {cell.id}")
            print(f"{len(cells)} cells: {len(cells) - len(pending)} done, {len(pending)} pending, about "
                  f"{total:.0f} CPU-seconds ({total / 3600:.2f} CPU-hours) to go (package {package})")
            return 0
        from runner.backends import make_backend

        print(f"{experiment.name}: {len(cells)} cells, {len(cells) - len(pending)} done, {len(pending)} to run "
              f"(package {package})", file=sys.stderr)
        if pending:
            backend = make_backend(args.backend, args.address, args.workers)
            counts = run_sweep(experiment, pending, store, backend, default_workroot(),
                               stamp(package, version["commit"]), progress=not args.no_progress)
        if counts["failed"]:
            print(f"{counts['failed']} cell(s) failed; see {store.failures_path}", file=sys.stderr)
    if experiment.report is not None:
        experiment.report(store.rows(), Path(args.results_dir))
    return min(counts["failed"], 255)


if __name__ == "__main__":
    sys.exit(main())
