"""Results files and what experiments draw from their rows: resumable CSV rows, RESULTS.md sections stamped with
command, machine and date, and the table and curve helpers several experiments share (tail means over a curve's
last evaluations, named-variant tables, learning-curve plots)."""

from __future__ import annotations

import csv
import datetime as dt
import io
import json
import os
import re
from pathlib import Path
from typing import Dict, Iterable, List, Optional

from runner.provenance import command_line, machine

RESULTS_DIR = Path(__file__).resolve().parent.parent / "results"
RESULTS_MD = RESULTS_DIR / "RESULTS.md"


def read_rows(path: Path) -> List[Dict[str, str]]:
    if not path.is_file():
        return []
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def append_row(path: Path, row: Dict[str, object]) -> None:
    """Append one finished run (a killed sweep loses no row); a row with new columns widens the file's header."""

    path.parent.mkdir(parents=True, exist_ok=True)
    rows = read_rows(path)
    header = list(rows[0].keys()) if rows else []
    if rows and set(row) <= set(header):
        with open(path, "a", newline="") as handle:
            csv.DictWriter(handle, fieldnames=header).writerow(row)
            handle.flush()
            os.fsync(handle.fileno())
        return
    write_rows(path, [*rows, row])


def write_rows(path: Path, rows: List[Dict[str, object]]) -> None:
    """Write ``rows`` as the whole CSV, atomically; its header is every column in the order rows first name it."""
    from sb3_slil.common.atomic import write_text_atomic

    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(dict.fromkeys(key for row in rows for key in row)))
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(Path(path), buffer.getvalue())


def mean_std(values: Iterable[float], digits: int = 2) -> str:
    """``values``' mean ± std for a table cell; one value alone is written bare (its std over one seed is not
    0, it is not measured); none: "—"."""
    import numpy as np

    values = [float(v) for v in values if not np.isnan(float(v))]
    if not values:
        return "—"
    if len(values) == 1:
        return f"{values[0]:.{digits}f}"
    return f"{np.mean(values):.{digits}f} ± {np.std(values):.{digits}f}"


def write_section(name: str, title: str, body_lines: Iterable[str], path: Path = RESULTS_MD) -> None:
    """Replace (or add) the section ``name`` of RESULTS.md (or of ``path``), stamped with command, machine and
    date."""
    from sb3_slil.common.atomic import write_text_atomic

    start, end = f"<!-- {name}:start -->", f"<!-- {name}:end -->"
    stamp = [
        f"_Made by `{command_line()}` on {dt.date.today().isoformat()} ({machine()})._",
        "",
    ]
    section = "\n".join([start, f"## {title}", "", *stamp, *body_lines, end])
    header = "# Results\n\nEach section says the command that made it.\n"
    path = Path(path)
    text = path.read_text() if path.is_file() else header
    pattern = re.compile(re.escape(start) + ".*?" + re.escape(end), re.S)
    text = pattern.sub(lambda _: section, text) if pattern.search(text) else text.rstrip() + "\n\n" + section
    write_text_atomic(path, text.rstrip() + "\n")


def last_evaluations(curve: List[Dict[str, str]], tail: int, min_gap: int = 0) -> List[Dict[str, str]]:
    """The last ``tail`` rows of one cell's curve by env steps, leaving out a row fewer than ``min_gap`` env
    steps before the next (see :func:`tail_means`)."""
    curve = sorted(curve, key=lambda r: int(r["env_steps"]))
    return [r for r, after in zip(curve, curve[1:] + [None], strict=True)
            if after is None or int(after["env_steps"]) - int(r["env_steps"]) >= min_gap][-tail:]


def variant_groups(rows: List[Dict[str, str]], name_of, variants, tail: int, min_gap: int = 0):
    """The rows of an experiment whose cells are named variants (gail_check, pwil_check), one entry per cell
    and package, in the order of ``variants`` (unknown names last): (variant name, package, the cell's rows by
    env steps, its last ``tail`` evaluations as :func:`last_evaluations` picks them).

    :param name_of: ``name_of(row) -> str``, the variant a row's cell is.
    """
    cells: Dict[tuple, List[Dict[str, str]]] = {}
    for row in rows:
        cells.setdefault((row["cell_id"], row["package"]), []).append(row)
    order = {name: i for i, name in enumerate(variants)}
    named = sorted(((order.get(name_of(group[0]), len(order)), cell_id, name_of(group[0]), package, group)
                    for (cell_id, package), group in cells.items()), key=lambda entry: entry[:2])
    return [(name, package, sorted(group, key=lambda r: int(r["env_steps"])),
             last_evaluations(group, tail, min_gap)) for _, _, name, package, group in named]


