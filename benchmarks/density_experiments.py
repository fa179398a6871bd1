"""The density experiments of "SLIL: Stabilized Likelihood-based Imitation Learning" (ICLR 2022 submission on
OpenReview, §5.2): test log-likelihood (Fig. 9) and latent EMD (Table 1).

For Hopper-v4 and Walker2d-v4, with the first 4, 11, 18 and 25 bundled training trajectories, it trains each
variant (DCNF, CNF, SoftFlow) with each seed (validation on whole held-out trajectories), and measures on 50
held-out expert trajectories (regenerated from the bundled expert, seed 10000) the mean test log-likelihood per
state and three latent-to-N(0, I) distances of 2000 held-out states: the paper's Table 1 estimator (sum over
dimensions of the 1-D W1 to N(0, 1), ``sb3_slil.metrics.latent_marginal_w1_sum``), the joint point-cloud EMD,
and the mean per-dimension EMD at 20000 points.  Each finished run appends a row to ``results/density.csv``; a
rerun skips runs already there, so a killed sweep resumes where it stopped.  Then it draws
``results/density_fig9.png`` and rewrites the table in RESULTS.md next to the paper's numbers.

    python benchmarks/density_experiments.py [--env Hopper-v4 --env Walker2d-v4] [--seeds 0 1 2]
    python benchmarks/density_experiments.py --report-only      # table and plot from the CSV
"""

from __future__ import annotations

import argparse
import itertools
import time

import numpy as np
import torch
from common import RESULTS_DIR, append_row, read_rows, write_section
from tqdm import tqdm

from sb3_slil.flows.noise import VARIANTS

CSV = RESULTS_DIR / "density.csv"
PLOT = RESULTS_DIR / "density_fig9.png"
ENVS = ("Hopper-v4", "Walker2d-v4")
TRAJECTORIES = (4, 11, 18, 25)
LABELS = {"cnf": "CNF", "softflow": "SoftFlow", "dcnf": "DCNF"}
# Paper, Table 1: latent EMD for 4/11/18/25 trajectories.
PAPER_EMD = {
    ("Hopper-v4", "cnf"): (13.73, 2.69, 12.09, 11.95), ("Hopper-v4", "softflow"): (1.88, 1.42, 0.94, 0.68),
    ("Hopper-v4", "dcnf"): (0.63, 0.52, 0.49, 0.49), ("Walker2d-v4", "cnf"): (3.22, 3.72, 3.73, 2.85),
    ("Walker2d-v4", "softflow"): (2.04, 1.53, 1.10, 1.02), ("Walker2d-v4", "dcnf"): (1.44, 0.80, 0.80, 0.64),
}


def run_one(env_id: str, n_traj: int, variant: str, seed: int, iterations: int, test_states: np.ndarray):
    from sb3_slil.experts.demonstrations import load_demonstrations
    from sb3_slil.flows import DCNF
    from sb3_slil.metrics import (
        latent_emd,
        latent_marginal_w1_sum,
        marginal_latent_emd,
        test_log_likelihood,
        trajectory_groups,
        trajectory_states,
    )

    trajectories = load_demonstrations(env_id, "train", n_traj)
    train = trajectory_states(trajectories, include_last=True)
    flow = DCNF(train.shape[1], variant=variant, seed=seed, device="cpu", env_id=env_id)
    started = time.perf_counter()
    flow.fit(train, n_iterations=iterations, progress_bar=False,
             groups=trajectory_groups(trajectories, include_last=True))
    return {
        "env_id": env_id, "n_trajectories": n_traj, "variant": variant, "seed": seed, "iterations": iterations,
        "iterations_run": flow.training_summary["iterations"], "train_states": len(train),
        "test_states": len(test_states), "test_log_prob": round(test_log_likelihood(flow, test_states), 4),
        "latent_emd": round(latent_emd(flow, test_states, seed=seed), 4), "emd_points": 2000,
        "marginal_latent_emd": round(marginal_latent_emd(flow, test_states, seed=seed), 4),
        "latent_w1_sum": round(latent_marginal_w1_sum(flow, test_states, seed=seed), 4),
        "validation_split": flow.training_summary["validation_split"],
        "train_wall_s": round(time.perf_counter() - started, 1),
    }


def _stats(rows, env_id, variant, key):
    means, stds = [], []
    for n in TRAJECTORIES:
        values = [float(r[key]) for r in rows if r["env_id"] == env_id and r["variant"] == variant
                  and int(r["n_trajectories"]) == n and r.get(key) not in (None, "")]
        means.append(np.mean(values) if values else np.nan)
        stds.append(np.std(values) if values else np.nan)
    return np.array(means), np.array(stds)


def _table(rows, envs, key: str, digits: int, paper=None) -> list:
    """A markdown table of mean ± std over seeds of ``key``, one row per (task, variant), optionally '/ paper'."""
    lines = ["| task | variant | " + " | ".join(f"{n} traj." for n in TRAJECTORIES) + " |",
             "|---|---|" + "---:|" * len(TRAJECTORIES)]
    for env_id in envs:
        for variant in VARIANTS:
            mean, std = _stats(rows, env_id, variant, key)
            cells = ["—" if np.isnan(m) else f"{m:.{digits}f} ± {s:.{digits}f}"
                     for m, s in zip(mean, std, strict=True)]
            if paper is not None:
                cells = [f"{c} / {p}" for c, p in zip(cells, paper[(env_id, variant)], strict=True)]
            lines.append(f"| {env_id} | {LABELS[variant]} | " + " | ".join(cells) + " |")
    return lines


