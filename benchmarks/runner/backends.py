"""Where cells run: a local process pool (the default, nothing to start) or Ray tasks (one CPU each) on a local
Ray instance or a cluster.  ``submit(*args)`` runs :func:`runner.execute.execute_cell` there; ``wait`` returns
finished handles, ``result`` the dict that ``execute_cell`` returned."""

from __future__ import annotations

import concurrent.futures as cf
import multiprocessing
import os
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

BENCHMARKS_DIR = Path(__file__).resolve().parent.parent


class ProcessBackend:
    """``concurrent.futures`` process pools, spawned workers (no fork of a process that may hold torch threads).

    Each cell slot is a pool of one worker: a worker that dies (killed, out of memory) breaks only its own pool,
    so only its own cell is lost and a fresh pool takes the slot.  (One shared pool fails every cell in flight
    with ``BrokenProcessPool`` and takes no more.)

    :param workers: parallel cells (at least 1); default: the machine's cores.
    """

    name = "process"

    def __init__(self, workers: Optional[int] = None):
        if workers is not None and workers < 1:
            raise ValueError(f"workers must be at least 1, got {workers}")
        self.capacity = int(workers or os.cpu_count() or 1)
        self._idle: List[cf.ProcessPoolExecutor] = []
        self._busy: Dict[cf.Future, cf.ProcessPoolExecutor] = {}

    def submit(self, *args: Any) -> cf.Future:
        from runner.execute import execute_cell, init_worker

        if self._idle:
            pool = self._idle.pop()
        else:  # the runner's pid: its workers end themselves when it is gone (init_worker)
            pool = cf.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"),
                                          initializer=init_worker, initargs=(os.getpid(),))
        future = pool.submit(execute_cell, *args)
        self._busy[future] = pool
        return future

    def wait(self, handles: Sequence[cf.Future]) -> List[cf.Future]:
        done, _ = cf.wait(handles, return_when=cf.FIRST_COMPLETED)
        return list(done)

    def result(self, handle: cf.Future) -> Any:
        """The cell's outcome; raises when its worker died (``BrokenProcessPool``)."""
        pool = self._busy.pop(handle)
        if isinstance(handle.exception(), BrokenProcessPool):
            pool.shutdown(wait=False)
        else:
            self._idle.append(pool)
        return handle.result()

    def close(self, cancel: bool = False) -> None:
        for pool in [*self._idle, *self._busy.values()]:
            if cancel:
                # stop at once: running cells lose only the work since their last checkpoint
                for process in list((getattr(pool, "_processes", None) or {}).values()):
                    process.terminate()
            pool.shutdown(wait=not cancel, cancel_futures=cancel)
        self._idle, self._busy = [], {}


class RayBackend:
    """Ray tasks with ``num_cpus=1``; ``address`` None starts a local instance, ``"auto"`` joins the running
    cluster (``ray start --head`` / ``ray start --address=...``).  Workers find the runner through
    ``PYTHONPATH`` (this checkout's ``benchmarks/`` folder: every node needs the checkout at the same path).

    :param workers: cells in flight; default: the cluster's CPUs.
    """

    name = "ray"

    def __init__(self, address: Optional[str] = None, workers: Optional[int] = None):
        try:
            import ray
        except ImportError:
            raise SystemExit("--backend ray needs Ray: pip install -e '.[cluster]'") from None
        self._ray = ray
        paths = [str(BENCHMARKS_DIR), *[p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]]
        env_vars = {"PYTHONPATH": os.pathsep.join(paths), "OMP_NUM_THREADS": "1"}
        for name in ("SB3_SLIL_CACHE", "SB3_SLIL_SWEEP_PACKAGE"):  # the driver's cache and pinned version
            if name in os.environ:
                env_vars[name] = os.environ[name]
        if not ray.is_initialized():
            ray.init(address=address, runtime_env={"env_vars": env_vars}, log_to_driver=False,
                     include_dashboard=False, **({"num_cpus": workers} if address is None and workers else {}))
        from runner.execute import execute_cell

        self._remote = ray.remote(num_cpus=1, max_retries=0)(execute_cell)
        self.capacity = int(workers or ray.cluster_resources().get("CPU", 1))

    def submit(self, *args: Any):
        return self._remote.remote(*args)

    def wait(self, handles: Sequence[Any]) -> List[Any]:
        done, _ = self._ray.wait(list(handles), num_returns=1)
        return done

    def result(self, handle) -> Any:
        return self._ray.get(handle)

    def close(self, cancel: bool = False) -> None:
        self._ray.shutdown()


def make_backend(name: str, address: Optional[str], workers: Optional[int]):
    if name == "process":
        if address:
            raise SystemExit("--address is for --backend ray")
        return ProcessBackend(workers)
    if name == "ray":
        return RayBackend(address, workers)
    raise SystemExit(f"unknown backend {name!r}; known: process, ray")


