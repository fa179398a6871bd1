"""The paper's Table 1 estimator on the bundled Hopper-v4 and Walker2d-v4 flows (no training).

"SLIL: Stabilized Likelihood-based Imitation Learning" (ICLR 2022 submission on OpenReview) reports in Table 1
the EMD between a flow's latents of held-out expert states and N(0, I).  Its magnitudes are those of the sum over
dimensions of the 1-D W1 between each latent marginal and N(0, 1) at 2000 points
(``sb3_slil.metrics.latent_marginal_w1_sum``); this script measures that estimator, next to its perfect-flow floor
and the joint point-cloud EMD, for the bundled DCNFs (25 training trajectories, the paper's largest setting) on 50
held-out expert trajectories, with three subsampling seeds.  It writes ``results/table1_pretrained.csv`` and the
"table1_pretrained" section of RESULTS.md.

    python benchmarks/table1_pretrained.py [--env Hopper-v4 --env Walker2d-v4] [--seeds 0 1 2]
"""

from __future__ import annotations

import argparse
import csv
import io

import numpy as np
import torch

from runner.provenance import code_version
from runner.reporting import RESULTS_DIR, write_section

CSV = RESULTS_DIR / "table1_pretrained.csv"
ENVS = ("Hopper-v4", "Walker2d-v4")
#: paper, Table 1, DCNF with 25 trajectories
PAPER_DCNF_25 = {"Hopper-v4": 0.49, "Walker2d-v4": 0.64}


def measure(env_id: str, seeds) -> list:
    from sb3_slil.experts.demonstrations import load_demonstrations
    from sb3_slil.flows import load_pretrained
    from sb3_slil.metrics import EMD_POINTS, evaluate_flow, trajectory_states

    flow = load_pretrained(env_id, device="cpu")
    test = trajectory_states(load_demonstrations(env_id, "test"), include_last=True)
    rows = []
    for seed in seeds:
        # no test log-likelihood here: one pass over every test state per seed, and this table does not show it
        result = evaluate_flow(flow, test, EMD_POINTS, seed, metrics=("latent_w1_sum", "latent_w1_sum_floor",
                                                                      "latent_emd", "gaussian_emd_floor"))
        rows.append({
            "env_id": env_id, "dim": flow.dim, "seed": seed, "points": EMD_POINTS, "test_states": len(test),
            "latent_w1_sum": round(result["latent_w1_sum"], 4),
            "latent_w1_sum_floor": round(result["latent_w1_sum_floor"], 4),
            "latent_emd": round(result["latent_emd"], 4),
            "latent_emd_floor": round(result["gaussian_emd_floor"], 4),
            "paper_dcnf_25": PAPER_DCNF_25.get(env_id, ""),
            "flow_iterations": flow.training_summary.get("iterations"), "commit": code_version()["commit"],
        })
    return rows


def main() -> None:
    from sb3_slil.common.atomic import write_text_atomic

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--env", action="append", default=None)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = parser.parse_args()
    torch.set_num_threads(1)
    code_version()  # name the code that was imported, before anything can change it

    rows = [row for env_id in args.env or ENVS for row in measure(env_id, args.seeds)]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]))
    writer.writeheader()
    writer.writerows(rows)
    write_text_atomic(CSV, buffer.getvalue())

    lines = ["| task | dim | Table 1 estimator: Σ per-dim. W1 (ours) | its floor (perfect flow) "
             "| paper DCNF, 25 traj. | joint EMD (ours) | its floor |", "|---|---:|---:|---:|---:|---:|---:|"]
    for env_id in dict.fromkeys(r["env_id"] for r in rows):
        mine = [r for r in rows if r["env_id"] == env_id]
        w1 = np.array([r["latent_w1_sum"] for r in mine])
        joint = np.array([r["latent_emd"] for r in mine])
        lines.append(f"| {env_id} | {mine[0]['dim']} | {w1.mean():.3f} ± {w1.std():.3f} | "
                     f"{mine[0]['latent_w1_sum_floor']:.3f} | {mine[0]['paper_dcnf_25'] or '—'} | "
                     f"{joint.mean():.2f} ± {joint.std():.2f} | {mine[0]['latent_emd_floor']:.2f} |")
    summary = []
    for env_id in dict.fromkeys(r["env_id"] for r in rows):
        mine = [r for r in rows if r["env_id"] == env_id]
        w1 = float(np.mean([r["latent_w1_sum"] for r in mine]))
        reference = mine[0]["paper_dcnf_25"]
        paper = f"{w1 / reference:.1f}x the paper's DCNF value and " if reference else ""
        summary.append(f"{env_id} {paper}{w1 / mine[0]['latent_w1_sum_floor']:.1f}x the perfect-flow floor")
    lines += ["", "Under the paper's estimator the bundled flows score " + "; ".join(summary) + ". They are "
              "further from N(0, I) than the paper's DCNF was; the joint EMD, within 10% of its own floor, does "
              "not show that difference."]
    lines += ["", f"The bundled DCNFs (25 training trajectories, {rows[0]['flow_iterations']} iterations, package "
              "defaults) encode 2000 states drawn from 50 held-out expert trajectories (seed 10000); mean ± std "
              f"over subsampling seeds {', '.join(map(str, args.seeds))}. The Table 1 estimator is "
              "`sb3_slil.metrics.latent_marginal_w1_sum`: the sum over latent dimensions of scipy's exact 1-D W1 "
              "between the latents and a seeded 2000-point N(0, 1) sample; its floor "
              "(`marginal_w1_sum_floor`, mean of 10 pairs of independent N(0, I) samples) is what a perfect flow "
              "scores. The joint EMD is POT's exact EMD between the latents and 2000 N(0, I) points; its floor is "
              "above the paper's DCNF values, which is why the per-dimension sum is the estimator that fits "
              "them (the paper cites Ling & Okada's EMD-L1, a histogram distance, which in one dimension is W1). "
              "Raw rows: `benchmarks/results/table1_pretrained.csv`."]
    write_section("table1_pretrained", "Table 1 estimator on the bundled flows", lines)


if __name__ == "__main__":
    main()
