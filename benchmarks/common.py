"""Helpers every benchmark script shares: resumable CSV rows and RESULTS.md sections stamped with their command."""

from __future__ import annotations

import csv
import datetime as dt
import functools
import io
import os
import platform
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Dict, Iterable, List

RESULTS_DIR = Path(__file__).resolve().parent / "results"
RESULTS_MD = RESULTS_DIR / "RESULTS.md"


def command_line() -> str:
    """The command that is running, as someone would retype it from the repository root."""
    script = Path(sys.argv[0]).resolve()
    try:
        script = script.relative_to(Path.cwd())
    except ValueError:
        pass
    return " ".join(["python", shlex.quote(str(script)), *map(shlex.quote, sys.argv[1:])])


def _git(*args: str) -> str:
    root = Path(__file__).resolve().parent.parent
    return subprocess.run(["git", *args], cwd=root, capture_output=True, text=True, check=True).stdout.strip()


@functools.lru_cache(maxsize=None)
def code_version() -> Dict[str, str]:
    """What code a benchmark runs: ``commit`` (HEAD) and ``package`` (the git tree of sb3_slil/, which changes
    only when the package does; ``+dirty`` with uncommitted changes there).  A resumable benchmark keys its runs
    by ``package``, so rows made by another version of the package are neither resumed nor mixed in.  Cached:
    the first call, at start-up, names the code that was imported."""
    try:
        commit, package = _git("rev-parse", "--short", "HEAD"), _git("rev-parse", "--short", "HEAD:sb3_slil")
        dirty = _git("status", "--porcelain", "--untracked-files=no", "sb3_slil")
    except (OSError, subprocess.CalledProcessError):
        return {"commit": "unknown", "package": "unknown"}
    return {"commit": commit, "package": package + ("+dirty" if dirty else "")}


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    return f"{os.cpu_count()} CPU cores, {cpu}, Python {platform.python_version()}"


def read_rows(path: Path) -> List[Dict[str, str]]:
    if not path.is_file():
        return []
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def append_row(path: Path, row: Dict[str, object]) -> None:
    """Append one finished run (a killed sweep loses no row); a row with new columns widens the file's header."""
    from sb3_slil.common.atomic import write_text_atomic

    path.parent.mkdir(parents=True, exist_ok=True)
    rows = read_rows(path)
    header = list(rows[0].keys()) if rows else []
    if rows and set(row) <= set(header):
        with open(path, "a", newline="") as handle:
            csv.DictWriter(handle, fieldnames=header).writerow(row)
            handle.flush()
            os.fsync(handle.fileno())
        return
    header += [key for key in row if key not in header]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=header)
    writer.writeheader()
    writer.writerows([*rows, row])
    write_text_atomic(path, buffer.getvalue())


def mean_std(values: Iterable[float], digits: int = 2) -> str:
    """``values``' mean ± std for a table cell; one value alone is written bare (its std over one seed is not
    0, it is not measured); none: "—"."""
    import numpy as np

    values = [float(v) for v in values if not np.isnan(float(v))]
    if not values:
        return "—"
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    return f"{np.mean(values):.{digits}f} ± {np.std(values):.{digits}f}"


def write_section(name: str, title: str, body_lines: Iterable[str], path: Path = RESULTS_MD) -> None:
    """Replace (or add) the section ``name`` of RESULTS.md (or of ``path``), stamped with command, machine and
    date."""
    from sb3_slil.common.atomic import write_text_atomic

    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    stamp = [
        f"_Made by `{command_line()}` on {dt.date.today().isoformat()} ({machine()})._",
        "",
    ]
    section = "\n".join([start, f"## {title}", "", *stamp, *body_lines, end])
    header = "# Results\n\nEach section says the command that made it.\n"
    path = Path(path)
    text = path.read_text() if path.is_file() else header
    pattern = re.compile(re.escape(start) + ".*?" + re.escape(end), re.S)
    text = pattern.sub(lambda _: section, text) if pattern.search(text) else text.rstrip() + "\n\n" + section
    write_text_atomic(path, text.rstrip() + "\n")
