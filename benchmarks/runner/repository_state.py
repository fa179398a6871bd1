"""A long cell's resume state kept in the repository, for cells that outlive a session's machine.

Every trained cell checkpoints into its cache folder (``$SB3_SLIL_CACHE/sweeps/<experiment>/<cell id>-<package>``)
and resumes there, but that folder is lost with the machine.  A cell too long for one session therefore also
copies its latest checkpoint (learner zip, VecNormalize statistics, curve) into a folder of the repository after
every evaluation (:func:`train_keeping_state`), and a rerun on a fresh machine starts from there when its cache
holds nothing further along.  The state folder is named like the cell folder, so it is keyed by the package
version too: after a change to ``sb3_slil/`` the cell starts afresh, as every runner cell does.  The folder has
to be committed before a session ends.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any, Dict, List, Optional

from runner.cells import Cell


def _curve_steps(checkpoint: Optional[Path]) -> int:
    """Env steps of a checkpoint's last evaluation (-1 for none)."""
    from runner.train import CURVE

    if checkpoint is None or not (checkpoint / CURVE).is_file() or not (checkpoint / "model.zip").is_file():
        return -1
    curve = json.loads((checkpoint / CURVE).read_text())
    return int(curve[-1]["env_steps"]) if curve else -1


def _copy_checkpoint(source: Path, run_dir: Path) -> None:
    """Copy checkpoint folder ``source`` into the ModeRun folder ``run_dir`` as its latest: to a temporary name
    (ignored by git), renamed into place, then the ``latest`` pointer replaced and the older ones removed, as
    ``ModeRun.save_checkpoint`` switches its own, so a kill leaves the previous state whole."""
    import shutil

    from sb3_slil.common.atomic import write_text_atomic

    run_dir.mkdir(parents=True, exist_ok=True)
    target = run_dir / source.name
    staging = run_dir / f"{source.name}.tmp-copy"
    shutil.rmtree(staging, ignore_errors=True)
    shutil.copytree(source, staging)
    if target.exists():
        shutil.rmtree(target)
    staging.rename(target)
    write_text_atomic(run_dir / "latest", target.name)
    for stale in run_dir.glob("ckpt-*"):
        if stale != target and stale.is_dir():
            shutil.rmtree(stale, ignore_errors=True)


def _latest(state: Path) -> Optional[Path]:
    from sb3_slil.experts.training import ModeRun

    return ModeRun(state).latest


def restore_state(workdir: Path, state: Path) -> bool:
    """Start the cell folder from the repository's state when that is further along than the folder's own last
    checkpoint (a fresh machine has none); True when it did."""
    from runner.train import checkpoints

    saved = _latest(state)
    if _curve_steps(saved) <= _curve_steps(checkpoints(workdir).latest):
        return False
    _copy_checkpoint(saved, checkpoints(workdir).directory)
    return True


def save_state(workdir: Path, state: Path) -> None:
    """Copy the cell folder's latest checkpoint into the repository's state folder."""
    from runner.train import checkpoints

    latest = checkpoints(workdir).latest
    if latest is not None and _curve_steps(latest) > _curve_steps(_latest(state)):
        _copy_checkpoint(latest, state)


def train_keeping_state(cell: Cell, workdir: Path, eval_every: int, n_eval: int,
                        state_root: Path) -> List[Dict[str, Any]]:
    """:func:`runner.train.train_learner_cell`, one evaluation a call, each followed by a copy of the checkpoint
    into ``state_root/<cell folder name>``; first restored from there when the cache is behind it.  The same
    rows as one uninterrupted ``train_learner_cell`` (its chunks reseed from the cell seed and chunk index)."""
    from runner.train import train_learner_cell

    workdir = Path(workdir)
    state = Path(state_root) / workdir.name
    restore_state(workdir, state)
    target, rows = 0, []
    while target < cell.timesteps:
        target = min(cell.timesteps, target + eval_every)
        rows = train_learner_cell(dataclasses.replace(cell, timesteps=target), workdir, eval_every, n_eval)
        save_state(workdir, state)
    return rows


def progress_lines(state_root: Path) -> List[str]:
    """One Markdown line per cell with state under ``state_root``: its folder (cell id and package), the env
    steps its latest checkpoint reached and that evaluation's scaled return.  A long cell's rows reach the CSV
    only when it finishes, so this is what a report can say of it before then."""
    from runner.train import CURVE

    lines = []
    for state in sorted(p for p in Path(state_root).glob("*") if p.is_dir()):
        latest = _latest(state)
        if _curve_steps(latest) < 0:
            continue
        last = json.loads((latest / CURVE).read_text())[-1]
        lines.append(f"- `{state.name}`: {int(last['env_steps']):,} env steps so far, scaled return "
                     f"{float(last['scaled_return']):.2f} at the latest evaluation")
    return lines