def variant_table_rows(rows: List[Dict[str, str]], name_of, variants, tail: int, min_gap: int,
                       extra_columns) -> List[str]:
    """One Markdown table row per cell of a named-variant experiment (pwil_check, gpril_check): variant, package,
    final env steps, mean scaled return of the last ``tail`` evaluations, each evaluation's, mean episode length
    over the tail, then ``extra_columns`` of the cell's final row (2 decimals, "—" where absent)."""
    import numpy as np

    out = []
    for name, package, curve, last in variant_groups(rows, name_of, variants, tail, min_gap):
        final = last[-1]
        extra = " | ".join(f"{float(final[c]):.2f}" if final.get(c) else "—" for c in extra_columns)
        each = " ".join(f"{float(r['scaled_return']):.2f}" for r in curve)
        out.append(f"| {name} | `{package}` | {int(final['env_steps']):,} | "
                   f"{np.mean([float(r['scaled_return']) for r in last]):.2f} | {each} | "
                   f"{np.mean([float(r['mean_length']) for r in last]):.0f} | {extra} |")
    return out


def tail_means(rows: List[Dict[str, str]], tail: int, min_gap: int = 0):
    """Per (task, demos, method, package): one entry per seed, each the mean over its last ``tail``
    evaluations (a cell's curve is compared over its end, not its single last point).

    :param min_gap: an evaluation fewer env steps than this before the next one is left out (the later one
        stands for both): GAIL cells from before its learn reached the asked steps have a near-duplicate last
        pair (499,712 and 500,224) that would otherwise count twice.
    """
    import numpy as np

    curves: Dict[tuple, List[Dict[str, str]]] = {}
    for row in rows:
        key = (row["task"], row["n_demonstrations"], row["method"], row["package"], row["seed"])
        curves.setdefault(key, []).append(row)
    groups: Dict[tuple, List[Dict[str, float]]] = {}
    for (task, n_demos, method, package, seed), curve in curves.items():
        curve = last_evaluations(curve, tail, min_gap)
        summary = {"seed": int(seed), "env_steps": int(curve[-1]["env_steps"])}
        for column in ("scaled_return", "mean_return", "mean_length", "final_distance", "near_target"):
            values = [float(r[column]) for r in curve if r.get(column) not in (None, "")]
            if values:
                summary[column] = float(np.mean(values))
        if curve[-1].get("mode_frequencies"):
            summary["mode_frequencies"] = json.loads(curve[-1]["mode_frequencies"])
        groups.setdefault((task, n_demos, method, package), []).append(summary)
    return groups


def package_groups(groups, newest: Dict[tuple, str], order=()):
    """:func:`tail_means`' groups in table order — by task, number of demonstrations, the method's place in
    ``order`` (others last), then each method's newest package first — as (task, n_demonstrations, method,
    package, group, seeds as text, " (older code)" or "" for the newest package)."""
    rank = {name: i for i, name in enumerate(order)}

    def place(item):
        task, n_demos, method, package = item[0]
        return (task, int(n_demos or 0), rank.get(method, len(rank)), package != newest[(task, n_demos, method)],
                package)

    for (task, n_demos, method, package), group in sorted(groups.items(), key=place):
        seeds = ", ".join(str(g["seed"]) for g in sorted(group, key=lambda g: g["seed"]))
        older = "" if package == newest[(task, n_demos, method)] else " (older code)"
        yield task, n_demos, method, package, group, seeds, older


