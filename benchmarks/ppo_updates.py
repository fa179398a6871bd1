"""How PPO's update behaves inside each cell, read from the cells' TensorBoard logs (issue 30).

The tuned comparison's methods share PPO but not what happens in its update: SLIL, KDE-SLIL and DRIL add a BC
term that moves the policy inside PPO's epochs (SLIL's in each minibatch's loss, DRIL's as a step after each PPO
step), and that term drives the policy's standard deviation down.  PPO's clipped objective compares each
minibatch's action probabilities with those of the policy that collected the rollout; with a narrow policy a
small move of its mean changes them a lot, so most samples can fall outside the clip range, where the clipped
term carries no gradient.  Whether that happens shows in SB3's own update statistics, logged once a ``train()``
call: ``train/clip_fraction`` (the share of samples with ``|ratio - 1| > clip_range``), ``train/approx_kl``
(last epoch), ``train/std`` (the policy's state-independent standard deviation) and
``train/explained_variance`` (the critic's fit to the returns).  GAIL logs its generator's under ``raw/gen/``.

Per PPO-based cell of the named experiments that has run on this machine and package version, the mean of each
statistic over the updates logged in each window of ``--every`` env steps.  Writes
``benchmarks/results/ppo_updates.csv``, ``ppo_updates.png`` and the RESULTS.md section ``ppo_updates``.  A cell
whose log has none of these tags (BC, ``bc_only``: no PPO update) is skipped.  The logs stay in the machine's
cache, so the CSV keeps the rows earlier machines read.

    python benchmarks/ppo_updates.py [--experiment tuned_comparison] [--every 50000]
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional

from runner.tb_logs import PPO_TAGS, every_ends, ppo_update_series, window_means

KEY_COLUMNS = ("experiment", "task", "method", "n_demonstrations", "seed", "package")
COLUMNS = (*KEY_COLUMNS[:-1], "env_steps", "updates", *PPO_TAGS, "package")
EXPERIMENTS = ("tuned_comparison",)


def rows(experiment_names, every: int, package: str, workroot: Path) -> List[Dict]:
    from runner import experiments
    from runner.dispatch import cell_workdir

    out = []
    for name in experiment_names:
        for cell in experiments.get(name).grid():
            tb_dir = cell_workdir(workroot, cell, package) / "tb"
            if not tb_dir.is_dir():
                continue
            series = ppo_update_series(tb_dir)
            found = [w for w in window_means(series, every_ends(series, every)) if w["updates"]]
            if not found:
                print(f"ppo_updates.py: {name}/{cell.id}: no PPO update in its log; skipped")
                continue
            described = {"experiment": name, "task": cell.task, "method": cell.method,
                         "n_demonstrations": cell.n_demonstrations, "seed": cell.seed, "package": package}
            out += [{**described, **row} for row in found]
            print(f"ppo_updates.py: {name}/{cell.task} {cell.method} n{cell.n_demonstrations} seed {cell.seed}: "
                  f"{len(found)} windows", flush=True)
    return out


def merge(kept: List[Dict], found: List[Dict]) -> List[Dict]:
    from runner.tb_logs import merge_rows

    return merge_rows(kept, found, COLUMNS, lambda row: (
        row["experiment"], row["task"], row["method"], int(row["n_demonstrations"]), int(row["seed"]),
        row["package"], int(row["env_steps"])))


def cell_means(table: List[Dict]) -> Dict[tuple, Dict[str, float]]:
    """(experiment, task, n_demonstrations, method, seed, package) -> each column's mean over the cell's
    updates (windows weighted by their updates), ``std`` the last window's, and ``env_steps`` the last."""
    import numpy as np

    cells: Dict[tuple, List[Dict]] = {}
    for row in table:
        key = (row["experiment"], row["task"], int(row["n_demonstrations"]), row["method"], int(row["seed"]),
               row["package"])
        cells.setdefault(key, []).append(row)
    out = {}
    for key, cell_rows in cells.items():
        cell_rows = sorted(cell_rows, key=lambda r: int(r["env_steps"]))
        summary = {"env_steps": int(cell_rows[-1]["env_steps"])}
        for column in ("clip_fraction", "approx_kl", "explained_variance", "clip_range"):
            pairs = [(float(r[column]), int(r["updates"])) for r in cell_rows if r.get(column, "") != ""]
            summary[column] = (float(np.average([v for v, _ in pairs], weights=[w for _, w in pairs]))
                               if pairs else float("nan"))
        stds = [float(r["std"]) for r in cell_rows if r.get("std", "") != ""]
        summary["std"] = stds[-1] if stds else float("nan")
        out[key] = summary
    return out


