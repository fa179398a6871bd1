"""Your own task, measured (issue 31): SLIL on an env the package ships nothing for, beside its BC term and BC.

Pendulum-v1 is none of the paper's tasks.  Every step below is the README's "Your own task" path, run as a user
runs it, each command in its own process:

1. an expert: ``python -m rl_zoo3.train --algo sac --env Pendulum-v1 -n 10000 --seed SEED`` (SB3's SAC with
   RL-Zoo's tuned settings; RL-Zoo's own budget is 20,000 steps, but its seed-0 expert is as good at 10,000:
   -140.8 against -139.4 over 20 fresh episodes, at half the CPU);
2. ten demonstrations: ``python -m sb3_slil.experts record --expert ZIP --algo sac --unsafe-pickle``;
3. the two ends of the scaled return: ``python -m sb3_slil.experts stats`` (50 expert and 50 random episodes,
   env seeds from 1000 and 1001);
4. a flow: ``python -m sb3_slil.flows train --demonstrations demos.npz`` (the default fit);
5. ``make_learner("slil", ..., demonstrations="demos.npz", flow="flow.zip")`` for 100,000 env steps (slil.yml's
   ``default`` entry); SLIL's ``bc_only`` ablation (``sb3_slil.slil.ABLATIONS``: the same PPO learner, settings,
   demonstrations and env steps without the density reward), built as the ``ablation`` experiment builds it
   (``runner.train.learner_of``: ``make_learner("slil", ..., use_density_reward=False)``); and
   ``make_learner("bc", ...)`` on the same demonstrations;
6. ``evaluate_learner``: 50 fresh episodes from env seed 2000 (no step above used those seeds), deterministic
   actions, the env's own reward, scaled by step 3's returns.

Run from the repository root::

    python benchmarks/own_task.py [--seed 0] [--learner-seeds 0 1 2]
    python benchmarks/own_task.py --report-only     # the RESULTS section again, from the CSV on file

It writes ``results/own_task.csv`` (one row a learner seed; a rerun replaces the rows of the seeds it runs; rows on
file from before ``bc_only`` joined show "—" in its columns) and
the "own_task" section of RESULTS.md.  ``tests/test_own_task.py``'s expensive test calls :func:`run`.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Dict, Sequence

ENV = "Pendulum-v1"
#: the learners of step 5, each a method name as the runner's cells name it (``runner.train.learner_of``)
LEARNERS = ("slil", "bc_only", "bc")
EXPERT_ALGO = "sac"
#: SAC steps of the expert (RL-Zoo's sac.yml: 20,000; 10,000 give as good an expert, see the module docstring)
EXPERT_STEPS = 10_000
N_DEMONSTRATIONS = 10
#: SLIL's env steps: the smallest multiple of 25k at which every learner seed tried by hand (0-3 on a
#: 20,000-step seed-0 expert, 0-2 on the 10,000-step one; references from 20 expert episodes) scored >= 0.9:
#: 0.95-0.98 at 100k (0.83-0.96 at 50k, 0.85-0.97 at 75k)
SLIL_STEPS = 100_000
#: ``experts stats``' defaults: 50 episodes, expert from env seed 1000, random policy from 1001
STATS_EPISODES = 50
EVAL_EPISODES = 50
EVAL_SEED = 2000


def _cpu_children() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _command(args: Sequence[str], cwd: Path, log) -> str:
    """Run ``python -m ...`` in ``cwd``; its stdout; a failure raises with the tail of its stderr."""
    log("$ python -m " + " ".join(args))
    proc = subprocess.run([sys.executable, "-m", *args], cwd=cwd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"`python -m {' '.join(args)}` exited with {proc.returncode}: {proc.stderr[-3000:]}")
    return proc.stdout


def run(workdir, seed: int = 0, learner_seeds: Sequence[int] = (0,), expert_steps: int = EXPERT_STEPS,
        slil_steps: int = SLIL_STEPS, log=print) -> Dict[str, Any]:
    """Steps 1-6 of the module docstring in ``workdir``.

    :param seed: seeds the expert's training and the demonstrations' episodes.
    :param learner_seeds: one learner of each of :data:`LEARNERS` for each, on the same demonstrations (SLIL with
        the flow; ``bc_only`` loads none).
    :return: ``expert`` and ``random`` (``experts stats``' JSON parts), ``demonstrations_return`` (mean return of
        the recorded episodes), ``cpu_s`` (CPU seconds of each shared step: expert, record, stats, flow) and
        ``learners``: per learner seed, ``slil``, ``bc_only`` and ``bc`` (``evaluate_learner``'s result plus
        ``cpu_s``, the CPU seconds of training and evaluating it).
    """
    import torch

    from runner.cells import Cell
    from runner.train import learner_of
    from sb3_slil.baselines import make_learner
    from sb3_slil.experts.demonstrations import read_demonstrations
    from sb3_slil.experts.evaluation import evaluate_learner

    torch.set_num_threads(1)
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    cpu: Dict[str, float] = {}

    def timed(name, args):
        start = _cpu_children()
        out = _command(args, workdir, log)
        cpu[name] = round(_cpu_children() - start, 1)
        return out

    timed("expert", ["rl_zoo3.train", "--algo", EXPERT_ALGO, "--env", ENV, "-n", str(expert_steps),
                     "--seed", str(seed), "-f", "logs"])
    expert = max((workdir / "logs" / EXPERT_ALGO).glob(f"{ENV}_*/{ENV}.zip"), key=lambda p: p.stat().st_mtime)
    expert_args = ["--env", ENV, "--expert", str(expert), "--algo", EXPERT_ALGO, "--unsafe-pickle"]
    timed("record", ["sb3_slil.experts", "record", *expert_args, "--n-episodes", str(N_DEMONSTRATIONS),
                     "--seed", str(seed), "--out", "demos.npz"])
    stats = json.loads(timed("stats", ["sb3_slil.experts", "stats", *expert_args,
                                       "--n-episodes", str(STATS_EPISODES)]))
    timed("flow", ["sb3_slil.flows", "train", "--env", ENV, "--demonstrations", "demos.npz", "--out", "flow.zip",
                   "--no-progress"])
    demonstrations = read_demonstrations(workdir / "demos.npz", ENV)
    reference = (stats["expert"]["mean"], stats["random"]["mean"])
    log(f"expert {reference[0]:.1f}, random {reference[1]:.1f} (experts stats); CPU s {cpu}")

    learners = []
    for learner_seed in learner_seeds:
        row: Dict[str, Any] = {"seed": learner_seed}
        for name in LEARNERS:
            # the runner's mapping of a name to (method, kwargs): "bc_only" is make_learner("slil") with
            # ABLATIONS["bc_only"], exactly as the ablation experiment's cells build it
            method, kwargs = learner_of(Cell.make("own_task", ENV, name, None, learner_seed, slil_steps))
            if name == "slil":
                kwargs["flow"] = str(workdir / "flow.zip")  # bc_only loads no flow (use_density_reward=False)
            start = time.process_time()
            learner = make_learner(method, ENV, demonstrations=str(workdir / "demos.npz"), seed=learner_seed,
                                   device="cpu", **kwargs)
            learner.learn(slil_steps)  # BC trains its n_epochs whatever the steps (it spends no env steps)
            result = evaluate_learner(learner, ENV, EVAL_EPISODES, EVAL_SEED, learner.get_vec_normalize_env(),
                                      reference=reference)
            row[name] = {**result, "cpu_s": round(time.process_time() - start, 1)}
            log(f"{name} seed {learner_seed}: scaled return {result['scaled_return']:.3f} (return "
                f"{result['mean_return']:.1f} ± {result['std_return']:.1f}), CPU {row[name]['cpu_s']} s")
        learners.append(row)
    return {
        "env_id": ENV, "seed": seed, "expert_steps": expert_steps, "slil_steps": slil_steps,
        "expert": stats["expert"], "random": stats["random"],
        "demonstrations_return": float(sum(float(t.rews.sum()) for t in demonstrations) / len(demonstrations)),
        "cpu_s": cpu, "learners": learners,
    }


def _rows(result: Dict[str, Any], package: str) -> list:
    rows = []
    for learner in result["learners"]:
        rows.append({
            "env_id": result["env_id"], "seed": result["seed"], "learner_seed": learner["seed"],
            "expert_steps": result["expert_steps"], "slil_steps": result["slil_steps"],
            "expert_return": round(result["expert"]["mean"], 1), "expert_std": round(result["expert"]["std"], 1),
            "random_return": round(result["random"]["mean"], 1),
            "demonstrations_return": round(result["demonstrations_return"], 1),
            "slil_return": round(learner["slil"]["mean_return"], 1),
            "slil_std": round(learner["slil"]["std_return"], 1),
            "slil_scaled": round(learner["slil"]["scaled_return"], 3),
            "bc_only_return": round(learner["bc_only"]["mean_return"], 1),
            "bc_only_std": round(learner["bc_only"]["std_return"], 1),
            "bc_only_scaled": round(learner["bc_only"]["scaled_return"], 3),
            "bc_return": round(learner["bc"]["mean_return"], 1),
            "bc_scaled": round(learner["bc"]["scaled_return"], 3),
            **{f"cpu_{name}_s": value for name, value in result["cpu_s"].items()},
            "cpu_slil_s": learner["slil"]["cpu_s"], "cpu_bc_only_s": learner["bc_only"]["cpu_s"],
            "cpu_bc_s": learner["bc"]["cpu_s"],
            "package": package,
        })
    return rows


def _table(rows: Sequence[Dict[str, str]]) -> list:
    """The RESULTS table of the CSV's rows (strings, as ``read_rows`` gives them).  A row written before the
    ``bc_only`` learner joined (its columns absent or empty) shows "—" in them."""

    def text(r, key):
        value = r.get(key)
        return "—" if value is None or value == "" else str(value)

    def number(r, key, digits):
        value = text(r, key)
        return value if value == "—" else f"{float(value):.{digits}f}"

    def with_std(r, key):
        mean, std = number(r, f"{key}_return", 1), number(r, f"{key}_std", 1)
        return mean if "—" in (mean, std) else f"{mean} ± {std}"

    def gap(r):
        if "—" in (text(r, "slil_scaled"), text(r, "bc_only_scaled")):
            return "—"
        return f"{float(r['slil_scaled']) - float(r['bc_only_scaled']):+.2f}"

    lines = ["| expert seed | learner seed | expert return | random return | SLIL return | SLIL scaled "
             "| bc_only return | bc_only scaled | SLIL − bc_only | BC return | BC scaled "
             "| CPU s: expert, record, stats, flow | CPU s: SLIL, bc_only, BC | package |",
             "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        lines.append(" | ".join([
            f"| {r['seed']}", text(r, "learner_seed"), with_std(r, "expert"), number(r, "random_return", 1),
            with_std(r, "slil"), number(r, "slil_scaled", 2),
            with_std(r, "bc_only"), number(r, "bc_only_scaled", 2), gap(r),
            number(r, "bc_return", 1), number(r, "bc_scaled", 2),
            f"{r['cpu_expert_s']}, {r['cpu_record_s']}, {r['cpu_stats_s']}, {r['cpu_flow_s']}",
            ", ".join(text(r, f"cpu_{name}_s") for name in LEARNERS), f"`{r['package']}` |"]))
    return lines


def main() -> None:
    from runner.provenance import code_version
    from runner.reporting import RESULTS_DIR, read_rows, write_section
    from sb3_slil.common.atomic import write_text_atomic

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="the expert's training and demonstrations' seed")
    parser.add_argument("--learner-seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--workdir", type=Path, default=None, help="default: a temporary folder")
    parser.add_argument("--report-only", action="store_true",
                        help="run nothing: rewrite the RESULTS section from the rows on file")
    args = parser.parse_args()
    path = RESULTS_DIR / "own_task.csv"
    if not args.report_only:
        os.environ.setdefault("OMP_NUM_THREADS", "1")
        package = code_version()["package"]

        with tempfile.TemporaryDirectory(prefix="own_task-") as tmp:
            os.environ.setdefault("SB3_SLIL_CACHE", str(Path(tmp) / "cache"))
            result = run(args.workdir or tmp, args.seed, args.learner_seeds)

        new = _rows(result, package)
        done = {(str(r["seed"]), str(r["learner_seed"])) for r in new}
        rows = [r for r in read_rows(path) if (r["seed"], r["learner_seed"]) not in done] + new
        buffer = io.StringIO()
        writer = csv.DictWriter(buffer, fieldnames=list(new[0]))
        writer.writeheader()
        writer.writerows(rows)
        write_text_atomic(path, buffer.getvalue())

    lines = _table(read_rows(path))  # as the file holds them: rows of every version, strings
    lines += ["", f"Pendulum-v1 (none of the paper's tasks) through the README's \"Your own task\" path: an SB3 "
              f"SAC expert trained by RL-Zoo ({EXPERT_STEPS:,} steps), {N_DEMONSTRATIONS} demonstrations recorded "
              f"from its zip (`experts record --expert`), a DCNF fitted on them (`flows train --demonstrations`, "
              f"default fit), SLIL (slil.yml's `default` entry) for {SLIL_STEPS:,} env steps with that flow, its "
              f"`bc_only` ablation (`sb3_slil.slil.ABLATIONS`, built as the `ablation` experiment builds it: the "
              f"same PPO learner, settings, seed, demonstrations and {SLIL_STEPS:,} env steps, the BC term alone, "
              f"no density reward and no flow), and `imitation` BC on the same demonstrations. SLIL − bc_only: "
              f"the difference of their scaled returns, same learner seed. Scaled return: expert 1, uniform "
              f"random 0, both from `experts stats` ({STATS_EPISODES} episodes each, env seeds from "
              f"1000/1001); learners: {EVAL_EPISODES} fresh episodes from env seed {EVAL_SEED}, deterministic "
              f"actions. CPU s: user + system time of each step's process (the learners: training and "
              f"evaluation), one thread each. `python -m pytest -m expensive -k own_task -q -s` runs the same "
              f"function for expert seed 0, learner seed 0 and asserts SLIL >= 0.9 (bc_only and BC are reported, "
              f"not asserted). \"—\": a row measured before the `bc_only` learner joined. Raw rows: "
              f"`benchmarks/results/own_task.csv`."]
    write_section("own_task", "Your own task: SLIL, its BC term alone and BC on Pendulum-v1 from a user's expert "
                  "(issue 31)", lines)


if __name__ == "__main__":
    main()
