"""``pretrained_flows``: the bundled DCNF of every task, trained on its bundled demonstrations (DCNF issue,
item 6), on the runner.

A cell is one task: ``sb3_slil.flows.pretrained.train_pretrained`` (all bundled training trajectories, the
bundled flows' settings, 2000 iterations) fits the flow into the cell's folder, and
``sb3_slil.metrics.evaluate_flow`` measures it on the 50 regenerated held-out trajectories (test
log-likelihood, Table 1 estimator, joint and per-dimension latent EMD, floors).  Each row records the sha256 of
its flow.  Rows made before the runner (column ``env_id``, no ``cell_id``) stay in
``results/pretrained_flows.csv`` and in the report.

The package data is written only when asked, with the ``install`` override:

- absent or ``false`` (the grid): the flow stays in the cell's folder; the bundled flow is untouched.
- ``true``: the flow becomes the task's bundled flow only where the task has none.  A task that has one fails
  its cell before training, with one line naming the file: a rerun never replaces a bundled flow silently,
  since every SLIL run that uses the bundled flow depends on it.
- ``"overwrite"``: trains and replaces the bundled flow (atomically).

Installing changes ``sb3_slil/`` and so the package version that every sweep keys its cells by: SLIL cells of
the other experiments start afresh afterwards, which is right, as their density reward has changed.  It writes
to this checkout, so run it on one machine (the process backend), not on a cluster.

    python benchmarks/sweep.py pretrained_flows [--only task=Hopper-v4] [--set install=true]
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

INSTALL_VALUES = (False, True, "overwrite")


def grid() -> List[Cell]:
    from sb3_slil.flows.pretrained import PRETRAINED_ITERATIONS, PRETRAINED_SEED
    from sb3_slil.tasks import TASK_IDS

    return [Cell.make("pretrained_flows", task, "dcnf", None, PRETRAINED_SEED, 0,
                      {"iterations": PRETRAINED_ITERATIONS}) for task in TASK_IDS]


def _check_install(value) -> None:
    if not any(value is v or value == v and not isinstance(value, bool) for v in INSTALL_VALUES):
        raise ValueError(f"install must be false, true or \"overwrite\", got {value!r}")


def check_override(key, value) -> None:
    from runner.flow_cells import EVAL_KEYS

    # the bundled flows' settings are train_pretrained's: only the iterations and the evaluation vary
    known = ("iterations", "install", *EVAL_KEYS)
    if key not in known:
        raise ValueError(f"a pretrained_flows cell takes no argument {key!r}; it takes: "
                         f"{', '.join(sorted(known))}")
    if key == "install":
        _check_install(value)


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.flow_cells import FLOW_FILE, evaluation_row, fitted_flow, sha256, split_overrides
    from sb3_slil.common.atomic import copy_atomic
    from sb3_slil.common.paths import DATA_DIR
    from sb3_slil.flows.pretrained import PRETRAINED_ITERATIONS, pretrained_path

    install = cell.kwargs.get("install", False)
    _check_install(install)
    bundled = pretrained_path(cell.task)
    fitted = Path(workdir) / FLOW_FILE
    if install is True and bundled.is_file() and not (fitted.is_file() and sha256(fitted) == sha256(bundled)):
        # refused before the fit (minutes); an earlier attempt of this cell that installed its flow goes on
        raise FileExistsError(f"{bundled} exists: install=true only adds a missing bundled flow; --set "
                              "install=overwrite retrains and replaces it")
    iterations, _, _, evaluation = split_overrides(cell, PRETRAINED_ITERATIONS, flow_keys=())

    def fit(checkpoint_path):
        from sb3_slil.experts.demonstrations import load_demonstrations
        from sb3_slil.flows.pretrained import train_pretrained
        from sb3_slil.metrics import trajectory_states

        flow = train_pretrained(cell.task, cell.n_demonstrations, iterations, device="cpu", progress_bar=False,
                                checkpoint_path=checkpoint_path)
        states = trajectory_states(load_demonstrations(cell.task, n=cell.n_demonstrations), include_last=True)
        return flow, {"train_states": len(states)}

    flow, info = fitted_flow(workdir, fit)
    row = evaluation_row(flow, info, cell, iterations, evaluation, workdir)
    row["installed"] = ""
    if install:
        if not (bundled.is_file() and sha256(bundled) == row["flow_sha256"]):
            copy_atomic(fitted, bundled)
        try:
            row["installed"] = bundled.relative_to(DATA_DIR.parents[1]).as_posix()  # sb3_slil/data/flows/<file>
        except ValueError:  # a pretrained_path pointed elsewhere (tests)
            row["installed"] = str(bundled)
    return [row]


def _chosen_rows(rows: List[Dict[str, str]], tasks) -> Dict[str, tuple]:
    """Per task, the row to show and what its flow is: the row whose flow is the bundled one now, else the
    last row from before the runner (which wrote the bundled flow), else the last runner row."""
    from runner.flow_cells import sha256
    from sb3_slil.flows.pretrained import pretrained_path

    chosen = {}
    for task in tasks:
        mine = [r for r in rows if (r.get("env_id") or r.get("task")) == task]
        bundled = pretrained_path(task)
        digest = sha256(bundled) if bundled.is_file() else None
        matching = [r for r in mine if r.get("cell_id") and r.get("flow_sha256") == digest]
        old = [r for r in mine if not r.get("cell_id")]
        if matching:
            chosen[task] = (matching[-1], "bundled")
        elif old:
            chosen[task] = (old[-1], "bundled when made" + ("" if digest else " (file gone)"))
        elif mine:
            chosen[task] = (mine[-1], "not installed")
    return chosen


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    from runner.reporting import write_section
    from sb3_slil.metrics import gaussian_emd_floor, marginal_w1_sum_floor
    from sb3_slil.tasks import TASK_IDS

    chosen = _chosen_rows(rows, TASK_IDS)
    lines = ["| task | flow | dim | train states | iterations | train wall time (s) | held-out val LL | test LL "
             "(50 traj.) | latent EMD (2000 pts) | Gaussian floor | per-dim. latent EMD | Table 1 estimator "
             "| its floor |", "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for task in TASK_IDS:
        if task not in chosen:
            lines.append(f"| {task} | not trained yet | | | | | | | | | | | |")
            continue
        r, flow = chosen[task]
        dim = int(r["dim"])
        floor = r.get("gaussian_emd_floor") or f"{gaussian_emd_floor(dim):.3f}"
        w1 = r.get("latent_w1_sum") or "—"
        w1_floor = r.get("latent_w1_sum_floor") or f"{marginal_w1_sum_floor(dim):.4f}"
        iterations = r.get("iterations_run") or r["iterations"]
        lines.append(f"| {task} | {flow} | {dim} | {r['train_states']} | {iterations} | {r['train_wall_s']} | "
                     f"{r['val_log_prob']} | {r['test_log_prob']} | {r['latent_emd']} | "
                     f"{floor} | {r.get('marginal_latent_emd') or '—'} | {w1} | {w1_floor} |")
    runner_rows = sum(1 for r in rows if r.get("cell_id"))
    lines += ["", "DCNF defaults (one hidden layer, exact trace, RK4); log-likelihoods in nats per state, on raw "
              "(unstandardized) states. The Gaussian floor is the EMD between two independent 2000-point N(0, I) "
              "samples of that dimension (what a perfect flow would score); the per-dimension latent EMD is the "
              "mean 1-D EMD to N(0, 1); the Table 1 estimator is the sum over dimensions of the 1-D W1 to N(0, 1) "
              "at 2000 points (`latent_marginal_w1_sum`), next to its perfect-flow floor (— where a row from "
              "before the runner did not measure it; see the Table 1 section for Hopper and Walker2d). The "
              "runner's rows are measured by `sb3_slil.metrics.evaluate_flow`. Flow: `bundled` is the row whose "
              "flow (by sha256) is the "
              "package's bundled flow now; `bundled when made` a row from before the runner, which wrote the "
              "bundled flow; `not installed` a runner row whose flow stayed in its cell folder. Rows come from "
              "`python benchmarks/sweep.py pretrained_flows` (`--set install=true` adds missing bundled flows, "
              "`--set install=overwrite` replaces them); " + f"{len(rows) - runner_rows} rows from before the "
              f"runner and {runner_rows} runner rows on file. Raw rows: "
              "`benchmarks/results/pretrained_flows.csv`."]
    write_section("pretrained_flows", "Pretrained flows (DCNF issue)", lines,
                  path=Path(results_dir) / "RESULTS.md")


def budget(cell: Cell) -> float:
    """A cell's work for ``--dry-run``: its flow's training iterations."""
    return float(cell.kwargs.get("iterations", 2000))


EXPERIMENTS = [Experiment("pretrained_flows", grid, run, report, check_override, seconds_per_step=0.12,
                          description="the bundled DCNF of every task (writes package data only with "
                                      "--set install=true)", budget=budget)]
