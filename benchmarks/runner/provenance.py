"""What made a number: the command, the code (commit, and the package version cells and rows are keyed by) and
the machine, stamped on every row and RESULTS.md section."""

from __future__ import annotations

import functools
import os
import platform
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Dict


def command_line() -> str:
    """The command that is running, as someone would retype it from the repository root."""
    script = Path(sys.argv[0]).resolve()
    try:
        script = script.relative_to(Path.cwd())
    except ValueError:
        pass
    return " ".join(["python", shlex.quote(str(script)), *map(shlex.quote, sys.argv[1:])])


def _git(*args: str) -> str:
    root = Path(__file__).resolve().parents[2]  # the repository (this file: benchmarks/runner/provenance.py)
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
