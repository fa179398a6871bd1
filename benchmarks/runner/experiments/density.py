"""``density``: the density experiments of "SLIL: Stabilized Likelihood-based Imitation Learning" (ICLR 2022
submission on OpenReview, §5.2), test log-likelihood (Fig. 9) and latent EMD (Table 1), on the runner.

A cell is (task, variant, n_trajectories, seed): for Hopper-v4 and Walker2d-v4, the first 4, 11, 18 or 25
bundled training trajectories, a flow variant (``method``, a name of ``sb3_slil.flows.presets``; 2000 iterations,
validation on whole held-out trajectories), seeds 0-2.  The variants: DCNF, and the CNF and SoftFlow stand-ins
on DCNF's own network (``dcnf``, ``cnf``, ``softflow``: the package's DCNF defaults but for the noise), and CNF
and SoftFlow configured as FFJORD's and SoftFlow's reference code does (``cnf_ffjord``, ``softflow_ref``: their
network, adaptive solver, trace estimator and noise; added after the first three, as cells of their own at the
bundled flows' 2000 iterations, so the first three's cells and ids are unchanged).  It is measured by
``sb3_slil.metrics.evaluate_flow`` on 50 held-out expert trajectories (regenerated from the bundled expert, seed
10000): mean test log-likelihood per state, the paper's Table 1 estimator (``latent_w1_sum``), the joint latent
EMD and the per-dimension latent EMD (at 20000 points), with their floors.  Rows made before the runner (columns
``env_id``/``variant``/``n_trajectories``, no ``cell_id``: 1000 iterations, state-wise validation) stay in
``results/density.csv`` and in the report, as a series of their own.

    python benchmarks/sweep.py density [--workers 2] [--only task=Hopper-v4] [--set iterations=1000]
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

TASKS, TRAJECTORIES, SEEDS = ("Hopper-v4", "Walker2d-v4"), (4, 11, 18, 25), (0, 1, 2)
#: sb3_slil.flows.VARIANTS (not imported: experiment modules must import without torch; a test checks they agree)
VARIANTS = ("dcnf", "cnf", "softflow", "cnf_ffjord", "softflow_ref")
#: the variants of the first grid; the reference configurations came later and their cells follow these
FIRST_VARIANTS, REFERENCE_VARIANTS = VARIANTS[:3], VARIANTS[3:]
#: sb3_slil.flows.pretrained.PRETRAINED_ITERATIONS, the bundled flows' iterations
ITERATIONS = 2000
LABELS = {"cnf": "CNF", "softflow": "SoftFlow", "dcnf": "DCNF", "cnf_ffjord": "CNF (FFJORD ref.)",
          "softflow_ref": "SoftFlow (ref.)"}
#: which of the paper's baselines a variant stands for (the paper's numbers it is shown beside)
PAPER_VARIANT = {"cnf_ffjord": "cnf", "softflow_ref": "softflow"}
#: a cell's CPU cost relative to a DCNF cell of as many iterations, for ``--dry-run`` before any cell of the
#: variant has finished: whole cells (2000 iterations, Hopper-v4, 4 demonstrations, package b7b1011, one core
#: shared with another job) took 7523 s (``cnf_ffjord``) and 2647 s (``softflow_ref``) against DCNF's 231 s —
#: adaptive solves take more steps as a flow trains, so timing the first iterations said 4 and 2
COST = {"cnf_ffjord": 33.0, "softflow_ref": 11.0}
#: paper, Table 1: latent EMD for 4/11/18/25 trajectories
PAPER_EMD = {
    ("Hopper-v4", "cnf"): (13.73, 2.69, 12.09, 11.95), ("Hopper-v4", "softflow"): (1.88, 1.42, 0.94, 0.68),
    ("Hopper-v4", "dcnf"): (0.63, 0.52, 0.49, 0.49), ("Walker2d-v4", "cnf"): (3.22, 3.72, 3.73, 2.85),
    ("Walker2d-v4", "softflow"): (2.04, 1.53, 1.10, 1.02), ("Walker2d-v4", "dcnf"): (1.44, 0.80, 0.80, 0.64),
}


def grid() -> List[Cell]:
    # seed-major, as the script before the runner ran them: every setting has one seed early in a sweep; the
    # reference configurations' cells after all of the first grid's, in the same order
    return [Cell.make("density", task, variant, n, seed, 0, {"iterations": ITERATIONS})
            for variants in (FIRST_VARIANTS, REFERENCE_VARIANTS)
            for task in TASKS for seed in SEEDS for n in TRAJECTORIES for variant in variants]


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.flow_cells import evaluation_row, fitted_flow, split_overrides

    iterations, flow_kwargs, fit_kwargs, evaluation = split_overrides(cell, ITERATIONS)

    def fit(checkpoint_path):
        from sb3_slil.experts.demonstrations import load_demonstrations
        from sb3_slil.flows import DCNF
        from sb3_slil.metrics import trajectory_groups, trajectory_states

        trajectories = load_demonstrations(cell.task, "train", cell.n_demonstrations)
        train = trajectory_states(trajectories, include_last=True)
        flow = DCNF(train.shape[1], variant=cell.method, seed=cell.seed, device="cpu", env_id=cell.task,
                    **flow_kwargs)
        flow.fit(train, n_iterations=iterations, progress_bar=False,
                 groups=trajectory_groups(trajectories, include_last=True), checkpoint_path=checkpoint_path,
                 **fit_kwargs)
        return flow, {"train_states": len(train)}

    flow, info = fitted_flow(workdir, fit)
    row = evaluation_row(flow, info, cell, iterations, evaluation, workdir)
    # the solver in full (an adaptive one has tolerances, not steps) and the trace the fit used
    row.update(solver=flow.solver.describe(), train_divergence=flow.train_divergence,
               activation=flow.activation)
    return [row]


def check_override(key, value) -> None:
    from runner.flow_cells import check_flow_override

    check_flow_override(key, value)


def budget(cell: Cell) -> float:
    """A cell's work for ``--dry-run``: its flow's training iterations (the evaluation scales with them), times
    the variant's cost relative to DCNF (:data:`COST`)."""
    return float(cell.kwargs.get("iterations", ITERATIONS)) * COST.get(cell.method, 1.0)


