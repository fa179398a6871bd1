"""``first_result``: SLIL against BC on Walker2d-v4 and Hopper-v4 (SLIL issue, item 5), on the runner.

SLIL cells: ``hyperparams/slil.yml`` (VecNormalize as RL-Zoo applies it), the 25 bundled demonstrations and the
pretrained flow, 1M env steps, evaluated every 50k steps on 10 episodes.  BC cells: ``imitation``'s BC on the
same demonstrations (70/30 train/validation split, as in the paper; the epoch with the lowest validation loss),
SLIL's default network, evaluated once.  Rows made before the runner existed (columns ``env_id``/``algo``, no
``cell_id``, evaluated on env seeds ``100 + seed``) stay in ``results/first_result.csv`` and in the report.

    python benchmarks/sweep.py first_result [--workers 2]
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Dict, List

from runner.cells import Cell
from runner.experiments import Experiment

TASKS, SEEDS, TIMESTEPS = ("Walker2d-v4", "Hopper-v4"), (0, 1, 2), 1_000_000
EVAL_EVERY, N_EVAL, BC_EPOCHS = 50_000, 10, 50


def grid() -> List[Cell]:
    # bc_only (SLIL's own BC term alone, same budget) shows what of SLIL's lead over BC its density reward earns
    return [Cell.make("first_result", task, method, None, seed, 0 if method == "bc" else TIMESTEPS)
            for task in TASKS for seed in SEEDS for method in ("bc", "slil", "bc_only")]


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.train import train_bc_cell, train_learner_cell

    if cell.method == "bc":
        return [train_bc_cell(cell, N_EVAL, BC_EPOCHS)]
    return train_learner_cell(cell, workdir, EVAL_EVERY, N_EVAL)


ALGO_LABELS = {"slil": "SLIL", "bc_only": "SLIL's BC term only", "bc": "BC"}


def _normalized(rows: List[Dict[str, str]]) -> List[Dict[str, str]]:
    """Old rows (``env_id``, ``algo``) and runner rows (``task``, ``method``) in one shape."""
    out = []
    for r in rows:
        if r.get("cell_id"):
            out.append({**r, "env_id": r["task"], "algo": ALGO_LABELS.get(r["method"], r["method"])})
        else:
            out.append(dict(r))
    return out


def report(rows: List[Dict[str, str]], results_dir: Path, tail_evals: int = 5) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from runner.provenance import code_version
    from runner.reporting import mean_std, write_section
    from sb3_slil.experts import expert_stats

    rows = _normalized(rows)
    envs = sorted({r["env_id"] for r in rows})
    if not envs:
        return
    fig, axes = plt.subplots(1, len(envs), figsize=(5 * len(envs), 3.8), squeeze=False)
    lines = ["![scaled return](first_result.png)", "",
             "| task | algo | seeds | env steps reached, per seed | scaled return (mean of each seed's last "
             f"{tail_evals} evaluations; mean ± std over seeds) | mean episode length there | "
             "expert episode length |",
             "|---|---|---:|---:|---:|---:|---:|"]
    for ax, env_id in zip(axes[0], envs, strict=True):
        expert_length = expert_stats(env_id)["expert"]["mean_length"]
        # SLIL's runs apart by the package version that made them, named by the first commit it ran at; BC's
        # (independent of SLIL's code) apart only by whether the runner made them (other evaluation seeds)
        groups = []
        for algo in ALGO_LABELS.values():
            by_key: dict = {}
            for r in rows:
                if r["env_id"] == env_id and r["algo"] == algo:
                    key = r.get("package") if algo != "BC" else bool(r.get("cell_id"))
                    by_key.setdefault(key, []).append(r)
            for key, subset in by_key.items():
                if len(by_key) == 1:
                    label = algo
                elif algo != "BC":
                    label = f"{algo} @{subset[0]['code']}" + (" (this package)" if key == code_version()["package"]
                                                            else "")
                else:
                    label = "BC" if key else "BC (before the runner)"
                groups.append((algo, label, subset))
        for color, (algo, label, subset) in enumerate(groups):
            if algo != "BC":
                steps = sorted({int(r["env_steps"]) for r in subset})
                curves = np.array([[np.mean([float(r["scaled_return"]) for r in subset
                                             if int(r["env_steps"]) == s and int(r["seed"]) == seed] or [np.nan])
                                    for s in steps] for seed in sorted({int(r["seed"]) for r in subset})])
                ax.plot(steps, np.nanmean(curves, 0), color=f"C{2 * color}", label=f"{label} (mean, min-max)")
                ax.fill_between(steps, np.nanmin(curves, 0), np.nanmax(curves, 0), color=f"C{2 * color}",
                                alpha=0.2)
            else:
                scores = [float(r["scaled_return"]) for r in subset]
                ax.axhline(np.mean(scores), color=f"C{2 * color + 1}", ls="--", label=f"{label} (mean, min-max)")
                ax.axhspan(min(scores), max(scores), color=f"C{2 * color + 1}", alpha=0.15)
        ax.axhline(1.0, color="k", lw=0.5)
        ax.set(title=env_id, xlabel="env steps", ylabel="scaled return (expert 1)")
        ax.legend(loc="lower right")
        for algo, label, subset in groups:
            by_seed: dict = {}
            for r in sorted(subset, key=lambda r: int(r["seed"])):
                by_seed.setdefault(int(r["seed"]), []).append(r)
            # each seed's last `tail_evals` evaluations (SLIL: the last 250k steps; a single row for BC)
            tail = [sorted(rows_, key=lambda r: int(r["env_steps"]))[-tail_evals:] for rows_ in by_seed.values()]
            scores = [np.mean([float(r["scaled_return"]) for r in t]) for t in tail]
            lengths = [np.mean([float(r["mean_length"]) for r in t]) for t in tail]
            reached = ", ".join(f"{int(t[-1]['env_steps']):,}" for t in tail) if algo != "BC" else "–"
            lines.append(f"| {env_id} | {label} | {', '.join(map(str, by_seed))} | {reached} | "
                         f"{mean_std(scores)} | {np.mean(lengths):.0f} | "
                         f"{expert_length:.0f} |")
    fig.tight_layout()
    fig.savefig(Path(results_dir) / "first_result.png", dpi=120)
    lines += ["", "The rows come from `python benchmarks/sweep.py first_result` (resumable; `--report-only` "
              "redraws this section from them); rows made earlier by `python benchmarks/first_result.py` (before "
              "the runner; evaluated on env seeds 100 + seed) are kept and shown. Scaled return: expert 1, "
              "uniform random 0 (bundled expert statistics). SLIL: `hyperparams/slil.yml`, 25 bundled "
              "demonstrations, pretrained flow; SLIL's BC term only: the same learner without the density reward "
              "(`bc_only`, same budget and expert samples per iteration); BC: `imitation` BC, same network, "
              "70/30 split, best validation epoch. Raw rows: "
              "`benchmarks/results/first_result.csv`; its `code` column is the commit each row was made with and "
              "`package` the git tree of sb3_slil/ then (runs are keyed by it: another package version starts its "
              "runs afresh): " + ", ".join(f"`{package}` ({n} rows)" for package, n in Counter(
                  r.get("package") or "unknown" for r in rows).items()) + "."]
    write_section("first_result", "First result: SLIL against BC (SLIL issue)", lines,
                  path=Path(results_dir) / "RESULTS.md")


def check_override(key, value) -> None:
    from runner.train import check_slil_override

    check_slil_override(key, value)


EXPERIMENTS = [Experiment("first_result", grid, run, report, check_override, seconds_per_step=2e-3,
                          description="SLIL against BC on Walker2d-v4 and Hopper-v4, 3 seeds, 1M steps")]
