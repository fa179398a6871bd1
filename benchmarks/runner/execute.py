"""What a worker does with one cell: one torch thread, output into the cell's log file, errors caught and
returned as one line (the traceback goes to the log), a lock so two workers never run the same cell folder."""

from __future__ import annotations

import contextlib
import fcntl
import os
import threading
import time
import traceback
from pathlib import Path
from typing import Any, Dict, Optional

LOG = "log.txt"
#: pins the package version cells are keyed by (default: the git tree of sb3_slil/); tests set it so that a
#: commit made elsewhere while they run does not start their cells afresh
PACKAGE_ENV = "SB3_SLIL_SWEEP_PACKAGE"


#: seconds between a worker's looks at its runner
PARENT_POLL_S = 0.5


def _exit_when_orphaned(parent: int) -> None:
    # a pool worker blocks on its task queue once its cell is done, and that queue never closes when the runner
    # is killed (each worker holds its write end too): without this it would wait there forever
    while os.getppid() == parent:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def init_worker(parent: Optional[int] = None) -> None:
    """Process set-up: one thread each (cells run side by side; one thread also makes CPU runs reproducible).

    :param parent: the runner's pid; the worker ends itself, its cell wherever it is (the cell keeps its last
        checkpoint), as soon as that process is gone, however it ended.
    """
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    if parent is not None:
        threading.Thread(target=_exit_when_orphaned, args=(parent,), daemon=True).start()
    import torch

    torch.set_num_threads(1)


def execute_cell(experiment, cell, workdir: str, package: str) -> Dict[str, Any]:
    """Run ``experiment.run(cell, workdir)`` here; returns ``{"cell_id", "rows", "wall_s", "error"}`` where
    ``error`` is None or the exception's one-line summary.

    :param package: the driver's package version; a worker whose checkout differs refuses the cell (on a cluster
        every node must run the same code, or rows would be filed under a version that did not make them).
    """
    from runner.provenance import code_version

    init_worker()
    workdir_path = Path(workdir)
    workdir_path.mkdir(parents=True, exist_ok=True)
    start = time.perf_counter()
    with open(workdir_path / ".lock", "a") as lock, open(workdir_path / LOG, "a", buffering=1) as log:
        # a worker orphaned by a killed runner may still hold this cell: wait for it, then resume its checkpoint
        fcntl.flock(lock, fcntl.LOCK_EX)
        print(f"--- {time.strftime('%Y-%m-%d %H:%M:%S')} {cell.id} (pid {os.getpid()})", file=log)
        try:
            mine = os.environ.get(PACKAGE_ENV) or code_version()["package"]
            if mine != package:
                raise RuntimeError(f"this worker runs package version {mine}, the runner {package}")
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                rows = list(experiment.run(cell, workdir_path))
            if not rows:
                raise RuntimeError("the cell function returned no rows")
            error = None
        except Exception as exc:  # noqa: BLE001 - any failure of a cell is recorded, the sweep goes on
            traceback.print_exc(file=log)
            rows, error = [], (f"{type(exc).__name__}: {exc}".splitlines() or [type(exc).__name__])[0]
        wall_s = time.perf_counter() - start
        print(f"--- {'failed: ' + error if error else 'done'} in {wall_s:.1f} s", file=log)
    return {"cell_id": cell.id, "rows": rows, "wall_s": wall_s, "error": error}
