"""The registry of experiments: every module of this package that defines ``EXPERIMENTS`` (a list of
:class:`Experiment`) is found by name, so adding an experiment is adding a module.

Modules here must import cheaply (no torch at import time): the CLI imports all of them to list the names.
"""

from __future__ import annotations

import importlib
import pkgutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional

from runner.cells import Cell


class UnknownExperimentError(KeyError):
    """An experiment name that no module registers (its message is one line that lists the known ones)."""

    def __str__(self) -> str:
        return str(self.args[0])


@dataclass(frozen=True)
class Experiment:
    """A named grid of cells, the function that runs one cell, and the report drawn from all rows.

    :param name: the CLI name (``python benchmarks/sweep.py NAME``) and the results file stem.
    :param grid: ``grid() -> list[Cell]``, in a fixed order (shards are taken round-robin over it).
    :param run: ``run(cell, workdir) -> list[dict]``: the cell's result rows (at least one), run in a worker
        process; ``workdir`` is the cell's own folder (log, checkpoints, TensorBoard) and survives a kill, so a
        resumable ``run`` picks up there.  It must be a module-level function (pickled by name).
    :param report: ``report(rows, results_dir)``: tables into ``results_dir/RESULTS.md`` (``write_section``) and
        plots into ``results_dir``; ``rows`` are the CSV's rows (strings), every package version included.
    :param check_override: ``check_override(key, value)`` raises ``ValueError`` on an override ``--set`` must
        refuse (an unknown learner argument); None accepts all.
    :param seconds_per_step: CPU seconds per unit of a cell's work (see ``budget``) for ``--dry-run``'s estimate
        before any cell of the experiment has finished (later, finished cells' measured times are used).
    :param description: one line for the list of experiments.
    :param budget: ``budget(cell) -> float``, a cell's work in the unit ``seconds_per_step`` is counted in, for
        an experiment whose cells take no env steps (a flow's training iterations); None: ``cell.timesteps``.
    :param variant: ``variant(cell) -> str``, the name the report gives a cell (a method with overrides, e.g.
        ``slil_mixture``), which ``--only variant=NAME`` selects by; None: the cell's method.
    """

    name: str
    grid: Callable[[], List[Cell]]
    run: Callable[[Cell, Path], List[Dict[str, Any]]]
    report: Optional[Callable[[List[Dict[str, str]], Path], None]] = None
    check_override: Optional[Callable[[str, Any], None]] = None
    seconds_per_step: float = 1e-3
    description: str = ""
    budget: Optional[Callable[[Cell], float]] = None
    variant: Optional[Callable[[Cell], str]] = None

    def variant_name(self, cell: Cell) -> str:
        return self.variant(cell) if self.variant is not None else cell.method

    def work(self, cell: Cell) -> float:
        """``budget(cell)``, or the cell's env steps."""
        return float(self.budget(cell) if self.budget is not None else cell.timesteps)


_REGISTRY: Dict[str, Experiment] = {}


def register(experiment: Experiment) -> Experiment:
    """Add an experiment defined outside this package (tests, notebooks); returns it."""
    _REGISTRY[experiment.name] = experiment
    return experiment


def _discover() -> None:
    for module in pkgutil.iter_modules([str(Path(__file__).resolve().parent)]):
        for experiment in getattr(importlib.import_module(f"{__name__}.{module.name}"), "EXPERIMENTS", []):
            _REGISTRY.setdefault(experiment.name, experiment)


def known() -> List[str]:
    _discover()
    return sorted(_REGISTRY)


def get(name: str) -> Experiment:
    """The experiment called ``name``, or :class:`UnknownExperimentError` naming the known ones."""
    names = known()
    if name not in _REGISTRY:
        raise UnknownExperimentError(f"unknown experiment {name!r}; known experiments: {', '.join(names)}")
    return _REGISTRY[name]
