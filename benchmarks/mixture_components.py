"""How many of a mixture policy's components are in use where an episode starts (issue 29).

The mode-coverage experiment's mixture variants (``slil_mixture``, ``bc_mixture``: ``MixtureMlpPolicy`` with 4
components) cover Reacher4's targets no better than a Gaussian policy.  A mixture can only split the start states
between targets if several components keep weight there with means apart, so this script reads, for each trained
mixture cell, the component weights and means at the start states of that cell's own evaluation episodes:

- ``weights``: the mean weight of each component over those states (sorted, largest first);
- ``active``: components with mean weight above 5%;
- ``spread``: the largest distance between two component means (in action units), mean over the states;
- ``std``: the components' mean standard deviation (state-independent).

SLIL's cells are reopened from their last checkpoint in the sweep's cache (they must have run on this package
version and machine); BC's are fitted again, as the cell does (seconds).

    python benchmarks/mixture_components.py [--task sb3_slil/Reacher4-v0] [--n-demonstrations 25]
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path
from typing import Any, Dict, List

from runner.experiments import mode_coverage as mc

COLUMNS = ("task", "n_demonstrations", "variant", "seed", "states", "weights", "active", "spread", "std",
           "package")


def component_summary(learner, task: str, env_seeds) -> Dict[str, Any]:
    """Weights, means and spreads of ``learner``'s mixture components at the reset states of ``env_seeds``."""
    import gymnasium as gym
    import numpy as np
    import torch as th

    env = gym.make(task)
    observations = np.stack([env.reset(seed=int(s))[0] for s in env_seeds]).astype(np.float32)
    env.close()
    normalizer = learner.get_vec_normalize_env()
    if normalizer is not None:
        observations = normalizer.normalize_obs(observations)
    policy = learner.policy
    with th.no_grad():
        mixture = policy.get_distribution(th.as_tensor(observations, device=policy.device)).distribution
    weights = mixture.mixture_distribution.probs.cpu().numpy()  # [states, K]
    means = mixture.component_distribution.base_dist.loc.cpu().numpy()  # [states, K, action dim]
    std = mixture.component_distribution.base_dist.scale.cpu().numpy()
    gaps = np.linalg.norm(means[:, :, None, :] - means[:, None, :, :], axis=-1)  # [states, K, K]
    mean_weights = np.sort(weights.mean(axis=0))[::-1]
    return {"states": len(env_seeds), "weights": " ".join(f"{w:.2f}" for w in mean_weights),
            "active": int((mean_weights > 0.05).sum()), "spread": round(float(gaps.max(axis=(1, 2)).mean()), 2),
            "std": round(float(std.mean()), 2)}


def rows(task: str, n_demonstrations: int, package: str, workroot: Path) -> List[Dict[str, Any]]:
    from runner.dispatch import cell_workdir

    out = []
    for cell in mc.mixture_cells():
        if cell.task != task or cell.n_demonstrations != n_demonstrations:
            continue
        workdir = cell_workdir(workroot, cell, package)
        if cell.method != "bc" and not (workdir / "run").is_dir():
            print(f"mixture_components.py: {cell.id}: no trained cell in {workdir}; skipped")
            continue
        learner = mc.trained_learner(cell, workdir)
        seeds = mc.evaluation_seeds(cell.seed, int(cell.kwargs.get("eval_episodes", mc.N_EVAL)))
        summary = component_summary(learner, task, seeds)
        out.append({"task": task, "n_demonstrations": n_demonstrations, "variant": mc.cell_variant(cell),
                    "seed": cell.seed, **summary, "package": package})
        print(out[-1], flush=True)
    return out


def main(argv=None) -> int:
    from runner.dispatch import default_workroot
    from runner.provenance import code_version
    from runner.reporting import RESULTS_DIR, write_section

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default=mc.REACHER4)
    parser.add_argument("--n-demonstrations", type=int, default=25)
    args = parser.parse_args(argv)
    package = code_version()["package"]
    found = rows(args.task, args.n_demonstrations, package, default_workroot())
    if not found:
        print("mixture_components.py: no mixture cell of this package has run here; run them first "
              "(python sweep.py mode_coverage --only variant=slil_mixture,bc_mixture ...)")
        return 1
    with open(RESULTS_DIR / "mixture_components.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, COLUMNS)
        writer.writeheader()
        writer.writerows(found)
    lines = ["| task | demos | variant | seed | mean weights at the start states | components > 5% | "
             "largest gap between means | component std |", "|---|---:|---|---:|---|---:|---:|---:|"]
    lines += [f"| {r['task']} | {r['n_demonstrations']} | {r['variant']} | {r['seed']} | {r['weights']} | "
              f"{r['active']} | {r['spread']} | {r['std']} |" for r in found]
    lines += ["", f"Package `{package}`. At the start states of each cell's own {found[0]['states']} evaluation "
              "episodes: each component's mean weight (largest first), how many keep more than 5%, the largest "
              "distance between two component means (action units, mean over the states) and the components' "
              "std. Raw rows: `benchmarks/results/mixture_components.csv`."]
    write_section("mixture_components", "Mixture policies: how many components are in use (issue 29)", lines)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
