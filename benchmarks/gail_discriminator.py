"""What GAIL's discriminator does during training, read from the GAIL cells' TensorBoard logs (issue 30).

GAIL stays low in every cell of the study (the comparison, Fig. 13, ``gail_goal``).  A GAIL reward can fail the
generator in two opposite ways: a discriminator that tells every generator state from the expert's gives
``-log(1 - D)`` near 0 everywhere (nothing to climb), and one that calls everything expert gives the same positive
reward to every step, a survival bonus that rewards standing, not walking.  Which one a cell is in shows in
``imitation``'s own logs, which every GAIL cell writes to ``<its cache folder>/tb``: the discriminator's accuracy
on the expert's and the generator's transitions (``mean/disc/disc_acc_expert``, ``disc_acc_gen``, each the mean
over a round's updates) and the GAIL reward and the true return of the generator's training episodes
(``mean/gen/rollout/ep_rew_wrapped_mean``, ``ep_rew_mean``; training episodes, the env as the cell trains on it).

Per GAIL cell of the named experiments that has run on this machine and package version, the logged values
nearest each multiple of ``--every`` env steps.  Writes ``benchmarks/results/gail_discriminator.csv`` and the
RESULTS.md section ``gail_discriminator``.  The logs stay in the machine's cache, so the CSV keeps the rows that
earlier machines read (:func:`merge`); a cell resumed here from repository state has only its later steps here.

    python benchmarks/gail_discriminator.py [--experiment gail_goal --experiment stability_budget] [--every 200000]
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List

#: column -> imitation's TensorBoard tag
TAGS = {"disc_acc_expert": "mean/disc/disc_acc_expert", "disc_acc_gen": "mean/disc/disc_acc_gen",
        "gail_return": "mean/gen/rollout/ep_rew_wrapped_mean", "true_return": "mean/gen/rollout/ep_rew_mean",
        "episode_length": "mean/gen/rollout/ep_len_mean"}
COLUMNS = ("experiment", "variant", "seed", "env_steps", *TAGS, "gail_reward_per_step", "package")
EXPERIMENTS = ("gail_goal", "stability_budget")


def read_scalars(tb_dir: Path) -> Dict[str, Dict[int, float]]:
    """tag -> {step: value} of :data:`TAGS` over every event file under ``tb_dir``."""
    from runner.tb_logs import read_scalars as read

    return read(tb_dir, TAGS.values())


def at_checkpoints(series: Dict[str, Dict[int, float]], every: int) -> List[Dict[str, float]]:
    """One row per multiple of ``every`` up to the last logged step: each tag's value logged nearest it, if that
    is within ``every / 2`` of it.  The bound matters for a cell resumed on a fresh machine: its log there starts
    where the repository state did (say 950k), and a checkpoint at 200k must not show the 950k value."""
    steps = sorted({step for values in series.values() for step in values})
    rows = []
    for target in range(every, (steps[-1] if steps else 0) + every // 2 + 1, every):
        row = {"env_steps": target}
        for column, tag in TAGS.items():
            values = series.get(tag) or {}
            nearest = min(values, key=lambda s: abs(s - target)) if values else None
            near = nearest is not None and abs(nearest - target) <= every // 2
            row[column] = round(values[nearest], 4) if near else ""
        if all(row[column] == "" for column in TAGS):
            continue
        if row["gail_return"] != "" and row["episode_length"]:
            row["gail_reward_per_step"] = round(row["gail_return"] / row["episode_length"], 4)
        rows.append(row)
    return rows


def merge(kept: List[Dict], found: List[Dict]) -> List[Dict]:
    """The CSV's earlier rows with this machine's ``found`` ones over them, ordered by experiment, variant, seed
    and env steps (:func:`runner.tb_logs.merge_rows`): a cell read on an earlier machine keeps its rows (with
    their package); a row of the same cell, package and env steps read here replaces the earlier one."""
    from runner.tb_logs import merge_rows

    return merge_rows(kept, found, COLUMNS, lambda row: (row["experiment"], row["variant"], int(row["seed"]),
                                                         row["package"], int(row["env_steps"])))


def rows(experiment_names, every: int, package: str, workroot: Path) -> List[Dict]:
    from runner import experiments
    from runner.dispatch import cell_workdir

    out = []
    for name in experiment_names:
        experiment = experiments.get(name)
        for cell in experiment.grid():
            if cell.method != "gail":
                continue
            tb_dir = cell_workdir(workroot, cell, package) / "tb"
            if not tb_dir.is_dir():
                print(f"gail_discriminator.py: {name}/{cell.id}: no TensorBoard log in {tb_dir}; skipped")
                continue
            variant = experiment.variant(cell) if experiment.variant else cell.method
            found = at_checkpoints(read_scalars(tb_dir), every)
            out += [{"experiment": name, "variant": variant, "seed": cell.seed, **row, "package": package}
                    for row in found]
            print(f"gail_discriminator.py: {name}/{variant} seed {cell.seed}: {len(found)} checkpoints",
                  flush=True)
    return out


def _value(row: Dict, column: str, digits: int) -> str:
    return "—" if row.get(column, "") == "" else f"{float(row[column]):.{digits}f}"


def main(argv=None) -> int:
    from runner.dispatch import default_workroot
    from runner.provenance import code_version
    from runner.reporting import RESULTS_DIR, read_rows, write_rows, write_section
    from runner.tb_logs import reader_arguments

    names, every = reader_arguments("gail_discriminator.py", __doc__, EXPERIMENTS, 200_000,
                                    "env steps between the rows of a cell", argv)
    package = code_version()["package"]
    found = rows(names, every, package, default_workroot())
    if not found:
        print("gail_discriminator.py: no GAIL cell of these experiments has run here on this package version")
        return 1
    # atomically, in COLUMNS' order (a checkpoint without a GAIL reward has no reward a step)
    table = merge(read_rows(RESULTS_DIR / "gail_discriminator.csv"), found)
    write_rows(RESULTS_DIR / "gail_discriminator.csv", table)
    lines = ["| experiment | variant | seed | env steps | D's accuracy, expert | D's accuracy, generator | GAIL "
             "reward a step | GAIL reward an episode | true return an episode | episode length |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    lines += [f"| {r['experiment']} | {r['variant']} | {r['seed']} | {int(r['env_steps']) // 1000:,}k | "
              f"{_value(r, 'disc_acc_expert', 3)} | {_value(r, 'disc_acc_gen', 3)} | "
              f"{_value(r, 'gail_reward_per_step', 3)} | {_value(r, 'gail_return', 1)} | "
              f"{_value(r, 'true_return', 0)} | {_value(r, 'episode_length', 0)} |" for r in table]
    packages = ", ".join(f"`{p}`" for p in sorted({r["package"] for r in table}))
    lines += ["", f"Package {packages}. From each GAIL cell's TensorBoard log (`imitation`'s): the discriminator "
              "D's accuracy on the expert's and on the generator's transitions (mean over the round's updates), "
              "the GAIL reward (`-log(1 - D)`, what PPO maximizes) a step and summed over a training episode, "
              "and the training episodes' true return and length (the env as the cell trains on it: without "
              f"fall termination in `no-termination`), each the value logged nearest every {every:,} env "
              "steps. Raw rows: `benchmarks/results/gail_discriminator.csv`."]
    write_section("gail_discriminator", "What GAIL's discriminator does in training (issue 30)", lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
