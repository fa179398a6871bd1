"""Result rows of a sweep: one CSV per experiment, each finished cell's rows added in one atomic replace.

``<results>/<experiment>.csv`` holds the rows of finished cells and ``<results>/<experiment>.failures.csv`` one
row per failed attempt (its error line).  Every change rewrites the file whole into a temporary file and
``os.replace``s it, under an exclusive lock on ``<file>.lock`` (several shard runners may share the folder):
a kill at any moment leaves the old file or the new one, never a half-written row, and a cell already on file
is never added twice.  A cell is done when its rows for the current package version reach its budget
(:func:`cell_complete`): a file cut short by hand, a copy or a merge makes its last cell run again.

A file this module did not write may still be damaged: reading one raises :class:`DamagedCSV`, one line naming
file and line; :meth:`ResultStore.set_aside_cut_line` moves a cut last line into ``<file>.damaged`` and keeps
every other row as it was.
"""

from __future__ import annotations

import contextlib
import csv
import fcntl
import io
from pathlib import Path
from typing import Dict, Iterator, List, NamedTuple, Optional, Sequence, Tuple

from sb3_slil.common.atomic import write_text_atomic

#: columns that change from one run of the same cell to the next (left out when rows are compared)
VOLATILE_COLUMNS = ("date", "wall_s", "command", "machine", "code")


class DamagedCSV(ValueError):
    """A results file that cannot be read as written; the message is one line, ``<file>:<line>: what``."""


class _Damage(NamedTuple):
    line: int  # where the damaged record begins
    offset: int  # its first character in the text
    what: str
    last: bool  # nothing follows it


def _scan(text: str) -> Tuple[List[Dict[str, str]], Optional[_Damage]]:
    """The rows of ``text`` up to its first damaged record, and that record (None when there is none).

    Damaged is a record whose field count is not the header's, text the csv module refuses, or a last line
    without its line end (every write here ends its last line, so a missing one means the file was cut).
    """
    lines = io.StringIO(text, newline="").readlines()
    reader = csv.reader(lines)
    header: Optional[List[str]] = None
    rows: List[Dict[str, str]] = []
    start = 1  # the line the next record begins on (a quoted field may span lines)
    try:
        for fields in reader:
            cut = reader.line_num == len(lines) and not text.endswith("\n")
            if fields and (cut or header is not None and len(fields) != len(header)):
                counted = f"{len(fields)} fields where the header has {len(header)}" if header else "the header"
                what = f"cut short ({counted}, no line end)" if cut else counted
                return rows, _Damage(start, len("".join(lines[:start - 1])), what, reader.line_num == len(lines))
            if fields and header is None:
                header = fields
            elif fields:
                rows.append(dict(zip(header, fields, strict=True)))
            start = reader.line_num + 1
    except csv.Error as exc:
        return rows, _Damage(start, len("".join(lines[:start - 1])), str(exc), reader.line_num >= len(lines))
    return rows, None


def read_csv(path: Path) -> List[Dict[str, str]]:
    """The rows of ``path`` ([] when there is no file); :class:`DamagedCSV` when a line is damaged."""
    if not path.is_file():
        return []
    with open(path, newline="") as handle:
        rows, damage = _scan(handle.read())
    if damage is not None:
        raise DamagedCSV(f"{path}:{damage.line}: {damage.what}")
    return rows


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


