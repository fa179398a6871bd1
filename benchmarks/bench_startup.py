"""What installing sb3_slil costs a Python program that never touches RL-Zoo (SLIL issue, item 4).

The only thing the package runs at interpreter start is its ``sb3_slil_zoo.pth`` line, which imports the tiny
``sb3_slil_zoo_hook`` module.  This script makes two bare virtual environments (no pip, no system packages),
copies exactly those two files into the second one's site-packages, and times ``python -c pass`` in both,
interleaved, ``--runs`` times each.  It reports the medians and their difference (goal: under 20 ms).

    python benchmarks/bench_startup.py [--runs 40]
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import sysconfig
import tempfile
import time
import venv
from pathlib import Path

from runner.provenance import command_line
from runner.reporting import RESULTS_DIR, append_row, write_section

ROOT = Path(__file__).resolve().parent.parent
CSV = RESULTS_DIR / "bench_startup.csv"


def _site_packages(env: Path) -> Path:
    relative = Path(sysconfig.get_path("purelib")).relative_to(sysconfig.get_path("data"))
    return env / relative


def _time(python: Path) -> float:
    started = time.perf_counter()
    subprocess.run([str(python), "-c", "pass"], check=True)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=40)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bare, hooked = Path(tmp) / "bare", Path(tmp) / "hooked"
        for env in (bare, hooked):
            venv.create(env, with_pip=False)
        for name in ("sb3_slil_zoo.pth", "sb3_slil_zoo_hook.py"):
            shutil.copy(ROOT / name, _site_packages(hooked) / name)
        check = subprocess.run([str(hooked / "bin" / "python"), "-c",
                                "import sys; print(any(type(f).__name__ == '_ZooFinder' for f in sys.meta_path))"],
                               capture_output=True, text=True, check=True)
        assert check.stdout.strip() == "True", "the hook did not load in the test environment"
        times = {"bare": [], "hooked": []}
        for _ in range(3):  # warm the file cache
            _time(bare / "bin" / "python"), _time(hooked / "bin" / "python")
        for _ in range(args.runs):
            times["bare"].append(_time(bare / "bin" / "python"))
            times["hooked"].append(_time(hooked / "bin" / "python"))
    bare_ms = 1000 * statistics.median(times["bare"])
    hooked_ms = 1000 * statistics.median(times["hooked"])
    row = {"runs": args.runs, "bare_median_ms": round(bare_ms, 2), "with_sb3_slil_median_ms": round(hooked_ms, 2),
           "difference_ms": round(hooked_ms - bare_ms, 2), "python": sys.version.split()[0],
           "command": command_line()}
    append_row(CSV, row)
    print(row)
    write_section("bench_startup", "Interpreter start-up with sb3_slil installed (SLIL issue)", [
        "| `python -c pass` | median of runs (ms) |", "|---|---:|",
        f"| bare virtual environment | {bare_ms:.1f} |",
        f"| same, with sb3_slil's start-up files (`sb3_slil_zoo.pth` + hook) | {hooked_ms:.1f} |",
        f"| difference | {hooked_ms - bare_ms:+.1f} |", "",
        f"{args.runs} interleaved runs each. The hook only adds an import finder; RL-Zoo, torch and sb3_slil "
        "itself load only when a program imports RL-Zoo. Raw rows: `benchmarks/results/bench_startup.csv`.",
    ])


if __name__ == "__main__":
    main()
