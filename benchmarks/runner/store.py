"""Result rows of a sweep: one CSV per experiment, each finished cell's rows added in one atomic replace.

``<results>/<experiment>.csv`` holds the rows of finished cells and ``<results>/<experiment>.failures.csv`` one
row per failed attempt (its error line).  Every change rewrites the file whole into a temporary file and
``os.replace``s it, under an exclusive lock on ``<file>.lock`` (several shard runners may share the folder):
a kill at any moment leaves the old file or the new one, never a half-written row, and a cell already on file
is never added twice.  A cell is done when the CSV holds its ``cell_id`` for the current package version.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
from pathlib import Path
from typing import Dict, Iterator, List, Optional, Sequence

from sb3_slil.common.atomic import write_text_atomic

#: columns that change from one run of the same cell to the next (left out when rows are compared)
VOLATILE_COLUMNS = ("date", "wall_s", "command", "machine", "code")


def read_csv(path: Path) -> List[Dict[str, str]]:
    if not path.is_file():
        return []
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _write_csv(path: Path, rows: Sequence[Dict[str, object]]) -> None:
    header: List[str] = []
    for row in rows:
        header += [key for key in row if key not in header]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=header, restval="")
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(path, buffer.getvalue())


@contextlib.contextmanager
def _locked(path: Path) -> Iterator[None]:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path.with_name(path.name + ".lock"), "a") as handle:
        fcntl.flock(handle, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


class ResultStore:
    """The rows of one experiment in ``results_dir``.

    :param results_dir: folder of the CSV files (shared by every machine of a cluster sweep).
    :param experiment: the experiment's name (the files are ``<experiment>.csv`` and
        ``<experiment>.failures.csv``).
    """

    def __init__(self, results_dir: Path, experiment: str):
        self.path = Path(results_dir) / f"{experiment}.csv"
        self.failures_path = Path(results_dir) / f"{experiment}.failures.csv"

    def rows(self) -> List[Dict[str, str]]:
        return read_csv(self.path)

    def failures(self) -> List[Dict[str, str]]:
        return read_csv(self.failures_path)

    def done_ids(self, package: Optional[str]) -> set:
        """Ids of the cells finished by package version ``package`` (None: by any version)."""
        # rows without a cell_id are an experiment's older rows from before the runner: kept, never "done"
        return {r["cell_id"] for r in self.rows() if r.get("cell_id") and (package is None
                                                                          or r.get("package") == package)}

    def record(self, rows: Sequence[Dict[str, object]]) -> bool:
        """Add one finished cell's rows (all with the same ``cell_id`` and ``package``) in one atomic replace;
        False, and nothing written, when that cell is on file already (a worker that outlived its runner)."""
        if not rows:
            raise ValueError("a finished cell must produce at least one row")
        keys = {(r["cell_id"], r["package"]) for r in rows}
        if len(keys) != 1:
            raise ValueError(f"rows of several cells or versions in one record: {sorted(keys)}")
        (cell_id, package), = keys
        with _locked(self.path):
            existing = self.rows()
            if any(r.get("cell_id") == cell_id and r.get("package") == str(package) for r in existing):
                return False
            _write_csv(self.path, [*existing, *rows])
        return True

    def record_failure(self, row: Dict[str, object]) -> None:
        """Add one failed attempt (``cell_id``, ``package``, ``error``, ...)."""
        with _locked(self.failures_path):
            _write_csv(self.failures_path, [*self.failures(), row])