def paired_gaps(groups, method: str, control: str) -> List[str]:
    """Markdown bullets of ``method`` − ``control`` in scaled return, seed by seed, per (task, demonstrations) of
    :func:`tail_means`' ``groups`` where both ran the same seeds under the same package (a learner against itself
    with one part removed: the difference is that part's share, and pairing by seed removes the seeds' spread)."""
    import numpy as np

    lines = []
    for (task, n_demos, name, package), group in sorted(groups.items()):
        if name != method:
            continue
        other = {g["seed"]: g["scaled_return"] for g in groups.get((task, n_demos, control, package), [])}
        paired = [g for g in sorted(group, key=lambda g: g["seed"]) if g["seed"] in other]
        gaps = [g["scaled_return"] - other[g["seed"]] for g in paired]
        if gaps:
            lines.append(f"- {task}, {n_demos} demonstrations: {np.mean(gaps):+.2f} (seeds "
                         f"{', '.join(str(g['seed']) for g in paired)}: {', '.join(f'{x:+.2f}' for x in gaps)})")
    return lines


def newest_packages(rows: List[Dict[str, str]]) -> Dict[tuple, str]:
    """(task, n_demonstrations, method) -> the package version of its most recent row.  A method whose code
    changed keeps its older cells in the CSV (and the tables, marked); a curve is drawn for its current code only,
    since seeds of different code at the same env steps must not be averaged, or overwrite one another."""
    newest: Dict[tuple, tuple] = {}
    for row in rows:
        key = (row["task"], row["n_demonstrations"], row["method"])
        if key not in newest or row["date"] > newest[key][0]:
            newest[key] = (row["date"], row["package"])
    return {key: package for key, (_, package) in newest.items()}


def seed_curves(rows: List[Dict[str, str]], task: str, n_demonstrations: str, method: str,
                package: str) -> Dict[str, Dict]:
    """seed -> {env steps: scaled return} of one method's cells of one package version."""
    curves: Dict[str, Dict[int, float]] = {}
    for r in rows:
        if (r["task"], r["n_demonstrations"], r["method"], r["package"]) == (task, n_demonstrations, method,
                                                                           package):
            curves.setdefault(r["seed"], {})[int(r["env_steps"])] = float(r["scaled_return"])
    return curves


#: line styles of a curve's controls in :func:`plot_curves` (dashed, dotted, dash-dotted), in that order
CONTROL_STYLES = ("--", ":", "-.")