def cell_complete(rows: Sequence[Dict[str, str]]) -> bool:
    """Whether one cell's rows (one package version, at least one row) hold the whole cell.

    A step-based cell (``timesteps`` > 0, one row per evaluation with its ``env_steps``) is whole when its last
    evaluation reached that budget; any other (BC, flows, expert statistics: ``timesteps`` 0 or rows that took
    no env steps, one row each) when it has its row.
    """
    budget = int(rows[0].get("timesteps") or 0)
    steps = [row.get("env_steps") for row in rows]
    if budget <= 0 or not all(steps):
        return True
    reached = max(int(float(s)) for s in steps)
    return reached == 0 or reached >= budget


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

    def set_aside_cut_line(self) -> List[str]:
        """Move a damaged last line of either file into ``<file>.damaged`` (appended, nothing lost), keeping the
        lines before it byte for byte; returns one message per line moved.  Damage before the last line is
        left for a person to mend: :class:`DamagedCSV`, and nothing written."""
        messages = []
        for path in (self.path, self.failures_path):
            if not path.is_file():
                continue
            with _locked(path):
                with open(path, newline="") as handle:
                    text = handle.read()
                _, damage = _scan(text)
                if damage is None:
                    continue
                if not damage.last:
                    raise DamagedCSV(f"{path}:{damage.line}: {damage.what}; mend or remove that line (nothing was "
                                     "changed)")
                damaged = path.with_name(path.name + ".damaged")
                with open(damaged, "a", newline="") as handle:
                    handle.write(text[damage.offset:].rstrip("\r\n") + "\r\n")
                write_text_atomic(path, text[:damage.offset])
                messages.append(f"{path}:{damage.line}: {damage.what}; set aside in {damaged}")
        return messages

    def done_ids(self, package: Optional[str]) -> set:
        """Ids of the cells finished by package version ``package`` (None: by any version)."""
        by_cell: Dict[Tuple[str, str], List[Dict[str, str]]] = {}
        for row in self.rows():
            # rows without a cell_id are an experiment's older rows from before the runner: kept, never "done"
            if row.get("cell_id") and (package is None or row.get("package") == package):
                by_cell.setdefault((row["cell_id"], row.get("package")), []).append(row)
        return {cell_id for (cell_id, _), rows in by_cell.items() if cell_complete(rows)}

    def record(self, rows: Sequence[Dict[str, object]]) -> bool:
        """Add one finished cell's rows (all with the same ``cell_id`` and ``package``) in one atomic replace;
        False, and nothing written, when that cell is on file whole already (a worker that outlived its runner).
        Of a cell on file in part (its last rows cut off), the rows on file stay and only the missing evaluations
        (by ``env_steps``) are added."""
        if not rows:
            raise ValueError("a finished cell must produce at least one row")
        keys = {(r["cell_id"], r["package"]) for r in rows}
        if len(keys) != 1:
            raise ValueError(f"rows of several cells or versions in one record: {sorted(keys)}")
        (cell_id, package), = keys
        with _locked(self.path):
            existing = self.rows()
            mine = [r for r in existing if r.get("cell_id") == cell_id and r.get("package") == str(package)]
            if mine and cell_complete(mine):
                return False
            filed = {r.get("env_steps") for r in mine}
            new = [r for r in rows if str(r.get("env_steps", "")) not in filed]
            if not new:
                return False
            _write_csv(self.path, [*existing, *new])
        return True

    def rekey(self, version_of) -> Dict[str, str]:
        """Rename the ``package`` of every row (both files) to ``version_of(package)``, for when what a package
        version means changes (``runner.provenance.package_version``): rows that the new definition names the
        current version then count as done.  Returns ``{old: new}`` for the versions renamed; one atomic replace
        per file.

        :raises ValueError: one cell's rows of two versions would then share one (nothing written)."""
        renamed: Dict[str, str] = {}
        for path in (self.path, self.failures_path):
            if not path.is_file():
                continue
            with _locked(path):
                rows = read_csv(path)
                for row in rows:
                    old = row.get("package") or ""
                    if old and old not in renamed:
                        renamed[old] = version_of(old)
                changed = [{**row, "package": renamed[row["package"]]} if row.get("package") else row
                           for row in rows]
                if path == self.path:  # one cell's rows of two old versions may not become one version's
                    sources: Dict[Tuple[str, str], set] = {}
                    for row, new in zip(rows, changed, strict=True):
                        if row.get("cell_id"):
                            sources.setdefault((row["cell_id"], new.get("package", "")), set()).add(
                                row.get("package", ""))
                    for (cell_id, version), olds in sources.items():
                        if len(olds) > 1:
                            olds = ", ".join(sorted(olds))
                            raise ValueError(f"{path}: cell {cell_id} has rows of versions {olds}, which would "
                                             f"all be version {version}; nothing was changed")
                if changed != rows:
                    _write_csv(path, changed)
        return {old: new for old, new in renamed.items() if old != new}

    def record_failure(self, row: Dict[str, object]) -> None:
        """Add one failed attempt (``cell_id``, ``package``, ``error``, ...)."""
        with _locked(self.failures_path):
            _write_csv(self.failures_path, [*self.failures(), row])
