"""``mode_coverage``: which of the expert's modes each method keeps (issue 29; the paper's Fig. 1, 7 and 8).

sb3_slil/Reacher2-v0, sb3_slil/Reacher4-v0 and sb3_slil/HalfCheetah2-v0 × ``slil``, ``bc``, ``gail``, ``dril``,
``kde``, ``pwil_ppo``, ``gpril`` × 25 demonstrations (and 4 on Reacher4, whose first 4 bundled demonstrations hold
no episode of target 2) × seeds 0-2, each at its task's ``hyperparams/slil.yml`` budget (``n_timesteps``: 200k
on Reacher, 1M on HalfCheetah2); BC as the comparison trains it (``imitation`` BC, 70/30 split, 50 epochs).
Learners train through the runner's cell functions (:func:`runner.train.train_learner_cell`, checkpointing and
resumable; a short deterministic curve of ``CURVE_EVAL`` episodes on the way), then the last checkpoint is
played for ``N_EVAL`` episodes on env seeds no training used, true reward, twice: deterministic actions, and the
policy as trained (stochastic actions, what the paper's state-distribution plots show).

Per cell and evaluation mode a row holds the scaled return, the mode frequencies (``info["mode"]`` at an
episode's end: Reacher the target the fingertip ends nearest, HalfCheetah2 the sign of its mean x-velocity), for
Reacher also the frequencies of episodes ending within 5 cm of a target, their total variation from the expert's
and from the cell's N demonstrations', and the exact EMD (:func:`sb3_slil.metrics.mode_emd`) between the states
the learner visited and the expert's, on the coordinates that tell the modes apart (Reacher's fingertip (x, y),
HalfCheetah2's x-velocity; :func:`sb3_slil.metrics.mode_coordinates`), and the episode-end coordinates the
figures draw.  The expert is measured the same way in ``expert`` cells (one per task and seed), whose rows also
carry the EMD's floor (two independent expert samples) and ceiling (a uniform random policy).

The reference every learner (and the expert's own rows) is compared with is the bundled expert, deterministic as
it records demonstrations, played on ``N_EVAL`` *other* evaluation env seeds of the cell's seed (the reference
sample): a learner's EMD is then between two independent samples, like the floor.

After the baselines come two groups of named variants (``--only variant=NAME``): the mixture policy
(:data:`MIXTURE_VARIANTS`) and, on Reacher, each term of SLIL alone and DRIL without its BC term
(:data:`TERM_VARIANTS`), which say what moves the modes.

    python benchmarks/sweep.py mode_coverage [--workers 2] [--only task=sb3_slil/Reacher4-v0]
    python benchmarks/sweep.py mode_coverage --only task=sb3_slil/Reacher2-v0 --only variant=slil_bc_only
    python benchmarks/sweep.py mode_coverage --report-only
"""

from __future__ import annotations

import functools
import json
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

from runner.cells import Cell
from runner.experiments import Experiment
from sb3_slil.baselines.registry import METHODS as REGISTRY

REACHER2, REACHER4, CHEETAH2 = "sb3_slil/Reacher2-v0", "sb3_slil/Reacher4-v0", "sb3_slil/HalfCheetah2-v0"
TASKS = (REACHER4, REACHER2, CHEETAH2)
METHODS = ("slil", "bc", "gail", "dril", "kde", "pwil_ppo", "gpril")
#: demonstrations per task: 25 everywhere, and 4 on Reacher4 (no episode of target 2 among them)
DEMONSTRATIONS = {REACHER4: (25, 4), REACHER2: (25,), CHEETAH2: (25,)}
SEEDS = (0, 1, 2)
#: the method name of the expert's own cells
EXPERT = "expert"
#: evaluation episodes of each mode at the end (``--set eval_episodes=N`` changes it, for a tiny check)
N_EVAL = 50
#: the two evaluations of every learner: deterministic actions, and the policy as trained
EVALUATIONS = ("deterministic", "stochastic")
#: deterministic episodes of each learning-curve point (every ``EVAL_EVERY`` env steps, where a cell checkpoints)
CURVE_EVAL = 10
EVAL_EVERY = {REACHER4: 50_000, REACHER2: 50_000, CHEETAH2: 100_000}
BC_EPOCHS = 50
#: the reference expert sample plays evaluation env seeds this far into the cell seed's block (the learner's
#: evaluation takes the first ``N_EVAL``), so the two samples share no episode start
REFERENCE_OFFSET = 500
#: HalfCheetah2 rows keep this many visited x-velocities (a seeded subsample) for Fig. 7; Reacher rows keep the
#: episodes' final fingertip positions only
VISITED_SAMPLE = 500
#: runner-level overrides this experiment reads itself (they are not learner arguments)
RUNNER_KEYS = ("eval_episodes",)