def plot_curves(rows: List[Dict[str, str]], path: Path, tasks, methods, levels=None, panel_title=None,
                dashed: Optional[Dict[str, str]] = None) -> None:
    """Learning curves (scaled return, mean over seeds with their min-max band), one panel per task and number
    of demonstrations, each method at its newest package version; a method evaluated once (BC: no env steps) is
    a dashed level; expert 1, random 0.

    :param levels: ``{task: [(label, scaled return), ...]}``, black horizontal lines drawn in every panel of
        that task (the comparison's learner ceilings); a task without an entry gets none.
    :param panel_title: ``panel_title(task, n_demonstrations) -> str``; default "TASK, N demonstrations".
    :param dashed: ``{method: partner}``: more methods, drawn after ``methods`` as dashed curves in the colour of
        their partner in ``methods`` (a control beside the cell it controls); a partner's second control is
        dotted, its third dash-dotted.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tasks = [t for t in tasks if any(r["task"] == t for r in rows)]
    demos = sorted({r["n_demonstrations"] for r in rows}, key=lambda n: int(n or 0))
    newest = newest_packages(rows)
    if not tasks:
        return
    # each panel's legend sits to its right, where it cannot hide a curve (inside, it covered the low ones); a
    # panel is widened by its longest label (about 0.08 inch a character at fontsize 7), so that a long
    # ceiling label does not squeeze the curves into a strip
    longest = max([len(f"{m} (3 seeds)") for m in [*methods, *(dashed or {})]]
                  + [len(label) for task in tasks for label, _ in (levels or {}).get(task, [])])
    width = 6.2 + max(0, longest - 25) * 0.08
    # constrained layout keeps each legend outside its panel beside it (tight_layout let a legend run into the
    # next panel)
    fig, axes = plt.subplots(len(demos), len(tasks), figsize=(width * len(tasks), 3.4 * len(demos)), squeeze=False,
                             layout="constrained")
    for i, n_demos in enumerate(demos):
        for j, task in enumerate(tasks):
            ax = axes[i][j]
            drawn = 0
            for position, method in enumerate([*methods, *(dashed or {})]):
                partner = (dashed or {}).get(method)
                color = list(methods).index(partner) if partner in methods else position
                # a partner's n-th control: the n-th style, so two controls of one cell are told apart
                nth = [m for m in (dashed or {}) if dashed[m] == partner].index(method) if partner else None
                style = "-" if nth is None else CONTROL_STYLES[nth % len(CONTROL_STYLES)]
                curves = seed_curves(rows, task, n_demos, method, newest.get((task, n_demos, method)))
                if not curves:
                    continue
                steps = sorted(set.intersection(*(set(c) for c in curves.values())))
                if not steps:
                    continue
                values = np.array([[c[s] for s in steps] for c in curves.values()])
                label = f"{method} ({len(curves)} seed{'s' if len(curves) > 1 else ''})"
                if steps == [0]:
                    ax.axhline(values.mean(), color=f"C{color}", ls="--", label=label)
                    ax.axhspan(values.min(), values.max(), color=f"C{color}", alpha=0.1)
                else:
                    ax.plot(steps, values.mean(0), color=f"C{color}", ls=style, label=label)
                    ax.fill_between(steps, values.min(0), values.max(0), color=f"C{color}", alpha=0.15)
                drawn += 1
            # black, in styles no method curve or reference line uses, so a ceiling never reads as a method
            for style, (label, value) in zip(("-.", (0, (1, 1)), (0, (5, 1, 1, 1, 1, 1))),
                                             (levels or {}).get(task, []), strict=False):
                ax.axhline(value, color="black", lw=1.1, ls=style, label=label)
                drawn += 1
            ax.axhline(1.0, color="gray", lw=0.8, ls="--")
            ax.axhline(0.0, color="gray", lw=0.8, ls=":")
            ax.set_title(panel_title(task, n_demos) if panel_title else f"{task}, {n_demos} demonstrations",
                         fontsize=9)
            ax.set_xlabel("env steps")
            ax.set_ylabel("scaled return (expert 1, random 0)")
            if drawn:
                ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
            else:
                ax.text(0.5, 0.5, "no finished cells yet", ha="center", va="center", transform=ax.transAxes)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def demonstration_modes(task: str, n_demonstrations: int):
    """Mode frequencies of the first N bundled demonstrations (the env's ``info["mode"]`` at their last step, as
    a learner's episodes are counted): what a learner that clones N of them can at best reproduce."""
    from sb3_slil.experts import load_demonstrations
    from sb3_slil.metrics import mode_frequencies
    from sb3_slil.tasks import get_task

    trajectories = load_demonstrations(task)[:n_demonstrations]
    return mode_frequencies([int(t.infos[-1]["mode"]) for t in trajectories], len(get_task(task).modes))


def cost_lines(rows: List[Dict[str, str]], experiment) -> List[str]:
    """A table of what an experiment's finished cells cost against what ``--dry-run`` estimated for them before
    any had finished (``experiment.work(cell) × seconds_per_step``; once cells finish, ``--dry-run`` uses their
    measured rates instead), per task: the CPU seconds of each cell (:func:`runner.dispatch.cell_seconds`: its
    worker's wall time, one core a worker, or its training time over every attempt where a resumed cell's last
    attempt was shorter)."""
    from runner.dispatch import cell_seconds, row_cell

    per_task: Dict[str, List[float]] = {}
    for row, seconds in cell_seconds(rows).values():
        totals = per_task.setdefault(row["task"], [0, 0.0, 0.0])
        totals[0] += 1
        totals[1] += experiment.work(row_cell(row)) * experiment.seconds_per_step
        totals[2] += seconds
    lines = ["| task | cells finished | estimated (CPU-hours) | took (CPU-hours) | took / estimated |",
             "|---|---:|---:|---:|---:|"]
    for task, (count, estimate, took) in sorted(per_task.items()):
        ratio = f"{took / estimate:.2f}" if estimate > 0 else "—"
        lines.append(f"| {task} | {count} | {estimate / 3600:.2f} | {took / 3600:.2f} | {ratio} |")
    return lines if per_task else lines + ["| — | 0 | | | |"]