def _normalized(rows: List[Dict[str, str]]) -> List[Dict[str, str]]:
    """Old rows (``env_id``, ``variant``, ``n_trajectories``) and runner rows (``task``, ``method``,
    ``n_demonstrations``) in one shape, each with its ``series``: the settings its numbers belong to."""
    out = []
    for r in rows:
        if r.get("cell_id"):
            overrides = {k: v for k, v in json.loads(r.get("overrides") or "{}").items() if k != "iterations"}
            series = f"package `{r['package']}`, {r['iterations']} iterations, {r['validation_split']}-wise " \
                     "validation" + (f", overrides {json.dumps(overrides, sort_keys=True)}" if overrides else "")
            out.append({**r, "env_id": r["task"], "variant": r["method"], "n_trajectories": r["n_demonstrations"],
                        "series": series})
        else:
            split = r.get("validation_split") or "state"
            out.append({**r, "series": f"before the runner, {r['iterations']} iterations, {split}-wise "
                                       "validation"})
    return out


def _values(rows, env_id, variant, key):
    """Per demonstration count of :data:`TRAJECTORIES`, the list of ``key``'s values over seeds."""
    return [[float(r[key]) for r in rows if r["env_id"] == env_id and r["variant"] == variant
             and int(r["n_trajectories"]) == n and r.get(key) not in (None, "")] for n in TRAJECTORIES]


def _stats(rows, env_id, variant, key):
    import numpy as np

    values = _values(rows, env_id, variant, key)
    return (np.array([np.mean(v) if v else np.nan for v in values]),
            np.array([np.std(v) if v else np.nan for v in values]))