#: Mixture-policy variants (issue 29, "a policy that can keep the modes"): name -> (method, overrides), 24 cells
#: at the end of the grid, after every baseline's (``sb3_slil.slil.mixture.MixtureMlpPolicy``).  A variant is its
#: base method's cell with these overrides (SLIL's builder pops ``policy``; BC's cell passes its overrides to
#: ``make_learner("bc")``), so it trains and reopens through the same code; the report names it by
#: :func:`variant_of`.
MIXTURE_VARIANTS = {
    "slil_mixture": ("slil", {"policy": "MixtureMlpPolicy", "policy_kwargs": {"n_components": 4}}),
    "bc_mixture": ("bc", {"policy": "MixtureMlpPolicy", "policy_kwargs": {"n_components": 4}}),
}
#: Which term moves the modes (issue 29: "which term — BC or the density reward — moves the modes"): SLIL with
#: one of its two terms off (``sb3_slil.slil.slil.ABLATIONS``: same learner, network and BC samples) and DRIL
#: without its BC term (its ensemble-variance reward alone), 18 cells after the mixtures' on the two Reacher
#: tasks at 25 demonstrations, where a 200k cell is about 3 CPU-minutes; HalfCheetah2 is left out for cost.
TERM_VARIANTS = {
    "slil_bc_only": ("slil", {"use_density_reward": False}),
    "slil_density_only": ("slil", {"bc_coef": 0.0}),
    "dril_no_bc": ("dril", {"bc_coef": 0.0}),
}
TERM_TASKS, TERM_DEMONSTRATIONS = (REACHER2, REACHER4), (25,)
#: every named variant: name -> (method, overrides)
VARIANTS = {**MIXTURE_VARIANTS, **TERM_VARIANTS}


@functools.lru_cache(maxsize=None)
def timesteps(task: str) -> int:
    """The task's budget: ``n_timesteps`` of its ``hyperparams/slil.yml`` entry (Reacher 200k, HalfCheetah2 1M)."""
    from sb3_slil.common.zoo_config import slil_config

    return int(slil_config(task).n_timesteps)


@functools.lru_cache(maxsize=None)
def horizon(task: str) -> int:
    import gymnasium as gym

    return int(gym.spec(task).max_episode_steps)


#: GAIL's default ``demo_batch_size`` (512) needs that many expert transitions; 4 Reacher demonstrations hold
#: 200, so a GAIL cell with fewer gets the largest power of two they hold (128 for 4 x 50 steps)
GAIL_DEMO_BATCH = 512


def _method_overrides(task: str, method: str, n_demos: int, overrides=None):
    transitions = n_demos * horizon(task)
    if method != "gail" or transitions >= GAIL_DEMO_BATCH or "demo_batch_size" in (overrides or {}):
        return overrides
    return {**(overrides or {}), "demo_batch_size": 2 ** (transitions.bit_length() - 1)}


def _learner_cells(tasks, methods, overrides=None, demonstrations=None) -> List[Cell]:
    return [Cell.make("mode_coverage", task, method, n_demos, seed, 0 if method == "bc" else timesteps(task),
                      _method_overrides(task, method, n_demos, overrides))
            for seed in SEEDS for task in tasks for n_demos in (demonstrations or DEMONSTRATIONS[task])
            for method in methods]


def mixture_cells() -> List[Cell]:
    """The cells of :data:`MIXTURE_VARIANTS`."""
    return [cell for base, overrides in MIXTURE_VARIANTS.values()
            for cell in _learner_cells(TASKS, [base], overrides)]


def term_cells() -> List[Cell]:
    """The cells of :data:`TERM_VARIANTS` (Reacher2 and Reacher4, 25 demonstrations)."""
    return [cell for base, overrides in TERM_VARIANTS.values()
            for cell in _learner_cells(TERM_TASKS, [base], overrides, demonstrations=TERM_DEMONSTRATIONS)]


def grid() -> List[Cell]:
    """The expert's cells first (cheap: they measure the reference), then Reacher's cells one seed of every
    method before the next seed, then HalfCheetah2's (1M env steps each), so a sweep cut short has the Reacher4
    figure first."""
    experts = [Cell.make("mode_coverage", task, EXPERT, None, seed, 0) for seed in SEEDS for task in TASKS]
    cells = experts + _learner_cells([REACHER4, REACHER2], METHODS) + _learner_cells([CHEETAH2], METHODS)
    return cells + mixture_cells() + term_cells()


#: CPU time of an env step relative to PPO's in a cell (the registry's ``cost``), for --dry-run
COST = {name: method.cost for name, method in REGISTRY.items()}
#: an evaluation step (one forward pass and one env step) against a PPO training step, for --dry-run
EVAL_STEP_COST = 0.5


