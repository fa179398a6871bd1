"""Overhead of the sweep runner per cell: the ``smoke`` cells through ``sweep.py`` (process pool and Ray, one
worker) against the same cells called in a plain loop, interleaved in the same run (the machine is shared).
Also how ``--dry-run``'s CPU estimate (before any cell finished) compares with what the cells took.

    python benchmarks/bench_runner.py [--repeats 2] [--report-only]

Rows go to ``results/bench_runner.csv`` (one per timed run) and the table to RESULTS.md.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from runner.provenance import code_version, machine
from runner.reporting import RESULTS_DIR, append_row, read_rows, write_section

CSV = RESULTS_DIR / "bench_runner.csv"
HERE = Path(__file__).resolve().parent

#: the same cells, run by hand: one process, one thread, one after the other (run in benchmarks/, where
#: ``runner`` imports)
PLAIN_LOOP = """
import torch; torch.set_num_threads(1)
from pathlib import Path
from runner import experiments
experiment = experiments.get("smoke")
for cell in experiment.grid():
    experiment.run(cell, Path({work!r}) / cell.id)
"""


def _timed(command, env) -> float:
    start = time.perf_counter()
    subprocess.run(command, env=env, cwd=HERE, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def measure(repeats: int) -> None:
    from runner import experiments

    n_cells = len(experiments.get("smoke").grid())
    for repeat in range(repeats):
        for mode in ("plain", "process", "ray"):
            with tempfile.TemporaryDirectory() as tmp:
                env = {**os.environ, "SB3_SLIL_CACHE": str(Path(tmp) / "cache"), "OMP_NUM_THREADS": "1"}
                results = Path(tmp) / "results"
                estimate = ""
                if mode == "plain":
                    command = [sys.executable, "-c", PLAIN_LOOP.format(work=str(Path(tmp) / "w"))]
                else:
                    command = [sys.executable, str(HERE / "sweep.py"), "smoke", "--backend", mode, "--workers",
                               "1", "--results-dir", str(results), "--no-progress"]
                    dry = subprocess.run([*command, "--dry-run"], env=env, check=True, capture_output=True,
                                         text=True).stdout
                    estimate = sum(float(line.split()[1]) for line in dry.splitlines()[:-1])
                wall = _timed(command, env)
                cell_s = ""
                if mode != "plain":
                    rows = read_rows(results / "smoke.csv")
                    cell_s = round(sum(float(r) for r in {r["cell_id"]: r["wall_s"] for r in rows}.values()), 2)
                append_row(CSV, {"repeat": repeat, "mode": mode, "cells": n_cells, "wall_s": round(wall, 2),
                                 "cells_wall_s": cell_s, "dry_run_estimate_s": estimate,
                                 "package": code_version()["package"], "machine": machine(),
                                 "date": time.strftime("%Y-%m-%d %H:%M")})
                print(mode, repeat, round(wall, 1), flush=True)


def report() -> None:
    import numpy as np

    rows = read_rows(CSV)
    if not rows:
        return
    plain = np.mean([float(r["wall_s"]) for r in rows if r["mode"] == "plain"])
    n_cells = int(rows[0]["cells"])
    lines = ["| how | runs | wall time (s, mean) | over the plain loop, per cell (s) | cells' own time (s) | "
             "`--dry-run` estimate before any cell finished (s) |", "|---|---:|---:|---:|---:|---:|"]
    for mode, label in (("plain", "plain loop, one process"), ("process", "sweep.py, process pool, 1 worker"),
                        ("ray", "sweep.py, local Ray, 1 worker")):
        mine = [r for r in rows if r["mode"] == mode]
        if not mine:
            continue
        wall = np.mean([float(r["wall_s"]) for r in mine])
        cells = [float(r["cells_wall_s"]) for r in mine if r["cells_wall_s"]]
        estimate = [float(r["dry_run_estimate_s"]) for r in mine if r["dry_run_estimate_s"]]
        cells_text = f"{np.mean(cells):.1f}" if cells else "–"
        estimate_text = f"{np.mean(estimate):.0f}" if estimate else "–"
        lines.append(f"| {label} | {len(mine)} | {wall:.1f} | {(wall - plain) / n_cells:+.1f} | {cells_text} | "
                     f"{estimate_text} |")
    lines += ["", f"The `smoke` experiment's {n_cells} cells (SLIL, tiny settings, 512 CartPole steps each), one "
              "at a time, each run in a fresh cache; runs interleaved plain / process / Ray. Wall time includes "
              "interpreter start-up and imports (the plain loop's too), and for Ray starting a local instance. "
              "The cells' own time is what the runner recorded in `wall_s` (worker side: training, evaluation, "
              "checkpoints). The dry-run estimate uses the experiment's `seconds_per_step` constant, since no "
              "cell had finished; once cells have, it uses their recorded seconds per step instead. Raw rows: "
              "`benchmarks/results/bench_runner.csv`."]
    write_section("bench_runner", "Sweep runner overhead per cell (runner issue)", lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args()
    code_version()
    if not args.report_only:
        measure(args.repeats)
    report()


if __name__ == "__main__":
    main()
