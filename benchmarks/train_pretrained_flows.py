"""Train the bundled DCNF of every task on its bundled training demonstrations (DCNF issue, item 6).

Each task's flow is written to the package data (``sb3_slil.flows.load_pretrained(env_id)`` reads it) and one
row per task is appended to ``results/pretrained_flows.csv``: training wall time, held-out log-likelihood on
the regenerated test split and latent EMD.  A rerun skips tasks whose flow exists (``--force`` retrains).

    python benchmarks/train_pretrained_flows.py [--env ID ...] [--iterations 2000] [--force]

Validation holds out whole trajectories (``DCNF.fit(..., groups=...)``); flows trained before that held out
single states (their ``training.validation_split`` is absent).
"""

from __future__ import annotations

import argparse
import time

import torch
from common import RESULTS_DIR, append_row, read_rows, write_section
from tqdm import tqdm

from sb3_slil.experts.demonstrations import bundled_path, load_demonstrations
from sb3_slil.flows import DCNF, pretrained_path
from sb3_slil.metrics import (
    gaussian_emd_floor,
    latent_emd,
    marginal_latent_emd,
    test_log_likelihood,
    trajectory_groups,
    trajectory_states,
)
from sb3_slil.tasks import TASK_IDS

CSV = RESULTS_DIR / "pretrained_flows.csv"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", action="append", default=None)
    parser.add_argument("--iterations", type=int, default=2000)
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--force", action="store_true")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    envs = [e for e in (args.env or TASK_IDS) if bundled_path(e).is_file()]
    todo = [e for e in envs if args.force or not pretrained_path(e).is_file()]
    for env_id in tqdm(todo, desc="pretrained flows"):
        trajectories = load_demonstrations(env_id)
        train = trajectory_states(trajectories, include_last=True)
        flow = DCNF(train.shape[1], seed=0, device="cpu", env_id=env_id)
        flow.extra_metadata = {"n_trajectories": len(trajectories)}
        started = time.perf_counter()
        flow.fit(train, n_iterations=args.iterations, progress_bar=False,
                 groups=trajectory_groups(trajectories, include_last=True))
        wall = time.perf_counter() - started
        flow.save(pretrained_path(env_id))
        test = trajectory_states(load_demonstrations(env_id, "test"), include_last=True)
        append_row(CSV, {
            "env_id": env_id, "dim": flow.dim, "train_states": len(train), "iterations": flow.training_summary[
                "iterations"], "hidden_dims": " ".join(map(str, flow.hidden_dims)),
            "solver": f"{flow.solver.method}x{flow.solver.n_steps}", "threads": args.threads,
            "train_wall_s": round(wall, 1), "val_log_prob": round(flow.training_summary["best_val_log_prob"], 3),
            "test_log_prob": round(test_log_likelihood(flow, test), 3),
            "latent_emd": round(latent_emd(flow, test), 3), "test_states": len(test),
            "gaussian_emd_floor": round(gaussian_emd_floor(flow.dim), 3),
            "marginal_latent_emd": round(marginal_latent_emd(flow, test), 4),
        })

    rows = {row["env_id"]: row for row in read_rows(CSV)}
    lines = ["| task | dim | train states | iterations | train wall time (s) | held-out val LL | test LL "
             "(50 traj.) | latent EMD (2000 pts) | Gaussian floor | per-dim. latent EMD |",
             "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for env_id in TASK_IDS:
        if env_id in rows:
            r = rows[env_id]
            floor = r.get("gaussian_emd_floor") or f"{gaussian_emd_floor(int(r['dim'])):.3f}"
            marginal = r.get("marginal_latent_emd") or "—"
            lines.append(f"| {env_id} | {r['dim']} | {r['train_states']} | {r['iterations']} | "
                         f"{r['train_wall_s']} | {r['val_log_prob']} | {r['test_log_prob']} | {r['latent_emd']} | "
                         f"{floor} | {marginal} |")
        else:
            lines.append(f"| {env_id} | not trained yet | | | | | | | | |")
    lines += ["", "DCNF defaults (one hidden layer, exact trace, RK4); log-likelihoods in nats per state, on raw "
              "(unstandardized) states. The Gaussian floor is the EMD between two independent 2000-point N(0, I) "
              "samples of that dimension (what a perfect flow would score); the per-dimension latent EMD is the "
              "mean 1-D EMD to N(0, 1). Raw rows: `benchmarks/results/pretrained_flows.csv`."]
    write_section("pretrained_flows", "Pretrained flows (DCNF issue)", lines)


if __name__ == "__main__":
    main()