def _table(rows, envs, key: str, digits: int, paper=None) -> List[str]:
    """A markdown table of mean ± std over seeds of ``key``, one row per (task, variant), optionally '/ paper'."""
    from runner.reporting import mean_std

    lines = ["| task | variant | " + " | ".join(f"{n} traj." for n in TRAJECTORIES) + " |",
             "|---|---|" + "---:|" * len(TRAJECTORIES)]
    for env_id in envs:
        for variant in VARIANTS:
            values = _values(rows, env_id, variant, key)
            if not any(values):
                continue  # a variant this series did not run
            cells = [mean_std(v, digits) for v in values]
            if paper is not None:
                cells = [f"{c} / {p}" for c, p in zip(cells, paper[(env_id, PAPER_VARIANT.get(variant, variant))],
                                                       strict=True)]
            lines.append(f"| {env_id} | {LABELS[variant]} | " + " | ".join(cells) + " |")
    return lines


def _series_tables(rows, envs) -> List[str]:
    lines = [f"Test log-likelihood of held-out expert states (Fig. 9), mean ± std over seeds "
             f"{', '.join(map(str, sorted({int(r['seed']) for r in rows})))}:", "",
             *_table(rows, envs, "test_log_prob", 2)]
    if any(r.get("latent_w1_sum") not in (None, "") for r in rows):
        lines += ["", "Table 1 estimator: sum over latent dimensions of the 1-D W1 to N(0, 1), 2000 points, ours "
                  "(mean ± std) / paper:", "", *_table(rows, envs, "latent_w1_sum", 2, PAPER_EMD)]
    else:
        lines += ["", "Table 1 estimator (`latent_w1_sum`): not in these rows (they predate it; the runner's rows "
                  "have it). For the bundled Hopper and Walker2d flows it is measured in the "
                  "\"Table 1 estimator on the bundled flows\" section."]
    lines += ["", "Joint latent EMD to N(0, I), 2000 points a side, ours (mean ± std) / paper:", "",
              *_table(rows, envs, "latent_emd", 2, PAPER_EMD),
              "", "Per-dimension latent EMD (mean over dimensions of the exact 1-D EMD to N(0, 1), 20000 points):",
              "", *_table(rows, envs, "marginal_latent_emd", 3)]
    return lines


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from runner.reporting import write_section
    from sb3_slil.flows.presets import PRESETS
    from sb3_slil.metrics import gaussian_emd_floor, marginal_w1_sum_floor

    rows = _normalized(rows)
    envs = [e for e in TASKS if any(r["env_id"] == e for r in rows)]
    if not envs:
        return
    series = list(dict.fromkeys(r["series"] for r in rows))
    # each panel's legend sits to its right, where it cannot hide a series (inside, it covered the Series 1 curves)
    fig, axes = plt.subplots(1, len(envs), figsize=(6.6 * len(envs), 3.8), squeeze=False)
    for ax, env_id in zip(axes[0], envs, strict=True):
        for k, name in enumerate(series):
            subset = [r for r in rows if r["series"] == name]
            for c, variant in enumerate(VARIANTS):
                mean, std = _stats(subset, env_id, variant, "test_log_prob")
                if np.isnan(mean).all():
                    continue
                label = LABELS[variant] + (f" ({k + 1})" if len(series) > 1 else "")
                ax.errorbar(TRAJECTORIES, mean, yerr=std, marker="o", capsize=3, label=label, color=f"C{c}",
                            ls=("-", "--", ":", "-.")[k % 4])
        ax.set(title=env_id, xlabel="number of training trajectories", ylabel="test log-likelihood (nats/state)")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)
    fig.tight_layout()
    fig.savefig(Path(results_dir) / "density_fig9.png", dpi=120)

    lines = ["![test log-likelihood](density_fig9.png)", ""]
    if len(series) > 1:
        lines += ["Rows of different settings are not averaged together: each series below has its own tables "
                  "(in the plot, series k is the k-th line style: " + "; ".join(
                      f"{k + 1}: {name}" for k, name in enumerate(series)) + ").", ""]
    for k, name in enumerate(series):
        subset = [r for r in rows if r["series"] == name]
        lines += [f"### Series {k + 1}: {name}" if len(series) > 1 else f"All rows: {name}.", ""]
        lines += _series_tables(subset, [e for e in envs if any(r["env_id"] == e for r in subset)]) + [""]
    dims = {e: 11 if e.startswith("Hopper") else 17 for e in envs}
    floors = {e: gaussian_emd_floor(dims[e]) for e in envs}
    w1_floors = {e: marginal_w1_sum_floor(dims[e]) for e in envs}
    lines += ["**Which estimator is the paper's.** Table 1 cites Ling & Okada's EMD-L1, a distance between "
              "histograms; for one-dimensional histograms EMD-L1 is the L1 distance between cumulative sums, the "
              "1-D W1. Summed over latent dimensions at 2000 points, a perfect flow scores "
              + ", ".join(f"{e} {w1_floors[e]:.2f}" for e in envs) + " (`marginal_w1_sum_floor`), at the "
              "level of the paper's DCNF plateau (Hopper 0.49, Walker2d 0.64) — so the Table 1 estimator "
              "(`latent_w1_sum`) is the one to compare with the paper. The joint point-cloud EMD cannot be: its "
              "floor (two independent 2000-point N(0, I) samples) is "
              + ", ".join(f"{e} {f:.2f}" for e, f in floors.items()) + ", above the paper's DCNF numbers. "
              "The mean per-dimension EMD at 20000 points is the same quantity as the Table 1 estimator, divided "
              "by the dimension and with a 3x lower floor (about 0.013); it is kept as the low-noise view."]
    present = [v for v in VARIANTS if any(r["variant"] == v for r in rows)]
    lines += ["", "**Variants** (`method`; settings from `sb3_slil.flows.presets`, hidden widths for "
              + " / ".join(f"{e} (d = {dims[e]})" for e in envs) + "):", ""]
    for v in present:
        preset = PRESETS[v]
        widths = (" (" + ", ".join(f"{e}: {'×'.join(map(str, preset.hidden_dims_for(dims[e])))}" for e in envs)
                  + ")" if preset.width_per_dim else "")
        paper = (f" The paper column shows the paper's {LABELS[PAPER_VARIANT[v]]} numbers."
                 if v in PAPER_VARIANT else "")
        lines.append(f"- {LABELS[v]} (`{v}`): {preset.description}; {preset.settings()}{widths}.{paper}")
    lines += ["", "Each run: the first N bundled training trajectories, batch 512, Adam at 1e-3, iterations as "
              "each series says, the variant's settings above (`dcnf`, `cnf` and `softflow` share DCNF's network "
              "and solver and differ in their noise only); 50 held-out trajectories; "
              "EMD on 2000 points a side (exact, POT); the runner's rows are measured by "
              "`sb3_slil.metrics.evaluate_flow`, with the metric functions the earlier rows used. Rows "
              "come from `python benchmarks/sweep.py density` (resumable; `--report-only` redraws this section); "
              "rows made earlier by `python benchmarks/density_experiments.py` before the runner are kept and "
              "shown as their own series. Raw rows: `benchmarks/results/density.csv`."]
    write_section("density", "Expert state density: Fig. 9 and Table 1 (DCNF issue)", lines,
                  path=Path(results_dir) / "RESULTS.md")


EXPERIMENTS = [Experiment("density", grid, run, report, check_override, seconds_per_step=0.1,
                          description="Fig. 9 / Table 1: DCNF, CNF, SoftFlow on Hopper and Walker2d, 4-25 "
                                      "trajectories, 3 seeds", budget=budget)]
