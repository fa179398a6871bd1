"""A cell's TensorBoard log read back, for the scripts that report what happened inside training.

Every cell writes its learner's log to ``<its cache folder>/tb``; a cell resumed after each chunk writes one event
file a chunk, so a log is every event file under that folder.  The logs stay in the machine's cache, so a script
that reports from them keeps, in its CSV, the rows earlier machines read (:func:`merge_rows`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Dict, Iterable, List, Sequence


def read_scalars(tb_dir: Path, tags: Iterable[str]) -> Dict[str, Dict[int, float]]:
    """tag -> {step: value} for each of ``tags`` over every event file under ``tb_dir`` (a tag never logged maps
    to an empty dict)."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    series: Dict[str, Dict[int, float]] = {tag: {} for tag in tags}
    for path in sorted(Path(tb_dir).rglob("events.out.tfevents.*")):
        events = EventAccumulator(str(path), size_guidance={"scalars": 0})
        events.Reload()
        for tag in set(events.Tags()["scalars"]) & set(series):
            series[tag].update({event.step: event.value for event in events.Scalars(tag)})
    return series


def merge_rows(kept: List[Dict], found: List[Dict], columns: Sequence[str], key: Callable[[Dict], tuple]) \
        -> List[Dict]:
    """The CSV's earlier rows (``kept``) with this machine's ``found`` ones over them, sorted by ``key``: a row
    of an earlier machine stays, one with the same key read here replaces it.  Each row is cut to ``columns``."""
    by_key = {key(row): {c: row.get(c, "") for c in columns} for row in [*kept, *found]}
    return [by_key[k] for k in sorted(by_key)]


#: column -> SB3's TensorBoard tag of PPO's update statistics (one value a ``train()`` call)
PPO_TAGS = {"clip_fraction": "train/clip_fraction", "approx_kl": "train/approx_kl", "std": "train/std",
            "explained_variance": "train/explained_variance", "clip_range": "train/clip_range"}
#: where a learner logs them: SB3's own logger, and imitation's for GAIL's generator
PPO_PREFIXES = ("", "raw/gen/")


def ppo_update_series(tb_dir: Path) -> Dict[str, Dict[int, float]]:
    """column of :data:`PPO_TAGS` -> {step: value}, from the first of :data:`PPO_PREFIXES` under which
    ``tb_dir``'s log has any of them; empty dicts when it has none (a learner without a PPO update).  SB3 dumps
    a ``train()`` call's statistics with the next rollout's, so each is logged one rollout late, and the last
    update of each ``learn()`` call (a cell's chunk) is not logged."""
    series = read_scalars(tb_dir, [prefix + tag for prefix in PPO_PREFIXES for tag in PPO_TAGS.values()])
    for prefix in PPO_PREFIXES:
        found = {column: series[prefix + tag] for column, tag in PPO_TAGS.items()}
        if any(found.values()):
            return found
    return {column: {} for column in PPO_TAGS}


def window_means(series: Dict[str, Dict[int, float]], ends: Iterable[int]) -> List[Dict[str, float]]:
    """One row per window ``(previous end, end]`` of the increasing ``ends`` (the first from step 0): each
    column's mean over the values logged in it ("" where none), ``updates`` the number of updates in it
    (``clip_fraction``'s entries, one a ``train()`` call) and ``env_steps`` its last logged update's step, or
    ``end`` where it has none."""
    import numpy as np

    rows, start = [], -1
    for end in ends:
        inside = {column: [v for s, v in values.items() if start < s <= end] for column, values in series.items()}
        steps = [s for s in series.get("clip_fraction", {}) if start < s <= end]
        row: Dict[str, float] = {"env_steps": max(steps, default=end), "updates": len(steps)}
        row.update({column: round(float(np.mean(v)), 5) if v else "" for column, v in inside.items()})
        rows.append(row)
        start = end
    return rows


def every_ends(series: Dict[str, Dict[int, float]], every: int) -> List[int]:
    """Window ends every ``every`` steps, the last one the last logged step, so the last window holds between a
    half and one and a half ``every`` (a cell's last update, a few steps past its budget, closes the window
    before it rather than opening one of its own)."""
    last = max((step for values in series.values() for step in values), default=0)
    return [*range(every, last - every // 2, every), last] if last > 0 else []


def reader_arguments(prog: str, description: str, default_experiments: Sequence[str], every: int,
                     every_help: str, argv=None):
    """The command line of a script that reads cells' logs (``--experiment`` repeated, ``--every`` env steps):
    (the experiment names, default ``default_experiments``; ``every``), each refused in one line when bad."""
    import argparse

    from runner import experiments

    parser = argparse.ArgumentParser(prog=prog, description=description,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--experiment", action="append", help=f"default: {', '.join(default_experiments)}")
    parser.add_argument("--every", type=int, default=every, help=every_help)
    args = parser.parse_args(argv)
    if args.every < 1:
        parser.error(f"--every {args.every}: need at least 1")
    unknown = [name for name in args.experiment or () if name not in experiments.known()]
    if unknown:
        parser.error(f"--experiment {unknown[0]}: no such experiment; known: {', '.join(experiments.known())}")
    return list(args.experiment or default_experiments), args.every
