"""The stability study (the paper's §5.4; issue 30): three experiments on Walker2d-v4 with 18 demonstrations.

- ``stability_lambda`` (Fig. 11): SLIL with the density-reward gate λ ∈ {1, 2, 3, 5} (``lambda_gate``: the
  density term is on in the PPO iterations i with i mod λ == 0), seeds 0-2, 500k env steps.  Per λ: the final
  scaled return, the env steps to first reach 0.8, and the fluctuation (std of the last 5 evaluations within a
  seed, mean over seeds).  Beside each λ in :data:`LAMBDA_CONTROLS` a control cell with the density reward off
  (``use_density_reward=False``, SLIL's own ``bc_only`` ablation at that λ): λ also sets how much BC training an
  env step buys (an iteration whose gate is closed trains BC alone, ``n_epochs × n_steps / bc_batch_size``
  gradient steps, and collects no rollout), so at a fixed env-step budget a larger λ is also more BC; the
  control at the same λ tells that apart from what the density term does.  A second control keeps the density
  reward and cuts a closed iteration's BC to one gradient step (``bc_steps=1``): λ = 2 and 5 then train about as
  much BC per rollout as λ = 1, so what is left of their lead over λ = 1 is the gate's own (:data:`CONTROLS`).
- ``stability_lr`` (Fig. 12): SLIL and GAIL with the policy's (PPO's) learning rate at {3e-5, 1e-4, 3e-4, 1e-3,
  3e-3}, seeds 0-2, 500k env steps: final scaled return against learning rate.  GAIL's discriminator keeps its
  setting's learning rate (``disc_lr``): the paper varies the policy's.  GAIL sweeps on the comparison's setting
  (``slil.yml``'s PPO, GAILLearner's defaults), not on its tuned entry (:data:`LR_SETTINGS`).
- ``stability_budget`` (Fig. 13): SLIL and GAIL to 2M env steps, seeds 0-2, curves with the seed spread; its
  GAIL curve at 1M env steps is the issue's goal (≥ 0.7 scaled return with 18 demonstrations).

Settings.  Each method runs on its tuned setting where one exists — the named entry ``Walker2d-v4-tuned`` of its
hyperparameters file, written by ``benchmarks/tune.py write`` from its Optuna study (4 demonstrations, 200k
env steps a trial) — and on ``slil.yml``'s task entry otherwise.  The grid reads the entries when it is built, so
a cell's overrides are the whole setting and a cell made before an entry existed is another cell (its rows stay,
named by their setting).  Each row's ``setting`` column names what it ran on.

One exception, GAIL in the learning-rate sweep (:data:`LR_SETTINGS`, decided in session 30).  GAIL's tuned
entry has a discriminator learning rate of 1.2e-5, the bottom of its sampler's range, and its discriminator
never learns: in the 2M cell it calls 99.5-100% of the expert's transitions expert and 0-8% of the generator's
generator from 200k to 2M env steps, so the reward a step stays at 0.74-0.79 for every transition, an alive
bonus (``benchmarks/gail_discriminator.py``; RESULTS.md, "What GAIL's discriminator does in training").  Sweeping
the policy's learning rate on it measures PPO on a survival bonus, not the adversarial training whose
instability §5.4 claims grows with the learning rate.  The comparison's GAIL (``slil.yml``'s PPO settings,
GAILLearner's defaults: ``disc_lr=1e-3``, 8 discriminator updates a 512-step round) has a discriminator that
learns (it accepts 0.03-0.05 of the policy's transitions and 0.98 of unseen expert ones: the ``gail_check``
section), so GAIL sweeps there, all five rates included (no 2M cell of that setting exists to read its own
3e-4 from), at about 2.2 ms an env step against the tuned entry's 5.  The tuned GAIL's own point (1.9e-5, from
the 2M cells) stays in the table.

Shared cells.  A runner cell trains in chunks that end at the same targets (every 50k env steps) whatever its
budget, each chunk reseeded from the cell seed and chunk index and evaluated on seeds from the cell seed alone
(``runner.train``), so the first 10 evaluations of a 2M ``stability_budget`` cell are those of a 500k cell with
the same overrides (on the same hardware).  The λ and learning-rate grids therefore leave out the value the
setting itself has (SLIL's λ, each method's learning rate) and their reports read that point from
``stability_budget.csv``, cut after its 10th evaluation.  A cell's rows reach the CSV only when it finishes, so
that point appears once the 2M cells have.  Learners finish their last rollout (or GAIL round) past a target, so
evaluations land a little after each 50k (SLIL at 500,224; GAIL's tuned 16,384-step rounds at 65,536, 114,688,
..., 507,904): the cut is by count, and "at 1M" below is the evaluation nearest 1M within 25k (GAIL: 1,015,808).

Evaluation as in the comparison: 20 episodes on env seeds no training used, true reward, deterministic policy,
every 50k env steps; finals are each seed's mean of its last 3 evaluations.  A 2M cell (about 3 CPU-hours for
GAIL's tuned setting, whose 8-sample PPO minibatches make an env step about 5 ms) outlives a session's machine,
so it keeps its latest checkpoint in the repository (:mod:`runner.repository_state`), under
``benchmarks/results/stability_state/``: **commit that folder before a session ends**.

    python benchmarks/sweep.py stability_budget --dry-run
    python benchmarks/sweep.py stability_budget --only method=gail --workers 1
    python benchmarks/sweep.py stability_lambda --workers 1
    python benchmarks/sweep.py stability_lr --only method=slil --workers 1
    python benchmarks/sweep.py stability_lambda --report-only   # (and the other two)
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from runner.cells import Cell
from runner.experiments import Experiment
from runner.experiments.comparison import EVAL_EVERY, N_EVAL, TAIL

TASK, N_DEMONSTRATIONS, SEEDS = "Walker2d-v4", 18, (0, 1, 2)
#: the named hyperparameters entry a method runs on where its file has it (benchmarks/tune.py write)
ENTRY = "Walker2d-v4-tuned"
METHODS = ("slil", "gail")
LAMBDAS = (1, 2, 3, 5)
#: the controls beside the λ sweep: (suffix of its variant name, its name in the report and plot, its overrides,
#: the λ values it runs at).  "BC alone": the density reward off, the BC term alone at that λ.  "1 BC step a
#: closed iteration": the density reward on, a closed iteration's BC cut from n_epochs × n_steps / bc_batch_size
#: steps (80 with the tuned entry) to one, so a rollout carries about λ = 1's BC (:func:`bc_per_rollout`)
CONTROLS = (("bc_alone", "BC alone", {"use_density_reward": False}, (1, 2, 5)),
            ("bc_step1", "1 BC step a closed iteration", {"bc_steps": 1}, (2, 5)))
BC_ALONE = CONTROLS[0][2]
LEARNING_RATES = (3e-5, 1e-4, 3e-4, 1e-3, 3e-3)
#: the learning-rate sweep's setting where it is not the method's :func:`setting` (module docstring: the tuned
#: GAIL's discriminator never learns, so its learning-rate sweep would measure PPO on an alive bonus)
LR_SETTINGS: Dict[str, Tuple[str, Dict[str, Any]]] = {"gail": ("slil.yml", {})}
SWEEP_TIMESTEPS, LONG_TIMESTEPS = 500_000, 2_000_000
#: the paper's threshold for "reached": env steps to the first evaluation at or above it
REACHED = 0.8
#: evaluations per seed the fluctuation is the std of
FLUCTUATION_TAIL = 5
#: the goal the issue sets GAIL: this scaled return by this many env steps (18 demonstrations)
GAIL_GOAL, GAIL_GOAL_STEPS = 0.7, 1_000_000
STATE_DIR = Path(__file__).resolve().parents[2] / "results" / "stability_state"
LAMBDA, LR, BUDGET = "stability_lambda", "stability_lr", "stability_budget"
#: CPU seconds per env step for --dry-run before cells have finished: SLIL's 500k comparison cells took
#: 560-1,010 s (about 1.7 ms a step), GAIL's tuned trial 11 of its study 1,045 s for 200k steps (5 ms)
SECONDS_PER_STEP = {"slil": 1.7e-3, "gail": 5e-3}
#: GAIL on slil.yml's PPO (the comparison's 500k GAIL cells: 865-1,412 s, about 2.2 ms an env step)
GAIL_SLIL_YML_SECONDS_PER_STEP = 2.2e-3


# ------------------------------------------------------------------------------------------- settings
def setting(method: str) -> Tuple[str, Dict[str, Any]]:
    """(name, overrides) of the setting ``method`` runs on: its :data:`ENTRY` where the file has one, else
    ``slil.yml`` (no overrides: the task's entry as every PPO-based method gets it)."""
    from sb3_slil.common.errors import SLILInputError
    from sb3_slil.common.zoo_config import entry_hyperparams

    try:
        return ENTRY, entry_hyperparams(method, ENTRY)
    except SLILInputError:
        return "slil.yml", {}


def lr_setting(method: str) -> Tuple[str, Dict[str, Any]]:
    """(name, overrides) of the setting ``method``'s learning-rate sweep runs on (:data:`LR_SETTINGS`)."""
    return LR_SETTINGS[method] if method in LR_SETTINGS else setting(method)


def default_value(key: str) -> Any:
    """``key`` in the task's ``slil.yml`` entry (what a cell without that override runs with)."""
    from sb3_slil.common.zoo_config import task_config

    return task_config(TASK).algo_kwargs[key]


def effective(overrides: Dict[str, Any], key: str) -> Any:
    """The value of ``key`` a cell with ``overrides`` trains with."""
    return overrides[key] if key in overrides else default_value(key)


def setting_name(method: str, overrides: Dict[str, Any], swept: Optional[str] = None) -> str:
    """Which setting a cell's overrides are, the swept key aside: the current entry, ``slil.yml``, or (an entry
    since rewritten) "an older entry"."""
    rest = {k: v for k, v in overrides.items() if k != swept}
    name, current = setting(method)
    base = {k: v for k, v in current.items() if k != swept}
    if rest == base:
        return name
    return "slil.yml" if not rest else "an older entry"


# ------------------------------------------------------------------------------------------------ grids
def _cell(name: str, method: str, seed: int, timesteps: int, overrides: Dict[str, Any]) -> Cell:
    return Cell.make(name, TASK, method, N_DEMONSTRATIONS, seed, timesteps, overrides)


def budget_grid() -> List[Cell]:
    # GAIL first: its cells are the longest, so a sweep with two workers runs one beside the SLIL ones
    return [_cell(BUDGET, method, seed, LONG_TIMESTEPS, setting(method)[1])
            for seed in SEEDS for method in reversed(METHODS)]


def lambda_grid() -> List[Cell]:
    _, base = setting("slil")
    own = effective(base, "lambda_gate")
    swept = [_cell(LAMBDA, "slil", seed, SWEEP_TIMESTEPS, {**base, "lambda_gate": value})
             for seed in SEEDS for value in LAMBDAS if value != own]
    # the controls after the sweep (its cells were run first); the setting's own λ has one too, as no long
    # cell trains without the density reward
    controls = [_cell(LAMBDA, "slil", seed, SWEEP_TIMESTEPS, {**base, "lambda_gate": value, **keys})
                for _, _, keys, values in CONTROLS for seed in SEEDS for value in values]
    return swept + controls


def control_of(kwargs: Dict[str, Any]) -> Optional[tuple]:
    """The :data:`CONTROLS` row a cell's overrides are a control of, or None (a cell of the sweep)."""
    return next((control for control in CONTROLS
                 if all(key in kwargs and kwargs[key] == value for key, value in control[2].items())), None)


def is_control(kwargs: Dict[str, Any]) -> bool:
    """Whether a cell's overrides are a λ control."""
    return control_of(kwargs) is not None


def bc_per_rollout(kwargs: Dict[str, Any]) -> Tuple[int, int]:
    """(BC gradient steps, expert pairs) a cell with ``kwargs`` trains per env rollout: an open iteration's PPO
    minibatches each carry ``batch_size`` expert pairs (n_epochs × n_steps / batch_size of them), each of the
    λ − 1 closed iterations ``bc_steps`` steps of ``bc_batch_size`` (by default as many pairs as PPO's epochs
    draw); SLIL's own rule (``SLIL._n_ppo_minibatches``, ``SLIL._train_bc``), with one env."""
    get = lambda key: int(effective(kwargs, key))  # noqa: E731
    gate, epochs, steps, batch, bc_batch = (get(k) for k in ("lambda_gate", "n_epochs", "n_steps", "batch_size",
                                                              "bc_batch_size"))
    open_steps = epochs * -(-steps // batch)
    closed = kwargs.get("bc_steps") or max(1, -(-epochs * steps // bc_batch))
    return open_steps + (gate - 1) * closed, open_steps * batch + (gate - 1) * closed * bc_batch


def lr_grid() -> List[Cell]:
    cells = []
    for seed in SEEDS:
        for method in METHODS:
            _, base = lr_setting(method)
            # the setting's own rate is read from its 2M stability_budget cells, where they run that setting
            own = float(effective(base, "learning_rate")) if base == setting(method)[1] else None
            cells += [_cell(LR, method, seed, SWEEP_TIMESTEPS, {**base, "learning_rate": value})
                      for value in LEARNING_RATES if value != own]
    return cells


def lambda_variant(cell: Cell) -> str:
    control = control_of(cell.kwargs)
    control = f"_{control[0]}" if control else ""
    return f"lambda{effective(cell.kwargs, 'lambda_gate')}{control}"


def lr_variant(cell: Cell) -> str:
    return f"{cell.method}_lr{float(effective(cell.kwargs, 'learning_rate')):g}"


def work(cell: Cell) -> float:
    """A cell's estimated CPU seconds (``seconds_per_step`` is 1)."""
    if cell.method == "gail" and set(cell.kwargs) <= {"learning_rate"}:
        return cell.timesteps * GAIL_SLIL_YML_SECONDS_PER_STEP
    return cell.timesteps * SECONDS_PER_STEP.get(cell.method, 2e-3)


def run(cell: Cell, workdir: Path) -> List[Dict]:
    from runner.repository_state import train_keeping_state
    from runner.train import train_learner_cell

    swept = {LAMBDA: "lambda_gate", LR: "learning_rate"}.get(cell.experiment)
    if cell.timesteps > SWEEP_TIMESTEPS:
        rows = train_keeping_state(cell, workdir, EVAL_EVERY, N_EVAL, STATE_DIR)
    else:
        rows = train_learner_cell(cell, workdir, EVAL_EVERY, N_EVAL)
    name = setting_name(cell.method, cell.kwargs, swept)
    return [{**row, "setting": name} for row in rows]


def check_override(key, value) -> None:
    raise ValueError(f"the stability study runs each method's setting ({ENTRY} or slil.yml) with its own sweep; "
                     f"it takes no --set (got {key!r})")


# ---------------------------------------------------------------------------------------------- reports
#: evaluations of a sweep cell (a 500k cell's; a 2M cell is cut after as many)
SWEEP_EVALUATIONS = SWEEP_TIMESTEPS // EVAL_EVERY


def _cells(rows: List[Dict[str, str]], evaluations: Optional[int] = None) -> Dict[tuple, List[Dict[str, str]]]:
    """(method, package, seed, overrides JSON) -> that cell's rows by env steps, its first ``evaluations``
    only."""
    cells: Dict[tuple, List[Dict[str, str]]] = {}
    for row in rows:
        if row.get("cell_id"):
            cells.setdefault((row["method"], row["package"], row["seed"], row.get("overrides") or "{}"),
                             []).append(row)
    return {key: sorted(group, key=lambda r: int(r["env_steps"]))[:evaluations] for key, group in cells.items()}


def seed_summary(curve: List[Dict[str, str]]) -> Dict[str, Any]:
    """One seed's numbers: final (mean of the last :data:`TAIL` evaluations), env steps to first reach
    :data:`REACHED` (None: never), fluctuation (std of the last :data:`FLUCTUATION_TAIL` evaluations)."""
    import numpy as np

    from runner.reporting import last_evaluations

    values = [float(r["scaled_return"]) for r in curve]
    reached = next((int(r["env_steps"]) for r in curve if float(r["scaled_return"]) >= REACHED), None)
    return {"final": float(np.mean([float(r["scaled_return"])
                                    for r in last_evaluations(curve, TAIL, EVAL_EVERY // 2)])),
            "reached": reached, "fluctuation": float(np.std(values[-FLUCTUATION_TAIL:])),
            "env_steps": int(curve[-1]["env_steps"])}


def _read(results_dir: Path, name: str) -> List[Dict[str, str]]:
    from runner.reporting import read_rows

    return [r for r in read_rows(Path(results_dir) / f"{name}.csv")
            if r.get("cell_id") and r.get("experiment", name) == name]


def swept_points(rows: List[Dict[str, str]], budget_rows: List[Dict[str, str]], swept: str,
                 methods=METHODS) -> Dict[tuple, Dict[str, Any]]:
    """(method, swept value, setting, package) -> {"seeds": [seed_summary...], "curves": {seed: rows}}: the
    sweep's own cells and the ``stability_budget`` cells cut after :data:`SWEEP_EVALUATIONS` evaluations (the
    setting's own value).  A curve with fewer evaluations is left out.  Cells whose other overrides differ
    (two older entries) are two points even where their setting names agree (the name then says which)."""
    points: Dict[tuple, Dict[str, Any]] = {}
    bases: Dict[tuple, List[str]] = {}
    for source in (rows, budget_rows):
        for (method, package, seed, overrides), curve in _cells(source, SWEEP_EVALUATIONS).items():
            if method not in methods or len(curve) < SWEEP_EVALUATIONS:
                continue
            kwargs = json.loads(overrides)
            value = effective(kwargs, swept)
            name = setting_name(method, kwargs, swept)
            base = json.dumps({k: v for k, v in kwargs.items() if k != swept}, sort_keys=True)
            known = bases.setdefault((method, float(value), name, package), [])
            if base not in known:
                known.append(base)
            if len(known) > 1:  # another setting under the same name: numbered, not merged
                name = f"{name} #{known.index(base) + 1}"
            entry = points.setdefault((method, float(value), name, package), {"seeds": [], "curves": {}})
            entry["seeds"].append({"seed": int(seed), **seed_summary(curve)})
            entry["curves"][seed] = curve
    return points


def _reached_text(seeds: List[Dict[str, Any]]) -> str:
    import numpy as np

    steps = [s["reached"] for s in seeds if s["reached"] is not None]
    if not steps:
        return f"never (0/{len(seeds)})"
    text = f"{np.mean(steps) / 1000:,.0f}k"
    return text if len(steps) == len(seeds) else f"{text} ({len(steps)}/{len(seeds)} seeds; others never)"


def _as_curve_rows(points: Dict[tuple, Dict[str, Any]], label) -> List[Dict[str, str]]:
    """The points' curves as rows whose ``method`` is ``label(key)``, for :func:`runner.reporting.plot_curves`."""
    out = []
    for key, entry in points.items():
        for curve in entry["curves"].values():
            out += [{**r, "method": label(key), "package": "drawn"} for r in curve]
    return out


def lambda_report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    from runner.reporting import mean_std, plot_curves, write_section

    results_dir = Path(results_dir)
    rows = [r for r in rows if r.get("cell_id") and r.get("experiment", LAMBDA) == LAMBDA]
    swept_rows: List[Dict[str, str]] = []
    control_rows: Dict[str, List[Dict[str, str]]] = {control[1]: [] for control in CONTROLS}
    for row in rows:  # one pass: a control's rows lose its keys, so its setting is named as the sweep's are
        kwargs = json.loads(row.get("overrides") or "{}")
        control = control_of(kwargs)
        if control:
            rest = {k: v for k, v in kwargs.items() if k not in control[2]}
            control_rows[control[1]].append({**row, "overrides": json.dumps(rest, sort_keys=True)})
        else:
            swept_rows.append(row)
    # (learner's name, its point set, the keys it adds to the setting): the sweep's first, then each control's
    groups = [("SLIL", swept_points(swept_rows, _read(results_dir, BUDGET), "lambda_gate", methods=("slil",)), {})]
    groups += [(name, swept_points(control_rows[name], [], "lambda_gate", methods=("slil",)), keys)
               for _, name, keys, _ in CONTROLS]
    newest = _newest_setting(groups[0][1])
    lines = [f"![SLIL with several lambda]({LAMBDA}.png)", ""] if groups[0][1] else []
    lines += [f"SLIL on {TASK}, {N_DEMONSTRATIONS} demonstrations, {SWEEP_TIMESTEPS:,} env steps, "
              f"density-reward gate λ (`lambda_gate`). Final: per seed the mean of its last {TAIL} evaluations "
              f"({N_EVAL} episodes each, env seeds no training used, true reward, deterministic policy), mean ± "
              f"std over seeds. Reached {REACHED}: env steps of the first evaluation at or above it, mean over "
              f"the seeds that did. Fluctuation: std of a seed's last {FLUCTUATION_TAIL} evaluations, mean ± std "
              "over seeds. The setting's own λ comes from the `stability_budget` cells, cut at "
              f"{SWEEP_TIMESTEPS:,} env steps. An iteration whose gate is closed trains BC alone and collects no "
              "rollout, so λ also sets how much BC a rollout carries (its BC gradient steps and expert pairs, "
              "from the setting). Controls, in their λ's colour in the plot: BC alone (dashed), the same setting "
              "with `use_density_reward=False`; 1 BC step a closed iteration (dotted), the same setting with "
              "`bc_steps=1`, the density reward kept and a rollout's BC brought down to about λ = 1's.", "",
              "| λ | learner | BC steps (expert pairs) a rollout | setting | package | seeds | final scaled "
              "return | reached 0.8 at | fluctuation |",
              "|---:|---|---:|---|---|---|---:|---:|---:|"]
    table = [(key, entry, rank, name, keys) for rank, (name, points, keys) in enumerate(groups)
             for key, entry in points.items()]
    for (_, value, setting_, package), entry, _, name, keys in sorted(table, key=lambda t: (t[0][1], t[2],
                                                                                          t[0][2:])):
        seeds = entry["seeds"]
        trained = json.loads(next(iter(entry["curves"].values()))[0].get("overrides") or "{}")
        steps, pairs = bc_per_rollout({**trained, **keys, "lambda_gate": value})
        lines.append(f"| {value:g} | {name} | {steps} ({pairs:,}) | {setting_} | `{package}` | "
                     f"{', '.join(str(s['seed']) for s in sorted(seeds, key=lambda s: s['seed']))} | "
                     f"{mean_std(s['final'] for s in seeds)} | {_reached_text(seeds)} | "
                     f"{mean_std((s['fluctuation'] for s in seeds), digits=3)} |")
    if not table:
        lines.append("| — | | | not run yet | | | | | |")
    label = lambda name, key: f"λ={key[1]:g}" if name == "SLIL" else f"λ={key[1]:g}, {name}"  # noqa: E731
    curve_rows, labels, dashed = [], set(), {}
    for name, points, _ in groups:
        drawn = {key: entry for key, entry in points.items() if key[2:] == newest.get(key[0])}
        curve_rows += _as_curve_rows(drawn, lambda key, name=name: label(name, key))
        for key in sorted(drawn, key=lambda k: k[1]):  # a control's style is its rank in CONTROLS
            if name == "SLIL":
                labels.add(label(name, key))
            else:
                dashed[label(name, key)] = label("SLIL", key)
    plot_curves(curve_rows, results_dir / f"{LAMBDA}.png", [TASK], sorted(labels, key=lambda s: float(s[2:])),
                dashed=dashed,
                panel_title=lambda task, n: f"SLIL, {task}, {n} demonstrations, by λ")
    write_section(LAMBDA, "Stability: SLIL's λ (Fig. 11; issue 30)", lines + _settings_lines(rows, LAMBDA),
                  path=results_dir / "RESULTS.md")


def _newest_setting(points: Dict[tuple, Dict[str, Any]], setting_of=None) -> Dict[str, tuple]:
    """method -> the (setting, package) its plot draws: the cells of the setting ``setting_of(method)`` names
    (default :func:`setting`), their latest package."""
    setting_of = setting_of or setting
    best: Dict[str, tuple] = {}
    for (method, _, name, package), entry in points.items():
        date = max(r["date"] for curve in entry["curves"].values() for r in curve)
        rank = (name == setting_of(method)[0], date)
        if method not in best or rank > best[method][0]:
            best[method] = (rank, (name, package))
    return {method: pick for method, (_, pick) in best.items()}


def _settings_lines(rows: List[Dict[str, str]], name: str) -> List[str]:
    """Each method's setting, and what this experiment's finished cells cost."""
    from runner.experiments import get
    from runner.reporting import cost_lines

    lines = ["", "CPU cost of the finished cells against `--dry-run`'s estimate before any had finished:", "",
             *cost_lines(rows, get(name)), "", "Settings (what a new cell runs on):"]
    setting_of = lr_setting if name == LR else setting
    for method in METHODS:
        entry, overrides = setting_of(method)
        shown = json.dumps(overrides, sort_keys=True) if overrides else "the task's slil.yml entry"
        lines.append(f"- {method}: {entry}: {shown}")
    return lines


def lr_report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker
    import numpy as np

    from runner.reporting import mean_std, write_section

    results_dir = Path(results_dir)
    rows = [r for r in rows if r.get("cell_id") and r.get("experiment", LR) == LR]
    points = swept_points(rows, _read(results_dir, BUDGET), "learning_rate")
    newest = _newest_setting(points, lr_setting)
    lines = [f"![final scaled return against learning rate]({LR}.png)", "",
             f"SLIL and GAIL on {TASK}, {N_DEMONSTRATIONS} demonstrations, {SWEEP_TIMESTEPS:,} env steps, "
             "the policy's (PPO's) learning rate swept (GAIL's discriminator keeps its setting's). Final: per "
             f"seed the mean of its last {TAIL} evaluations ({N_EVAL} episodes each, env seeds no training used, "
             "true reward, deterministic policy), mean ± std over seeds. A tuned setting's own learning rate "
             f"comes from the `stability_budget` cells, cut at {SWEEP_TIMESTEPS:,} env steps. GAIL sweeps on "
             "the comparison's setting (slil.yml's PPO, the discriminator at GAILLearner's defaults), not its "
             "tuned entry, whose discriminator never learns (the module docstring of "
             "`benchmarks/runner/experiments/stability.py`); the plot draws the tuned entry's own point as an "
             "open marker.", "",
             "| method | learning rate | setting | package | seeds | final scaled return | reached 0.8 at |",
             "|---|---:|---|---|---|---:|---:|"]
    for (method, value, name, package), entry in sorted(points.items()):
        seeds = entry["seeds"]
        lines.append(f"| {method} | {value:g} | {name} | `{package}` | "
                     f"{', '.join(str(s['seed']) for s in sorted(seeds, key=lambda s: s['seed']))} | "
                     f"{mean_std(s['final'] for s in seeds)} | {_reached_text(seeds)} |")
    if not points:
        lines.append("| — | — | not run yet | | | | |")
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    def draw(method: str, name: str, package: str, **style) -> None:
        """The (method, setting, package) points as one errorbar series, mean ± std of the seeds' finals."""
        pairs = sorted((key[1], entry) for key, entry in points.items()
                       if key[0] == method and key[2:] == (name, package))
        finals = [[s["final"] for s in entry["seeds"]] for _, entry in pairs]
        ax.errorbar([v for v, _ in pairs], [np.mean(f) for f in finals], yerr=[np.std(f) for f in finals],
                    capsize=3, **style)

    for color, method in enumerate(METHODS):
        if method not in newest:
            continue
        name, package = newest[method]
        draw(method, name, package, color=f"C{color}", marker="o", label=f"{method} ({name}, package {package})")
        # the method's other settings at the same package (GAIL's tuned entry at its own rate): open markers
        for other in sorted({key[2] for key in points if key[0] == method and key[3] == package} - {name}):
            draw(method, other, package, color=f"C{color}", marker="s", mfc="none", ls="none",
                 label=f"{method} ({other})")
    ax.set_xscale("log")
    # the swept rates as the ticks: a log axis's own minor labels (3 × 10⁻⁵, 4 × 10⁻⁵ ...) ran into each other
    ax.set_xticks(LEARNING_RATES, [f"{value:g}" for value in LEARNING_RATES])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.axhline(1.0, color="gray", lw=0.8, ls="--")
    ax.axhline(0.0, color="gray", lw=0.8, ls=":")
    ax.set_xlabel("policy learning rate")
    ax.set_ylabel(f"final scaled return at {SWEEP_TIMESTEPS // 1000}k env steps")
    ax.set_title(f"{TASK}, {N_DEMONSTRATIONS} demonstrations: mean ± std over seeds", fontsize=9)
    if newest:
        ax.legend(fontsize=7)
    else:
        ax.text(0.5, 0.5, "no finished cells yet", ha="center", va="center", transform=ax.transAxes)
    fig.tight_layout()
    fig.savefig(results_dir / f"{LR}.png", dpi=110)
    plt.close(fig)
    write_section(LR, "Stability: the learning rate (Fig. 12; issue 30)", lines + _settings_lines(rows, LR),
                  path=results_dir / "RESULTS.md")


def at_steps(curve: List[Dict[str, str]], steps: int) -> Optional[float]:
    """The scaled return of a curve's evaluation nearest ``steps`` env steps (within half an evaluation), or
    None when the curve has none there."""
    near = [r for r in curve if abs(int(r["env_steps"]) - steps) <= EVAL_EVERY // 2]
    return float(near[-1]["scaled_return"]) if near else None


def budget_report(rows: List[Dict[str, str]], results_dir: Path) -> None:
    import numpy as np

    from runner.reporting import mean_std, plot_curves, write_section

    results_dir = Path(results_dir)
    rows = [r for r in rows if r.get("cell_id") and r.get("experiment", BUDGET) == BUDGET]
    lines = [f"![SLIL and GAIL to {LONG_TIMESTEPS // 1_000_000}M env steps]({BUDGET}.png)", ""] if rows else []
    lines += [f"SLIL and GAIL on {TASK}, {N_DEMONSTRATIONS} demonstrations, to {LONG_TIMESTEPS:,} env steps "
             f"(evaluations: {N_EVAL} episodes every {EVAL_EVERY:,} env steps, env seeds no training used, true "
             "reward, deterministic policy; scaled return, expert 1, random 0). Per seed: the evaluation at 500k "
             f"and at 1M env steps, the final (mean of the last {TAIL}), the env steps to first reach {REACHED}, "
             f"and the fluctuation (std of the last {FLUCTUATION_TAIL}); mean ± std over seeds. The issue's goal "
             f"for GAIL: ≥ {GAIL_GOAL} by {GAIL_GOAL_STEPS:,} env steps (mean over 3 seeds).", "",
             "| method | setting | package | seeds | env steps (min) | at 500k | at 1M | final | reached 0.8 at | "
             "fluctuation |", "|---|---|---|---|---:|---:|---:|---:|---:|---:|"]
    groups: Dict[tuple, List] = {}
    for (method, package, seed, overrides), curve in _cells(rows).items():
        name = setting_name(method, json.loads(overrides))
        groups.setdefault((method, name, package), []).append((seed, curve))
    for (method, name, package), members in sorted(groups.items()):
        seeds = [{"seed": int(seed), **seed_summary(curve)} for seed, curve in members]
        at = {s: [v for v in (at_steps(c, s) for _, c in members) if v is not None]
              for s in (SWEEP_TIMESTEPS, GAIL_GOAL_STEPS)}
        lines.append(f"| {method} | {name} | `{package}` | {', '.join(sorted(seed for seed, _ in members))} | "
                     f"{min(s['env_steps'] for s in seeds):,} | {mean_std(at[SWEEP_TIMESTEPS])} | "
                     f"{mean_std(at[GAIL_GOAL_STEPS])} | {mean_std(s['final'] for s in seeds)} | "
                     f"{_reached_text(seeds)} | {mean_std((s['fluctuation'] for s in seeds), digits=3)} |")
        if method == "gail" and len(at[GAIL_GOAL_STEPS]) == len(SEEDS):
            met = np.mean(at[GAIL_GOAL_STEPS]) >= GAIL_GOAL
            lines.append(f"| | GAIL's goal ({name}) | | | | | {'met' if met else 'not met'} | | | |")
    if not groups:
        lines.append("| — | not run yet | | | | | | | | |")
    from runner.repository_state import progress_lines

    running = progress_lines(STATE_DIR)
    if running:
        lines += ["", "Cells with state in the repository (`benchmarks/results/stability_state/`; finished ones "
                  "are in the table too):", "", *running]
    # the curves of each method's current setting (cells of other settings stay in the table)
    # one look at the hyperparameters files per cell, not per row
    is_current = {(method, overrides): setting_name(method, json.loads(overrides)) == setting(method)[0]
                  for method, _, _, overrides in _cells(rows)}
    current = [r for r in rows if is_current[(r["method"], r.get("overrides") or "{}")]]
    plot_curves(current, results_dir / f"{BUDGET}.png", [TASK], METHODS,
                panel_title=lambda task, n: f"{task}, {n} demonstrations, each method on its setting")
    write_section(BUDGET, f"Stability: SLIL and GAIL to {LONG_TIMESTEPS // 1_000_000}M env steps (Fig. 13; "
                  "issue 30)", lines + _settings_lines(rows, BUDGET), path=results_dir / "RESULTS.md")


EXPERIMENTS = [
    Experiment(LAMBDA, lambda_grid, run, lambda_report, check_override, seconds_per_step=1.0,
               description=f"SLIL with lambda in {LAMBDAS} on {TASK}, {N_DEMONSTRATIONS} demonstrations (Fig. 11)",
               budget=work, variant=lambda_variant),
    Experiment(LR, lr_grid, run, lr_report, check_override, seconds_per_step=1.0,
               description=f"SLIL and GAIL across policy learning rates on {TASK} (Fig. 12)",
               budget=work, variant=lr_variant),
    Experiment(BUDGET, budget_grid, run, budget_report, check_override, seconds_per_step=1.0,
               description=f"SLIL and GAIL to {LONG_TIMESTEPS:,} env steps on {TASK} (Fig. 13)", budget=work),
]