def summary_lines(table: List[Dict]) -> List[str]:
    from runner.reporting import mean_std

    groups: Dict[tuple, List[tuple]] = {}
    for (experiment, task, n_demos, method, seed, package), summary in sorted(cell_means(table).items()):
        groups.setdefault((experiment, task, n_demos, method), []).append((seed, package, summary))
    lines = ["| experiment | task | demonstrations | method | seeds | env steps (min) | clip range | "
             "clip fraction | approx. KL (last epoch) | policy std (last) | explained variance |",
             "|---|---|---:|---|---|---:|---:|---:|---:|---:|---:|"]
    for (experiment, task, n_demos, method), cells in groups.items():
        values = {c: [s[c] for _, _, s in cells] for c in ("clip_fraction", "approx_kl", "std",
                                                           "explained_variance", "clip_range")}
        seeds = ", ".join(str(seed) for seed, _, _ in cells)
        lines.append(f"| {experiment} | {task} | {n_demos} | {method} | {seeds} | "
                     f"{min(s['env_steps'] for _, _, s in cells):,} | {mean_std(values['clip_range'], 2)} | "
                     f"{mean_std(values['clip_fraction'], 2)} | {mean_std(values['approx_kl'], 3)} | "
                     f"{mean_std(values['std'], 3)} | {mean_std(values['explained_variance'], 2)} |")
    return lines


def plot(table: List[Dict], path: Path) -> None:
    """Clip fraction and policy std against env steps, a panel per task, a line per method and demonstration
    count (mean over the seeds read)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    tasks = sorted({r["task"] for r in table})
    methods = sorted({r["method"] for r in table})
    n_values = sorted({int(r["n_demonstrations"]) for r in table})
    fig, axes = plt.subplots(2, len(tasks), figsize=(6.5 * len(tasks), 7), squeeze=False)
    for col, task in enumerate(tasks):
        for row_index, (column, label) in enumerate((("clip_fraction", "clip fraction"),
                                                     ("std", "policy std (log scale)"))):
            ax = axes[row_index][col]
            for m, method in enumerate(methods):
                for style, n_demos in zip(("-", "--", ":"), n_values, strict=False):
                    by_step: Dict[int, List[float]] = {}
                    for r in table:
                        if (r["task"], r["method"], int(r["n_demonstrations"])) == (task, method, n_demos) \
                                and r.get(column, "") != "":
                            by_step.setdefault(int(r["env_steps"]), []).append(float(r[column]))
                    if by_step:
                        steps = sorted(by_step)
                        ax.plot(steps, [np.mean(by_step[s]) for s in steps], color=f"C{m}", ls=style,
                                label=f"{method}, {n_demos} demos")
            if column == "std":
                ax.set_yscale("log")
            ax.set_title(f"{task}: {label}", fontsize=9)
            ax.set_xlabel("env steps")
            ax.set_ylabel(label)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: Optional[List[str]] = None) -> int:
    from runner.dispatch import default_workroot
    from runner.provenance import code_version
    from runner.reporting import RESULTS_DIR, read_rows, write_rows, write_section
    from runner.tb_logs import reader_arguments

    names, every = reader_arguments("ppo_updates.py", __doc__, EXPERIMENTS, 50_000, "env steps a window", argv)
    package = code_version()["package"]
    found = rows(names, every, package, default_workroot())
    if not found:
        print("ppo_updates.py: no PPO-based cell of these experiments has run here on this package version")
        return 1
    table = merge(read_rows(RESULTS_DIR / "ppo_updates.csv"), found)
    write_rows(RESULTS_DIR / "ppo_updates.csv", table)
    plot(table, RESULTS_DIR / "ppo_updates.png")
    packages = ", ".join(f"`{p}`" for p in sorted({r["package"] for r in table}))
    lines = ["![PPO's update statistics](ppo_updates.png)", "", *summary_lines(table), "",
             f"Package {packages}. Per cell, from its TensorBoard log (SB3's PPO statistics, one value a "
             "`train()` call; GAIL's generator's under `raw/gen/`): the clip fraction (the share of minibatch "
             "samples whose probability ratio to the rollout's policy is outside `1 ± clip range`, over all "
             "epochs) and the critic's explained variance, each the mean over the cell's updates; the "
             "approximate KL of the last epoch, likewise; the policy's standard deviation at the last update. "
             "Mean ± std over the seeds read; a cell still running shows its updates so far. Only cells that ran "
             "on a machine this script read them on are here. Raw rows (means over each window of "
             f"{every:,} env steps): `benchmarks/results/ppo_updates.csv`."]
    write_section("ppo_updates", "PPO's update inside each cell: clip fraction and policy std (issue 30)", lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