def report(rows) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    envs = [e for e in ENVS if any(r["env_id"] == e for r in rows)]
    if not envs:
        return
    fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 3.8), squeeze=False)
    for ax, env_id in zip(axes[0], envs, strict=True):
        for variant in VARIANTS:
            mean, std = _stats(rows, env_id, variant, "test_log_prob")
            ax.errorbar(TRAJECTORIES, mean, yerr=std, marker="o", capsize=3, label=LABELS[variant])
        ax.set(title=env_id, xlabel="number of training trajectories", ylabel="test log-likelihood (nats/state)")
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    fig.savefig(PLOT, dpi=120)

    seeds = sorted({int(r["seed"]) for r in rows})
    lines = ["![test log-likelihood](density_fig9.png)", "",
             "Test log-likelihood of held-out expert states (Fig. 9), mean ± std over seeds "
             f"{', '.join(map(str, seeds))}:", "", *_table(rows, envs, "test_log_prob", 2)]
    from sb3_slil.metrics import gaussian_emd_floor, marginal_w1_sum_floor

    dims = {e: 11 if e.startswith("Hopper") else 17 for e in envs}
    floors = {e: gaussian_emd_floor(dims[e]) for e in envs}
    w1_floors = {e: marginal_w1_sum_floor(dims[e]) for e in envs}
    lines += ["", "**Which estimator is the paper's.** Table 1 cites Ling & Okada's EMD-L1, a distance between "
              "histograms; for one-dimensional histograms EMD-L1 is the L1 distance between cumulative sums, the "
              "1-D W1. Summed over latent dimensions at 2000 points, a perfect flow scores "
              + ", ".join(f"{e} {w1_floors[e]:.2f}" for e in envs) + " (`marginal_w1_sum_floor`), at the "
              "level of the paper's DCNF plateau (Hopper 0.49, Walker2d 0.64) — so the first table below, "
              "`latent_w1_sum`, is the one to compare with the paper. The joint point-cloud EMD cannot be: its "
              "floor (two independent 2000-point N(0, I) samples) is "
              + ", ".join(f"{e} {f:.2f}" for e, f in floors.items()) + ", above the paper's DCNF numbers. "
              "The mean per-dimension EMD at 20000 points is the same quantity as the first, divided by the "
              "dimension and with a 3x lower floor (about 0.013); it is kept as the low-noise view."]
    if any(r.get("latent_w1_sum") not in (None, "") for r in rows):
        lines += ["", "Table 1 estimator: sum over latent dimensions of the 1-D W1 to N(0, 1), 2000 points, ours "
                  "(mean ± std) / paper:", "", *_table(rows, envs, "latent_w1_sum", 2, PAPER_EMD)]
    else:
        lines += ["", "Table 1 estimator (`latent_w1_sum`): not in these rows yet (they predate it; a rerun on an "
                  "empty CSV adds it). For the bundled Hopper and Walker2d flows it is measured in the "
                  "\"Table 1 estimator on the bundled flows\" section."]
    lines += ["", "Joint latent EMD to N(0, I), 2000 points a side, ours (mean ± std) / paper:", "",
              *_table(rows, envs, "latent_emd", 2, PAPER_EMD),
              "", "Per-dimension latent EMD (mean over dimensions of the exact 1-D EMD to N(0, 1), 20000 points):",
              "", *_table(rows, envs, "marginal_latent_emd", 3)]
    splits = sorted({r.get("validation_split") or "state" for r in rows})
    lines += ["", f"Validation split of these rows: {', '.join(splits)} (runs before trajectory-wise validation "
              "held out single states)."]
    lines += ["", "Each run: the first N bundled training trajectories, the package's DCNF defaults "
              f"({rows[0]['iterations']} iterations, batch 512), the variant's noise only differing; 50 "
              "held-out trajectories; EMD on 2000 points a side (exact, POT). Raw rows: "
              "`benchmarks/results/density.csv`."]
    write_section("density", "Expert state density: Fig. 9 and Table 1 (DCNF issue)", lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", action="append", default=None)
    parser.add_argument("--trajectories", type=int, nargs="+", default=list(TRAJECTORIES))
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--iterations", type=int, default=2000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--report-only", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    if not args.report_only:
        from sb3_slil.experts.demonstrations import load_demonstrations
        from sb3_slil.metrics import trajectory_states

        done = {(r["env_id"], int(r["n_trajectories"]), r["variant"], int(r["seed"])) for r in read_rows(CSV)}
        for env_id in args.env or ENVS:
            test = trajectory_states(load_demonstrations(env_id, "test"), include_last=True)
            grid = itertools.product(args.seeds, args.trajectories, args.variants)
            runs = [(env_id, n, v, s) for s, n, v in grid if (env_id, n, v, s) not in done]
            for run in tqdm(runs, desc=f"density {env_id}"):
                append_row(CSV, run_one(*run, args.iterations, test))
    report(read_rows(CSV))


if __name__ == "__main__":
    main()
