"""A cell: one run of an experiment, fully described by a small frozen record with a stable, readable id."""

from __future__ import annotations

import hashlib
import json
import re
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Optional, Tuple


def _canonical(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


@dataclass(frozen=True)
class Cell:
    """One run: ``experiment`` × ``task`` × ``method`` × ``n_demonstrations`` × ``seed``, ``timesteps`` env steps,
    and ``overrides`` (extra keyword arguments for the learner, as a sorted tuple of ``(key, value)``; values are
    JSON data).  Build one with :meth:`make`, which sorts and checks the overrides."""

    experiment: str
    task: str
    method: str
    n_demonstrations: Optional[int]
    seed: int
    timesteps: int
    overrides: Tuple[Tuple[str, Any], ...] = ()

    @classmethod
    def make(cls, experiment: str, task: str, method: str, n_demonstrations: Optional[int], seed: int,
             timesteps: int, overrides: Optional[Mapping[str, Any]] = None) -> "Cell":
        """:param overrides: learner kwargs (JSON data: numbers, strings, lists, dicts)."""
        items = tuple(sorted((str(k), v) for k, v in (overrides or {}).items()))
        for key, value in items:
            try:
                _canonical(value)
            except TypeError:
                raise ValueError(f"override {key}={value!r} is not JSON data") from None
        return cls(experiment, task, method, None if n_demonstrations is None else int(n_demonstrations),
                   int(seed), int(timesteps), items)

    def __hash__(self) -> int:  # override values may be lists or dicts; the canonical text is hashable
        return hash(self.key())

    def key(self) -> str:
        """Canonical JSON of every field: equal cells, equal keys."""
        return _canonical({"experiment": self.experiment, "task": self.task, "method": self.method,
                           "n_demonstrations": self.n_demonstrations, "seed": self.seed,
                           "timesteps": self.timesteps, "overrides": [list(kv) for kv in self.overrides]})

    @property
    def kwargs(self) -> Dict[str, Any]:
        """The overrides as a dict (fresh copies, safe to mutate)."""
        return json.loads(_canonical(dict(self.overrides)))

    @property
    def id(self) -> str:
        """``<task>_<method>_n<demos>_s<seed>_t<steps>[_<key>-<value>...]_<hash>``: readable in a file listing,
        and unique, since the 8-hex-digit hash covers every field, the experiment's name included."""
        demos = "all" if self.n_demonstrations is None else self.n_demonstrations
        parts = [self.task.replace("/", "-"), self.method, f"n{demos}", f"s{self.seed}", f"t{self.timesteps}"]
        parts += [f"{key}={_canonical(value)}" for key, value in self.overrides]
        # file-name safe: letters, digits and . = + - only ("_" separates the parts)
        readable = "_".join(re.sub(r"[^A-Za-z0-9.=+-]+", "", p.replace("_", "-")) for p in parts)
        digest = hashlib.sha1(self.key().encode()).hexdigest()[:8]
        return f"{readable[:100]}_{digest}"

    def columns(self) -> Dict[str, Any]:
        """The cell's fields as result-row columns (overrides as canonical JSON)."""
        return {"experiment": self.experiment, "cell_id": self.id, "task": self.task, "method": self.method,
                "n_demonstrations": "" if self.n_demonstrations is None else self.n_demonstrations,
                "seed": self.seed, "timesteps": self.timesteps, "overrides": _canonical(dict(self.overrides))}
