"""Run the pending cells of an experiment on a backend, filing each finished cell's rows as it comes back."""

from __future__ import annotations

import datetime as dt
import signal
from pathlib import Path
from typing import Any, Dict, List, Sequence, Tuple

from runner.cells import Cell
from runner.store import ResultStore


def cell_workdir(root: Path, cell: Cell, package: str) -> Path:
    """``<root>/<experiment>/<cell id>-<package version>``: another package version starts the cell afresh."""
    return Path(root) / cell.experiment / f"{cell.id}-{package}"


def default_workroot() -> Path:
    from sb3_slil.common.paths import cache_dir

    return cache_dir() / "sweeps"


def shard(cells: Sequence[Cell], index: int, count: int) -> List[Cell]:
    """Round-robin share ``index`` of ``count`` of the grid (by grid position, so shards never overlap)."""
    if not 0 <= index < count:
        raise ValueError(f"shard {index}/{count}: need 0 <= I < N")
    return [cell for k, cell in enumerate(cells) if k % count == index]


def stamp(package: str, commit: str) -> Dict[str, str]:
    """Columns every row carries: code, command, machine (date is added when the cell is filed)."""
    from runner.provenance import command_line, machine

    return {"package": package, "code": commit, "command": command_line(), "machine": machine()}


class Terminated(Exception):
    """SIGTERM reached the runner (``args[0]``: the signal number)."""


def _raise_terminated(signum, _frame):
    raise Terminated(signum)


#: attempts a cell gets when its worker dies under it (killed, out of memory); an error the cell raises itself
#: is not retried (it would fail again the same way)
ATTEMPTS = 2


def run_sweep(experiment, cells: Sequence[Cell], store: ResultStore, backend, workroot: Path,
              stamp_columns: Dict[str, str], progress: bool = True) -> Dict[str, int]:
    """Run ``cells`` (the caller has left out finished ones) with at most ``backend.capacity`` in flight.

    A finished cell's rows are filed in one atomic replace; each failed attempt is filed as a failure row with
    its error line and the others go on.  A cell whose worker died is run once more (it resumes from its last
    checkpoint).  SIGTERM (:class:`Terminated`) and SIGINT stop the workers at once (each cell keeps its last
    checkpoint).  Returns ``{"done": n, "failed": n}``, ``failed`` counting the cells that failed in the end.
    """
    from tqdm import tqdm

    package = stamp_columns["package"]
    queue = list(cells)
    in_flight: Dict[Any, Cell] = {}
    attempts: Dict[Cell, int] = {}
    counts = {"done": 0, "failed": 0}
    bar = tqdm(total=len(queue), unit="cell", desc=experiment.name, disable=not progress, dynamic_ncols=True)
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    cancelled = False
    try:
        while queue or in_flight:
            while queue and len(in_flight) < backend.capacity:
                cell = queue.pop(0)
                attempts[cell] = attempts.get(cell, 0) + 1
                workdir = cell_workdir(workroot, cell, package)
                in_flight[backend.submit(experiment, cell, str(workdir), package)] = cell
            bar.set_postfix_str(f"running {len(in_flight)}, failed {counts['failed']}")
            for handle in backend.wait(list(in_flight)):
                cell = in_flight.pop(handle)
                lost = False
                try:
                    outcome = backend.result(handle)
                except Exception as exc:  # noqa: BLE001 - a worker that died (killed, out of memory)
                    lost = True
                    outcome = {"rows": [], "wall_s": float("nan"), "error": f"worker lost: {type(exc).__name__}: "
                               f"{str(exc).splitlines()[0] if str(exc) else ''}"}
                now = dt.datetime.now().isoformat(timespec="seconds")
                base = {**cell.columns(), **stamp_columns, "date": now, "wall_s": round(outcome["wall_s"], 3)}
                if outcome["error"] is None:
                    store.record([{**base, **row} for row in outcome["rows"]])
                    counts["done"] += 1
                    bar.update(1)
                    continue
                store.record_failure({**base, "error": outcome["error"], "attempt": attempts[cell],
                                      "log": str(cell_workdir(workroot, cell, package) / "log.txt")})
                if lost and attempts[cell] < ATTEMPTS:
                    queue.append(cell)
                    bar.write(f"failed, to be retried: {cell.id}: {outcome['error']}")
                else:
                    counts["failed"] += 1
                    bar.write(f"failed: {cell.id}: {outcome['error']}")
                    bar.update(1)
            bar.set_postfix_str(f"running {len(in_flight)}, failed {counts['failed']}")
    except (KeyboardInterrupt, Terminated):
        cancelled = True
        raise
    finally:
        signal.signal(signal.SIGTERM, previous)
        bar.close()
        backend.close(cancel=cancelled)
    return counts


def row_cell(row: Dict[str, str]) -> Cell:
    """The cell a runner row was made by (its fields are in the row's columns)."""
    import json

    demos = row.get("n_demonstrations")
    return Cell.make(row["experiment"], row["task"], row["method"], int(demos) if demos else None,
                     int(row["seed"]), int(row["timesteps"]), json.loads(row.get("overrides") or "{}"))


def cell_seconds(rows: Sequence[Dict[str, str]]) -> Dict[tuple, Tuple[Dict[str, str], float]]:
    """(cell id, package) -> (one of the cell's rows, the CPU seconds it took) for every finished cell whose
    worker recorded its time (a lost worker's NaN is left out).  The seconds are the worker's ``wall_s`` or,
    where larger, the training seconds the cell's curve summed over all its attempts (its rows' ``train_s``):
    ``wall_s`` times the last attempt only, so a cell resumed from a checkpoint near its end would otherwise
    seem nearly free."""
    cells: Dict[tuple, Tuple[Dict[str, str], float]] = {}
    for row in rows:
        wall = row.get("wall_s")
        if not row.get("cell_id") or wall in (None, "") or float(wall) != float(wall):
            continue
        key = (row["cell_id"], row.get("package", ""))
        seconds = max(float(wall), _float(row.get("train_s")), cells[key][1] if key in cells else 0.0)
        cells[key] = (row, seconds)
    return cells


def _float(value) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        return 0.0
    return number if number == number else 0.0


def estimate_seconds(experiment, cell: Cell, finished: Sequence[Dict[str, str]]) -> float:
    """CPU seconds ``cell`` should take: seconds per unit of work (``experiment.work``: env steps by default) of
    the finished cells (:func:`cell_seconds`) of the same task and method, else of the same method on any task
    (a tuned setting's price carries over from one task to the next far better than the constant), else the
    experiment's ``seconds_per_step`` constant."""
    same_task, same_method = [], []
    for row, seconds in cell_seconds(finished).values():
        if row.get("method") != cell.method:
            continue
        work = experiment.work(row_cell(row))
        if work > 0:
            (same_task if row.get("task") == cell.task else same_method).append(seconds / work)
    rates = same_task or same_method
    rate = sum(rates) / len(rates) if rates else experiment.seconds_per_step
    return rate * experiment.work(cell)