def budget(cell: Cell) -> float:
    """A cell's work for ``--dry-run`` in PPO env steps: training (BC's one fit counted as 100k, as in the
    comparison) plus its evaluation episodes (the two final ones, the expert's reference sample and the curve;
    the expert's cell: its two modes, the reference and the random policy)."""
    episodes = 4 * N_EVAL if cell.method == EXPERT else 3 * N_EVAL
    if cell.method not in (EXPERT, "bc"):
        episodes += CURVE_EVAL * -(-cell.timesteps // EVAL_EVERY[cell.task])
    evaluation = EVAL_STEP_COST * episodes * horizon(cell.task)
    if cell.method == EXPERT:
        return evaluation
    return evaluation + (100_000.0 if cell.method == "bc" else cell.timesteps * COST.get(cell.method, 1.0))


def check_override(key, value) -> None:
    """Overrides are a method's hyperparameters (each method checks its own when its cell is built), except
    ``eval_episodes``, the final evaluations' episodes; the cell's own fields are refused."""
    if key in ("seed", "device", "env", "demonstrations", "n_demonstrations"):
        raise ValueError(f"{key!r} is set by the cell itself, not by --set")
    if key == "eval_episodes" and (isinstance(value, bool) or not isinstance(value, int) or value < 2):
        raise ValueError(f"eval_episodes must be a whole number of at least 2, got {value!r}")


# --- playing episodes ----------------------------------------------------------------------------------------


def play(policy, task: str, env_seeds: Sequence[int], deterministic: bool, normalizer=None) -> Dict[str, Any]:
    """Play one episode per env seed (``env.reset(seed=s)``), true reward, as ``evaluate_learner`` does, and keep
    what the mode measures read: returns, lengths, each episode's last ``info["mode"]`` and last observation, and
    the mode coordinates of every state visited (reset state included).  Stochastic actions are drawn from torch's
    generator, seeded from the first env seed, so a rerun plays the same episodes.

    :param normalizer: the ``VecNormalize`` the policy was trained behind (applied, never updated), or None.
    """
    import gymnasium as gym
    import numpy as np
    import torch

    from sb3_slil.metrics import mode_coordinates

    torch.manual_seed(int(env_seeds[0]))
    was_training = getattr(normalizer, "training", None)
    if normalizer is not None:
        normalizer.training = False
    env = gym.make(task)
    returns, lengths, modes, finals, visited = [], [], [], [], []
    try:
        for env_seed in env_seeds:
            obs, _ = env.reset(seed=int(env_seed))
            states, total, length, done, info, state = [obs], 0.0, 0, False, {}, None
            while not done:
                model_obs = obs[None] if normalizer is None else normalizer.normalize_obs(obs[None])
                action, state = policy.predict(model_obs, state=state, episode_start=np.array([length == 0]),
                                               deterministic=deterministic)
                obs, reward, terminated, truncated, info = env.step(action[0])
                states.append(obs)
                total, length, done = total + float(reward), length + 1, terminated or truncated
            returns.append(total)
            lengths.append(length)
            modes.append(int(info.get("mode", -1)))
            finals.append(obs)
            visited.append(mode_coordinates(task, np.asarray(states)))
    finally:
        env.close()
        if normalizer is not None:
            normalizer.training = was_training
    return {"returns": np.asarray(returns), "lengths": np.asarray(lengths), "final_modes": modes,
            "final_observations": np.asarray(finals), "visited": np.concatenate(visited)}


def evaluation_seeds(seed: int, n_eval: int) -> List[int]:
    """The learner's evaluation env seeds (:func:`runner.seeds.evaluation_env_seeds`)."""
    from runner.seeds import evaluation_env_seeds

    return evaluation_env_seeds(seed, n_eval)


def reference_seeds(seed: int, n_eval: int) -> List[int]:
    """Env seeds of the expert's reference sample: evaluation seeds of the same cell seed that the learner's
    evaluation does not play."""
    from runner.seeds import evaluation_env_seeds

    if n_eval > REFERENCE_OFFSET:
        raise ValueError(f"at most {REFERENCE_OFFSET} evaluation episodes, got {n_eval}")
    return evaluation_env_seeds(seed, REFERENCE_OFFSET + n_eval)[REFERENCE_OFFSET:]


def play_expert(task: str, env_seeds: Sequence[int], deterministic: bool = True) -> Dict[str, Any]:
    """The bundled expert (its mode draws seeded from the first env seed) over ``env_seeds``."""
    from sb3_slil.experts import load_expert

    return play(load_expert(task, seed=int(env_seeds[0])), task, env_seeds, deterministic)


def _summary(task: str, played: Dict[str, Any]) -> Dict[str, Any]:
    from sb3_slil.metrics import episode_mode_summary

    return episode_mode_summary(task, played["final_modes"], played["final_observations"])


def demonstration_summary(task: str, n_demonstrations: int) -> Dict[str, Any]:
    """Mode coverage of the first N bundled demonstrations (those a cell with N is given), measured as a
    learner's episodes are: their last ``info["mode"]`` and last observation."""
    import numpy as np

    from sb3_slil.experts import load_demonstrations
    from sb3_slil.metrics import episode_mode_summary

    trajectories = load_demonstrations(task)[:n_demonstrations]
    return episode_mode_summary(task, [int(t.infos[-1]["mode"]) for t in trajectories],
                                np.stack([t.obs[-1] for t in trajectories]))


def _rounded(values, digits: int) -> str:
    import numpy as np

    return json.dumps(np.round(np.asarray(values, dtype=np.float64), digits).tolist())


def evaluation_row(task: str, evaluation: str, played: Dict[str, Any], env_seeds: Sequence[int],
                   reference: Dict[str, Any], demonstrations: Optional[Dict[str, Any]],
                   env_steps: int, seed: int) -> Dict[str, Any]:
    """One row of a cell's evaluation: returns, modes, their total variation from the reference expert's and
    the demonstrations', the mode-coordinate EMD to the reference, and the coordinates the figures draw."""
    import numpy as np

    from sb3_slil.experts import expert_stats
    from sb3_slil.metrics import EMD_POINTS, mode_emd, scaled_return, total_variation

    stats = expert_stats(task)
    summary, expert = _summary(task, played), reference["summary"]
    returns = played["returns"]
    row: Dict[str, Any] = {
        "evaluation": evaluation, "env_steps": int(env_steps), "mean_return": round(float(returns.mean()), 6),
        "std_return": round(float(returns.std()), 6),
        "scaled_return": round(float(scaled_return(returns.mean(), stats["expert"]["mean"],
                                                   stats["random"]["mean"])), 6),
        "mean_length": float(played["lengths"].mean()), "eval_episodes": len(env_seeds),
        "eval_seeds": f"{env_seeds[0]}-{env_seeds[-1]}",
        "reference_seeds": f"{reference['seeds'][0]}-{reference['seeds'][-1]}",
    }
    for prefix, key in (("", "mode_frequencies"), ("near_", "near_mode_frequencies")):
        if key not in summary:
            continue
        row[key] = _rounded(summary[key], 4)
        row[f"{prefix}tv_expert"] = round(total_variation(summary[key], expert[key]), 4)
        if demonstrations is not None:
            row[f"{prefix}tv_demonstrations"] = round(total_variation(summary[key], demonstrations[key]), 4)
    for key in ("near_target", "final_distance"):
        if key in summary:
            row[key] = round(summary[key], 6)
    row["emd_to_expert"] = round(mode_emd(played["visited"], reference["played"]["visited"], seed=seed), 6)
    row["emd_points"] = min(len(played["visited"]), len(reference["played"]["visited"]), EMD_POINTS)
    from sb3_slil.metrics import mode_coordinates

    finals = mode_coordinates(task, played["final_observations"])
    if task.startswith("sb3_slil/Reacher"):
        row["final_coordinates"] = _rounded(finals, 4)  # the episodes' final fingertip (x, y), Fig. 1
    else:
        # HalfCheetah2 (Fig. 7): each episode's mean x-velocity, and a seeded subsample of the visited ones
        per_episode = np.array_split(played["visited"][:, 0], np.cumsum(played["lengths"] + 1)[:-1])
        row["final_coordinates"] = _rounded([chunk.mean() for chunk in per_episode], 3)
        rng = np.random.default_rng(seed)
        visited = played["visited"][:, 0]
        keep = rng.choice(len(visited), min(VISITED_SAMPLE, len(visited)), replace=False)
        row["visited_sample"] = _rounded(np.sort(visited[keep]), 2)
    return row


def expert_reference(task: str, seed: int, n_eval: int) -> Dict[str, Any]:
    """The reference sample: the deterministic expert on :func:`reference_seeds`, and its mode summary."""
    seeds = reference_seeds(seed, n_eval)
    played = play_expert(task, seeds, deterministic=True)
    return {"seeds": seeds, "played": played, "summary": _summary(task, played)}


def expert_rows(task: str, seed: int, n_eval: int) -> List[Dict[str, Any]]:
    """The expert measured as a learner is (both modes, same env seeds, same reference), and the EMD's floor
    (the deterministic expert's EMD to the reference: two independent expert samples) and ceiling (a uniform
    random policy on the same env seeds against the reference) in each row."""
    import gymnasium as gym

    from sb3_slil.experts.evaluation import RandomPolicy
    from sb3_slil.metrics import emd_references

    seeds, reference = evaluation_seeds(seed, n_eval), expert_reference(task, seed, n_eval)
    played = {evaluation: play_expert(task, seeds, deterministic=evaluation == "deterministic")
              for evaluation in EVALUATIONS}
    env = gym.make(task)
    random = play(RandomPolicy(env.action_space, seeds[0]), task, seeds, deterministic=False)
    env.close()
    references = emd_references(reference["played"]["visited"], played["deterministic"]["visited"],
                                random["visited"], seed=seed)
    return [{**evaluation_row(task, evaluation, played[evaluation], seeds, reference, None, 0, seed),
             **{key: round(value, 6) for key, value in references.items()}} for evaluation in EVALUATIONS]


def _learner_cell(cell: Cell) -> Cell:
    """The learner's cell: ``cell`` without the keys this experiment reads itself."""
    kwargs = {k: v for k, v in cell.kwargs.items() if k not in RUNNER_KEYS}
    return Cell.make(cell.experiment, cell.task, cell.method, cell.n_demonstrations, cell.seed, cell.timesteps,
                     kwargs)


def trained_learner(cell: Cell, workdir: Path):
    """A learner cell's trained learner: reopened from its last checkpoint in ``workdir``, or for BC (which a cell
    does not save: its fit takes seconds) fitted again as ``runner.train.train_bc_cell`` fits it."""
    from runner.train import last_checkpoint, reopen_learner

    learner_cell = _learner_cell(cell)
    if cell.method == "bc":
        from sb3_slil.baselines import make_learner

        return make_learner("bc", cell.task, n_demonstrations=cell.n_demonstrations, seed=cell.seed, device="cpu",
                            **{"n_epochs": BC_EPOCHS, **learner_cell.kwargs}).learn(0)
    return reopen_learner(learner_cell, last_checkpoint(workdir), replay_buffer=False)


def run(cell: Cell, workdir: Path) -> List[Dict]:
    """Train (through the runner's cell functions) and evaluate one cell; an ``expert`` cell measures the
    expert.  Rows: the learning curve (``evaluation`` "curve"), then one row per evaluation mode."""
    from runner.train import train_learner_cell

    n_eval = int(cell.kwargs.get("eval_episodes", N_EVAL))
    if cell.method == EXPERT:
        return expert_rows(cell.task, cell.seed, n_eval)
    curve = [] if cell.method == "bc" else train_learner_cell(_learner_cell(cell), workdir, EVAL_EVERY[cell.task],
                                                              min(CURVE_EVAL, n_eval))
    learner = trained_learner(cell, workdir)
    seeds = evaluation_seeds(cell.seed, n_eval)
    reference = expert_reference(cell.task, cell.seed, n_eval)
    demonstrations = demonstration_summary(cell.task, cell.n_demonstrations)
    normalizer = learner.get_vec_normalize_env()
    rows = [{**row, "evaluation": "curve"} for row in curve]
    for evaluation in EVALUATIONS:
        played = play(learner, cell.task, seeds, evaluation == "deterministic", normalizer)
        rows.append(evaluation_row(cell.task, evaluation, played, seeds, reference, demonstrations,
                                   int(learner.num_timesteps), cell.seed))
    env = learner.get_env() if hasattr(learner, "get_env") else getattr(learner, "env", None)
    if env is not None:
        env.close()
    return rows


# --- report --------------------------------------------------------------------------------------------------


def cell_variant(cell: Cell) -> str:
    """:func:`variant_of` for a cell (``--only variant=slil_mixture``)."""
    return variant_of({"method": cell.method, "overrides": json.dumps(cell.kwargs)})


def variant_of(row: Dict[str, str]) -> str:
    """The name a row's cell is reported under: its method, or the :data:`VARIANTS` name whose method and
    overrides it has."""
    overrides = json.loads(row.get("overrides") or "{}")
    for name, (base, extra) in VARIANTS.items():
        if row["method"] == base and all(overrides.get(k) == v for k, v in extra.items()):
            return name
    return row["method"]


#: the report's order of names
ORDER = (EXPERT, *METHODS, *VARIANTS)


#: the names' colours, in :data:`ORDER` after the expert's black: matplotlib's 10, then dark ones far from them
#: (reusing C0, C1, ... past 10 names drew slil_density_only in slil's orange and dril_no_bc in bc's green)
PALETTE = tuple(f"C{i}" for i in range(10)) + ("navy", "olive", "maroon", "teal", "indigo", "sienna")


def plot_style(name: str) -> Dict[str, str]:
    """A name's colour, marker and line style in every figure: fixed by its place in :data:`ORDER` (not by which
    names a panel has); past matplotlib's 10 colours the colour comes from the rest of :data:`PALETTE` and the
    marker and line style change too, so no two names look alike."""
    if name == EXPERT:
        return {"color": "black", "marker": "o", "linestyle": "-"}
    i = (ORDER.index(name) if name in ORDER else len(ORDER)) - 1
    return {"color": PALETTE[i % len(PALETTE)], "marker": "os^D"[i // 10 % 4],
            "linestyle": ("-", "--", ":", "-.")[i // 10 % 4]}


def _newest(rows: List[Dict[str, str]]) -> List[Dict[str, str]]:
    """The evaluation rows (not the curves) of each (task, demonstrations, variant) at its newest package
    version: seeds of different code are not averaged together."""
    rows = [r for r in rows if r.get("evaluation") in EVALUATIONS]
    newest: Dict[tuple, tuple] = {}
    for r in rows:
        key = (r["task"], r["n_demonstrations"], variant_of(r))
        if key not in newest or r["date"] > newest[key][0]:
            newest[key] = (r["date"], r["package"])
    return [r for r in rows if r["package"] == newest[(r["task"], r["n_demonstrations"], variant_of(r))][1]]


def _floats(text: str):
    import numpy as np

    return np.asarray(json.loads(text), dtype=np.float64) if text else None


def _key(r: Dict[str, str]) -> tuple:
    order = {name: i for i, name in enumerate(ORDER)}
    return (TASKS.index(r["task"]) if r["task"] in TASKS else 9, -int(r["n_demonstrations"] or 99),
            order.get(variant_of(r), 99), EVALUATIONS.index(r["evaluation"]), int(r["seed"]))


def _references(rows: List[Dict[str, str]], task: str) -> Dict[str, float]:
    """Mean over the expert's cells of a task of the EMD's floor and ceiling."""
    import numpy as np

    experts = [r for r in rows if r["task"] == task and r["method"] == EXPERT and r.get("emd_floor")]
    return {key: float(np.mean([float(r[key]) for r in experts])) if experts else float("nan")
            for key in ("emd_floor", "emd_ceiling")}


def _demos_label(n: str) -> str:
    return "expert" if not n else f"{n} demos"


#: Fig. 1's kernel: an isotropic Gaussian of this std (m), the same in every panel.  Not scipy's gaussian_kde,
#: whose kernel is a factor of the points' covariance: a deterministic policy's end points in one tight cluster,
#: or on Reacher2's diagonal between its two targets, make that kernel thinner than a grid cell, and the panel
#: showed no density at all (session 26).  0.02 m is about what gaussian_kde(bw_method=0.2) gave Reacher4's
#: panels, whose end points spread about 0.1 m.
KDE_STD_M = 0.02


def end_point_density(points, extent: float, bins: int, std: float = KDE_STD_M):
    """Density of 2-D ``points`` on a ``bins`` × ``bins`` grid over [-extent, extent]²: a histogram smoothed by an
    isotropic Gaussian of ``std`` (same units as the points), normalized to sum 1 over the grid (all zeros when
    no point lies inside).  Returns (cell centres, density indexed [y, x]) for ``contourf``."""
    import numpy as np
    from scipy.ndimage import gaussian_filter

    edges = np.linspace(-extent, extent, bins + 1)
    counts, _, _ = np.histogram2d(points[:, 1], points[:, 0], bins=(edges, edges))  # rows y, columns x
    density = gaussian_filter(counts, sigma=std / (edges[1] - edges[0]), mode="constant")
    total = density.sum()
    return (edges[:-1] + edges[1:]) / 2, density / total if total > 0 else density


def plot_reacher(rows: List[Dict[str, str]], path: Path) -> bool:
    """Fig. 1: one row of panels per (Reacher task, demonstrations, evaluation mode), one panel per method plus
    the expert: a KDE of the episodes' final fingertip positions (all seeds), the targets marked, the mode
    frequencies (mean over seeds) printed.  False when there is nothing to draw."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from sb3_slil.metrics import reacher_targets

    rows = [r for r in rows if r["task"].startswith("sb3_slil/Reacher") and r.get("final_coordinates")]
    if not rows:
        return False
    panels: Dict[tuple, Dict[str, List[Dict[str, str]]]] = {}
    for r in sorted(rows, key=_key):
        if r["method"] == EXPERT:
            continue
        panels.setdefault((r["task"], r["n_demonstrations"], r["evaluation"]), {})
    names = [n for n in ORDER if any(variant_of(r) == n for r in rows)]
    lines = sorted(panels, key=lambda k: (TASKS.index(k[0]), -int(k[1]), EVALUATIONS.index(k[2]))) or sorted(
        {(r["task"], "", r["evaluation"]) for r in rows})
    fig, axes = plt.subplots(len(lines), len(names), figsize=(2.3 * len(names), 2.5 * len(lines)), squeeze=False)
    extent, grid_n = 0.23, 80
    for i, (task, n_demos, evaluation) in enumerate(lines):
        targets = reacher_targets(task)
        for j, name in enumerate(names):
            ax = axes[i][j]
            # the expert's panel is the same in every line of its task and mode
            group = [r for r in rows if r["task"] == task and r["evaluation"] == evaluation
                     and variant_of(r) == name and (name == EXPERT or r["n_demonstrations"] == n_demos)]
            ax.set_xlim(-extent, extent)
            ax.set_ylim(-extent, extent)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            if group:
                points = np.concatenate([_floats(r["final_coordinates"]).reshape(-1, 2) for r in group])
                centres, density = end_point_density(points, extent, grid_n)
                if density.any():
                    ax.contourf(centres, centres, density, levels=12, cmap="viridis")
                else:  # every end point outside the panel: show them as they are
                    ax.set_facecolor("#440154")
                ax.scatter(points[:, 0], points[:, 1], s=2, c="white", alpha=0.5, lw=0)
                modes = np.mean([_floats(r["mode_frequencies"]) for r in group], axis=0)
                near = np.mean([float(r["near_target"]) for r in group if r.get("near_target")])
                ax.text(0.02, 0.02, " ".join(f"{m:.2f}" for m in modes) + f"\n≤5 cm {near:.2f}",
                        transform=ax.transAxes, fontsize=6.5, color="white", va="bottom")
            else:
                ax.text(0.5, 0.5, "not run", ha="center", va="center", transform=ax.transAxes, fontsize=7)
            for k, (x, y) in enumerate(targets):
                ax.plot(x, y, marker="x", color="red", ms=6, mew=1.5)
                ax.text(x, y + 0.015, str(k), color="red", fontsize=7, ha="center")
            seeds = len({r["seed"] for r in group})
            ax.set_title(f"{name} ({seeds} seed{'s' * (seeds != 1)})", fontsize=7.5)
            if j == 0:
                ax.set_ylabel(f"{task.split('/')[-1]}\n{_demos_label(n_demos)}, {evaluation}", fontsize=7.5)
    fig.suptitle("Final fingertip positions (KDE over the evaluation episodes of all seeds), targets ×\n"
                 "mode frequencies (mean over seeds), share of episodes ending within 5 cm", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def plot_half_cheetah(rows: List[Dict[str, str]], path: Path) -> bool:
    """Fig. 7: HalfCheetah2, KDE of the visited x-velocities (all seeds), one curve per method, the expert's in
    black; one panel per (demonstrations, evaluation mode)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from scipy.stats import gaussian_kde

    rows = [r for r in rows if r["task"] == CHEETAH2 and r.get("visited_sample")]
    if not rows:
        return False
    demos = sorted({r["n_demonstrations"] for r in rows if r["method"] != EXPERT}, key=int) or [""]
    fig, axes = plt.subplots(len(demos), len(EVALUATIONS), figsize=(6.0 * len(EVALUATIONS), 3.4 * len(demos)),
                             squeeze=False)
    values = np.concatenate([_floats(r["visited_sample"]) for r in rows])
    xs = np.linspace(min(values.min(), -1.0) - 0.5, max(values.max(), 1.0) + 0.5, 400)
    for i, n_demos in enumerate(demos):
        for j, evaluation in enumerate(EVALUATIONS):
            ax = axes[i][j]
            for name in (n for n in ORDER if any(variant_of(r) == n for r in rows)):
                group = [r for r in rows if r["evaluation"] == evaluation and variant_of(r) == name
                         and (name == EXPERT or r["n_demonstrations"] == n_demos)]
                if not group:
                    continue
                sample = np.concatenate([_floats(r["visited_sample"]) for r in group])
                forward = np.mean([_floats(r["mode_frequencies"])[0] for r in group])
                label = f"{name} (forward {forward:.2f})"
                look = plot_style(name)
                style = {"color": look["color"], "ls": look["linestyle"], "lw": 2.0 if name == EXPERT else 1.2}
                try:
                    ax.plot(xs, gaussian_kde(sample)(xs), label=label, **style)
                except (np.linalg.LinAlgError, ValueError):
                    ax.axvline(float(np.mean(sample)), label=label, **{**style, "ls": ":"})
            ax.axvline(0.0, color="gray", lw=0.6, ls="--")
            ax.set_xlabel("x-velocity (m/s)")
            ax.set_ylabel("density")
            ax.set_title(f"HalfCheetah2, {_demos_label(n_demos)}, {evaluation} evaluation", fontsize=9)
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def seed_means(rows: List[Dict[str, str]]) -> Dict[tuple, Dict[str, Any]]:
    """(task, demonstrations, variant, evaluation) -> the seeds' mean and std of scaled return, EMD to the expert
    and total variations, and the seeds."""
    import numpy as np

    groups: Dict[tuple, List[Dict[str, str]]] = {}
    for r in rows:
        groups.setdefault((r["task"], r["n_demonstrations"], variant_of(r), r["evaluation"]), []).append(r)
    out = {}
    for key, group in groups.items():
        entry: Dict[str, Any] = {"seeds": sorted(int(r["seed"]) for r in group)}
        for column in ("scaled_return", "emd_to_expert", "tv_expert", "tv_demonstrations", "near_target",
                       "near_tv_expert"):
            values = [float(r[column]) for r in group if r.get(column) not in (None, "")]
            if values:
                entry[column] = (float(np.mean(values)), float(np.std(values)), values)
        out[key] = entry
    return out


def plot_emd_return(rows: List[Dict[str, str]], path: Path) -> bool:
    """Fig. 8: one panel per task (and demonstrations) and evaluation mode: EMD to the expert (x) against
    scaled return (y), one point per method at its mean over seeds, the seed spread as error bars (std); the
    EMD's floor (two expert samples) and ceiling (random policy) as vertical lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    means = seed_means(rows)
    panels = sorted({(t, n) for t, n, v, _ in means if v != EXPERT},
                    key=lambda k: (TASKS.index(k[0]) if k[0] in TASKS else 9, -int(k[1])))
    if not panels:
        return False
    fig, axes = plt.subplots(len(EVALUATIONS), len(panels), figsize=(4.6 * len(panels) + 1.8,
                                                                   3.8 * len(EVALUATIONS)), squeeze=False)
    # one legend for the figure, beside the panels: a name looks the same in every panel (plot_style), and
    # a legend in each panel covered its points (session 29)
    handles: Dict[str, Any] = {}
    for j, (task, n_demos) in enumerate(panels):
        references = _references(rows, task)
        for i, evaluation in enumerate(EVALUATIONS):
            ax = axes[i][j]
            names = [n for n in ORDER if (task, n_demos if n != EXPERT else "", n, evaluation) in means]
            seeds = set()
            for name in names:
                entry = means[(task, n_demos if name != EXPERT else "", name, evaluation)]
                if "emd_to_expert" not in entry or "scaled_return" not in entry:
                    continue
                (x, dx, _), (y, dy, _) = entry["emd_to_expert"], entry["scaled_return"]
                look = plot_style(name)
                handles[name] = ax.errorbar(x, y, xerr=dx, yerr=dy, fmt=look["marker"], color=look["color"], ms=5,
                                            capsize=2, label=name)
                seeds.add(len(entry["seeds"]))
            for key, style in (("emd_floor", ":"), ("emd_ceiling", "--")):
                if np.isfinite(references[key]):
                    line = ax.axvline(references[key], color="gray", ls=style, lw=1)
                    handles.setdefault(f"EMD {key.split('_')[1]}", line)
                    ax.text(references[key], 0.99, f" {key.split('_')[1]} {references[key]:.3g}", fontsize=6.5,
                            color="gray", transform=ax.get_xaxis_transform(), va="top", rotation=90)
            ax.axhline(1.0, color="lightgray", lw=0.6)
            ax.set_xlabel("EMD to the expert (" + ("fingertip x, y; m" if "Reacher" in task else "x-velocity; m/s")
                          + ")")
            ax.set_ylabel("scaled return")
            counts = "-".join(str(n) for n in sorted({min(seeds), max(seeds)})) if seeds else "0"
            ax.set_title(f"{task.split('/')[-1]}, {n_demos} demos, {evaluation} ({counts} seeds)", fontsize=9)
    order = [n for n in ORDER if n in handles] + [k for k in handles if k not in ORDER]
    fig.legend([handles[n] for n in order], order, loc="center right", fontsize=7.5, frameon=False)
    fig.tight_layout(rect=(0, 0, 1 - 1.4 / fig.get_figwidth(), 1))
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


FIGURES = {"reacher": "mode_coverage_reacher.png", "half_cheetah": "mode_coverage_halfcheetah.png",
           "emd": "mode_coverage_emd.png"}


def _fmt(row: Dict[str, str], column: str, digits: int = 2) -> str:
    value = row.get(column)
    return f"{float(value):.{digits}f}" if value not in (None, "") else "—"


def _modes(row: Dict[str, str], column: str) -> str:
    values = _floats(row.get(column) or "")
    return "—" if values is None else " ".join(f"{v:.2f}" for v in values)


def report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    from runner.experiments import get
    from runner.reporting import cost_lines, mean_std, write_section

    cost = cost_lines(rows, get("mode_coverage"))
    rows = sorted(_newest(rows), key=_key)
    results_dir = Path(results_dir)
    drawn = {"reacher": plot_reacher(rows, results_dir / FIGURES["reacher"]),
             "half_cheetah": plot_half_cheetah(rows, results_dir / FIGURES["half_cheetah"]),
             "emd": plot_emd_return(rows, results_dir / FIGURES["emd"])}
    captions = {"reacher": "Fig. 1: Reacher final fingertip positions", "half_cheetah":
                "Fig. 7: HalfCheetah2 x-velocity", "emd": "Fig. 8: EMD to the expert against scaled return"}
    lines = [f"![{captions[name]}]({FIGURES[name]})" for name, ok in drawn.items() if ok] + [""]
    lines += [
        f"Every learner evaluated at the end on env seeds no training used, true reward, {N_EVAL} episodes in "
        "each of two modes: deterministic actions, and the policy as trained (stochastic). Modes: the env's "
        "`info[\"mode\"]` at an episode's end (Reacher: the target the fingertip ends nearest; HalfCheetah2: the "
        "sign of the episode's mean x-velocity, forward first); Reacher also counts only the episodes that end "
        "within 5 cm of a target (\"5 cm\" columns: the share of all episodes per target, the rest counting as "
        "\"no target\" in the total variation). TV: total variation from the reference expert's frequencies and "
        "from those of the cell's N demonstrations. EMD: exact EMD (POT) between the states the learner visited "
        "and the reference expert's, equal-size subsamples of at most 2000, on what tells the modes apart — the "
        "fingertip (x, y) in m for Reacher, the x-velocity in m/s for HalfCheetah2 — rather than the whole "
        "state: the joint angles and velocities would add distance that says nothing about which mode a policy "
        "is in. Reference: the bundled expert, deterministic (as it records demonstrations), on "
        f"{N_EVAL} other evaluation env seeds; the floor is the expert's own EMD to it (two independent expert "
        "samples), the ceiling a uniform random policy's.", "",
        "Mean ± std over seeds (TV and EMD measured per seed, then averaged: averaged frequencies would hide a "
        "collapse onto a different mode in each seed):", "",
        "| task | demos | method | evaluation | seeds | scaled return | TV from expert | TV from demos | "
        "within 5 cm | TV from expert (5 cm) | EMD to expert | EMD floor / ceiling |",
        "|---|---:|---|---|---|---:|---:|---:|---:|---:|---:|---|"]
    means = seed_means(rows)

    def order(key):
        task, n, name, evaluation = key
        return (TASKS.index(task) if task in TASKS else 9, -int(n or 99),
                ORDER.index(name) if name in ORDER else 99, EVALUATIONS.index(evaluation))

    for key in sorted(means, key=order):
        task, n_demos, name, evaluation = key
        entry = means[key]
        references = _references(rows, task)

        def cell(column, entry=entry):
            return mean_std(entry[column][2]) if column in entry else "—"

        lines.append(f"| {task} | {n_demos or '—'} | {name} | {evaluation} | "
                     f"{', '.join(map(str, entry['seeds']))} | {cell('scaled_return')} | {cell('tv_expert')} | "
                     f"{cell('tv_demonstrations')} | {cell('near_target')} | {cell('near_tv_expert')} | "
                     f"{mean_std(entry['emd_to_expert'][2], 3) if 'emd_to_expert' in entry else '—'} | "
                     f"{references['emd_floor']:.3f} / {references['emd_ceiling']:.3f} |")
    lines += ["", "<details><summary>Every cell (one line per seed and evaluation mode)</summary>", "",
              "| task | demos | method | seed | evaluation | package | env steps | scaled return | modes | "
              "TV from expert | TV from demos | modes within 5 cm | within 5 cm | TV from expert (5 cm) | "
              "TV from demos (5 cm) | EMD to expert |",
              "|---|---:|---|---:|---|---|---:|---:|---|---:|---:|---|---:|---:|---:|---:|"]
    for r in rows:
        lines.append(f"| {r['task']} | {r['n_demonstrations'] or '—'} | {variant_of(r)} | {r['seed']} | "
                     f"{r['evaluation']} | `{r['package']}` | {int(r['env_steps']):,} | "
                     f"{_fmt(r, 'scaled_return')} | {_modes(r, 'mode_frequencies')} | {_fmt(r, 'tv_expert')} | "
                     f"{_fmt(r, 'tv_demonstrations')} | {_modes(r, 'near_mode_frequencies')} | "
                     f"{_fmt(r, 'near_target')} | {_fmt(r, 'near_tv_expert')} | "
                     f"{_fmt(r, 'near_tv_demonstrations')} | {_fmt(r, 'emd_to_expert', 3)} |")
    lines += ["", "</details>", "", "**CPU cost** of the finished cells (every package version) against "
              "`--dry-run`'s estimate before any cell had finished:", "", *cost, "",
              "Each method at its newest package version. Raw rows (learning curves too, `evaluation` = curve): "
              "`benchmarks/results/mode_coverage.csv`."]
    write_section("mode_coverage", "Mode coverage: which of the expert's modes each method keeps (issue 29)",
                  lines, path=results_dir / "RESULTS.md")


EXPERIMENTS = [Experiment("mode_coverage", grid, run, report, check_override, seconds_per_step=2e-3,
                          description="mode coverage (paper Fig. 1, 7, 8) of every method on Reacher2/4 and "
                                      "HalfCheetah2", budget=budget, variant=cell_variant)]
