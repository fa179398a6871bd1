"""Tune every imitation method the same way: one Optuna study per method and task, in a sqlite file kept in the
repository, each trial trained by the runner's own cell code and scored by its scaled return on env seeds that no
training used, with the task's true reward.

    python benchmarks/tune.py run --method METHOD [--task Walker2d-v4] [--n-demonstrations 4]
                              [--n-trials N] [--max-total-trials N] [--timesteps 200000] [--eval-every 50000]
                              [--eval-episodes 10] [--n-startup-trials 10] [--sampler-seed S]
                              [--study NAME] [--storage URL]
    python benchmarks/tune.py show --method METHOD [...]
    python benchmarks/tune.py write --method METHOD [--entry Walker2d-v4-tuned] [--force] [...]

METHOD is one of slil, kde, dril, pwil_ppo, gail, bc (:data:`METHODS`).  The study is
``benchmarks/results/studies/<method>-<task>-n<demonstrations>.db`` (``--study`` renames it, ``--storage`` takes
any Optuna RDB URL); several processes may add trials to one study at once, and a rerun goes on with it.

A trial.  The method's sampler (:data:`sb3_slil.zoo.METHOD_SAMPLERS`: its own knobs and the learner's — network
size and activation, log σ₀, learning rate, batch size, epochs — plus VecNormalize's ``norm_reward`` where the
method's reward passes through it) draws the hyperparameters; the trial is then a runner cell
(:func:`runner.train.train_learner_cell`, what the comparison trains too: ``make_learner`` over the task's
``slil.yml`` settings, ``--n-demonstrations`` demonstrations, ``--timesteps`` env steps in chunks of
``--eval-every``).  After each chunk the learner is scored by ``evaluate_learner``: ``--eval-episodes``
deterministic episodes on the env seeds :func:`runner.seeds.evaluation_env_seeds` gives the trial's cell seed
(``FIRST_SEED + trial number``; those blocks are above every training env seed of every cell, and no experiment
uses these cell seeds), with the task's own reward, as a scaled return (expert 1, uniform random 0).  The last
evaluation is the trial's value.  Each evaluation is reported to Optuna's ``MedianPruner``, which stops a trial
below the median of the trials before it at the same evaluation (RL-Zoo's settings: after
``--n-startup-trials`` trials, and from evaluation ``n_evaluations // 3`` on); the sampler is TPE
(multivariate, as RL-Zoo's), random for the first ``--n-startup-trials`` trials.  A trial whose training raises
``ValueError`` or ``AssertionError`` (NaNs from a wild learning rate, a setting its learner refuses) is pruned,
as RL-Zoo does, with the error kept as a trial attribute.  BC steps no env: its trial is one fit and one
evaluation.

A killed trial.  The study's trials send a heartbeat; a trial whose process died (no heartbeat for
:data:`GRACE_PERIOD` seconds) is marked failed by the next process that opens the study or starts a trial, and a
stopped run (Ctrl-C, SIGTERM) marks its trial failed at once.  Failed trials do not count towards
``--max-total-trials`` and the sampler ignores them, so a killed trial costs its compute and nothing else; its
cell folder under ``$SB3_SLIL_CACHE/tuning`` is left behind.  The next ``run`` first queues a killed trial's
settings again, as a new trial (its own number and seeds, ``retry_of`` the first one's number), at most
:data:`MAX_RETRIES` times a setting (``--no-retry``: not at all), so a session's end does not throw away what the
sampler drew (from DRIL's study on; GAIL's and SLIL's failed trials were not rerun).  A study remembers the
protocol it was made with (task, demonstrations, env steps, evaluations) and refuses to go on under another, so
that every trial of it had the same budget.

A named search.  ``--search NAME`` tunes the method over a wider space than its own sampler's
(:data:`sb3_slil.zoo.SEARCH_SAMPLERS`; GAIL's ``grad-penalty`` adds its discriminator's gradient-penalty
coefficient), in a study of its own (``<method>-<task>-n<demonstrations>-<search>``) whose winner is written
as ``<task>-<search>-tuned``: a study keeps the space its trials were drawn from.

Writing the winner.  ``write`` puts the best complete trial's hyperparameters, over the base settings it trained
on (the task's ``slil.yml`` entry, without SLIL's own keys for a method that drops them), into
``sb3_slil/data/hyperparams/<method>.yml`` as the named entry ``<task>-tuned`` (``--entry``), beside the task's
own entry, which stays as it was; ``make_learner(method, env, **entry_hyperparams(method, "Walker2d-v4-tuned"))``
(:func:`sb3_slil.common.zoo_config.entry_hyperparams`) builds that learner, and the same dict is a runner cell's
overrides.  A file the method has no RL-Zoo config in (kde, gail, bc) is created for its named entries.

Why not RL-Zoo's own optimizer (``python -m rl_zoo3.train --algo METHOD --env Walker2d-v4 -optimize
--storage ... --study-name ...``; RL-Zoo 2.3's ``ExperimentManager.objective`` and
``hyperparameters_optimization``, ``callbacks.TrialEvalCallback``).  Hooks in :mod:`sb3_slil.zoo` would have to
replace ``objective`` whole, because:

- its score is ``TrialEvalCallback``'s ``EvalCallback`` mean of raw returns on an eval env that ``create_envs``
  builds with ``make_vec_env(seed=self.seed)``, the seed of the training env, whose first env it therefore
  replays episode for episode: the episodes are not unseen, and the value is no scaled return (comparable across
  methods and with RESULTS.md only after rescaling);
- VecNormalize's settings are read once from the config (``_preprocess_normalization``) before any trial, so a
  sampler cannot choose ``norm_reward``: a ``normalize`` key it returns goes to the algorithm's constructor;
  log σ₀ is possible there (``policy_kwargs``), and :func:`sb3_slil.zoo.sample_learner_params` samples it;
- the model is ``ALGOS[algo](env=..., **kwargs)`` trained by ``model.learn(callback=TrialEvalCallback)``: an SB3
  ``BaseAlgorithm``, which GAIL (``imitation``'s trainer around a PPO generator) and BC are not, so two of the
  methods could not be tuned at all;
- it hands Optuna the storage URL as a string, so trials send no heartbeat: a killed trial stays RUNNING for
  ever, and ``--max-total-trials`` counts RUNNING trials, so each kill would use up budget;
- trials are unseeded (``seed=None``) and train on ``n_demonstrations`` only through ``-params``.

So this driver reuses what RL-Zoo's optimizer is made of — its PPO sampler (inside every method's sampler), its
TPE sampler and median-pruner settings, its ``--n-trials`` / ``--max-total-trials`` semantics — around the
runner's training and evaluation, which every method shares.  SAC's PWIL (``pwil``) is left out of this first
pass: one 200k-step trial is about 1.5 CPU-hours here (8 times a PPO env step, the registry's ``cost``), and
its SAC learner has none of the PPO knobs the others are tuned on (rollouts, epochs), so its study would be
neither cheap nor the same search.  GPRIL (``gpril``) is left out too: its learner is its own (a policy fitted to
the likelihood of expert pairs and of its predecessor models' samples, no PPO), so RL-Zoo's PPO sampler has
nothing to tune in it and no sampler of its knobs has been written; it is in neither the studies nor the tuned
comparison.
"""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import datetime
import json
import shutil
import signal
import sys
import textwrap
import threading
import time
import warnings
from collections import Counter
from functools import lru_cache, partial
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional

from runner.cells import Cell
from runner.provenance import NAMED_SUFFIX
from runner.seeds import BLOCK, MAX_SEED, evaluation_env_seeds, training_env_seeds

BENCHMARKS = Path(__file__).resolve().parent
REPOSITORY = BENCHMARKS.parent
STUDIES = BENCHMARKS / "results" / "studies"

#: the methods tuned here, each with its sampler in sb3_slil.zoo (SAC's PWIL and GPRIL left out: see the docstring)
METHODS = ("slil", "kde", "dril", "pwil_ppo", "gail", "bc")
#: the comparison's methods left out of tuning, with the refusal's reason
NOT_TUNED_WHY = {"pwil": " (SAC's PWIL is left out of the first pass: see benchmarks/tune.py)",
                 "gpril": " (GPRIL has no PPO to tune and no sampler of its own: see benchmarks/tune.py)"}
#: the experiment name of a trial's cell (the cell folder's name only; trials write no result rows)
EXPERIMENT = "tuning"
#: trial n trains as cell seed FIRST_SEED + n: no experiment uses these seeds, so a trial never evaluates on the
#: episodes that a comparison cell (seeds 0-2) is scored on
FIRST_SEED = 500
#: seconds between a running trial's heartbeats, and without one after which a trial counts as dead
HEARTBEAT_INTERVAL, GRACE_PERIOD = 60, 300
#: what a study's value is, kept in the study so that a study made otherwise (RL-Zoo's -optimize) is refused
OBJECTIVE = "scaled return, deterministic, true reward, unseen env seeds (benchmarks/tune.py)"


class TuningError(Exception):
    """Bad input or a study that does not fit the command (one line for the CLI)."""


@dataclasses.dataclass(frozen=True)
class Protocol:
    """What every trial of a study is: the method, the task, the demonstrations, the budget and the evaluations."""

    method: str
    task: str = "Walker2d-v4"
    n_demonstrations: Optional[int] = 4
    timesteps: int = 200_000
    eval_every: int = 50_000
    eval_episodes: int = 10
    #: a named wider search space of the method (:data:`sb3_slil.zoo.SEARCH_SAMPLERS`), None: its own sampler
    search: Optional[str] = None

    def __post_init__(self):
        if self.method not in METHODS:
            why = NOT_TUNED_WHY.get(self.method, "")
            raise TuningError(f"method {self.method!r} is not tuned here{why}; tuned: {', '.join(METHODS)}")
        for name in ("timesteps", "eval_every", "eval_episodes"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise TuningError(f"{name} must be a positive whole number, got {value!r}")
        if self.eval_episodes > BLOCK:
            raise TuningError(f"eval_episodes must be at most {BLOCK} (a cell's block of evaluation env seeds)")
        from sb3_slil.tasks import TASKS

        if self.task not in TASKS:  # only a paper task has the expert and random returns a scaled return needs
            raise TuningError(f"task {self.task!r} is none of the paper's tasks: {', '.join(TASKS)}")
        if self.search is not None:
            from sb3_slil.zoo import SEARCH_SAMPLERS

            known = sorted(name for method, name in SEARCH_SAMPLERS if method == self.method)
            if self.search not in known:
                raise TuningError(f"search {self.search!r}: {self.method} has "
                                  + (f"the searches {', '.join(known)}" if known else "no search but its own"))

    @property
    def evaluations(self) -> List[int]:
        """The env steps a trial is evaluated at (a chunk of the runner each), the last one its budget."""
        if self.method == "bc":
            return [0]
        points = list(range(self.eval_every, self.timesteps, self.eval_every))
        return points + [self.timesteps]

    def default_study(self) -> str:
        from sb3_slil.common.paths import slug

        demos = "all" if self.n_demonstrations is None else self.n_demonstrations
        return f"{self.method}-{slug(self.task)}-n{demos}{self._search_suffix}"

    def default_entry(self) -> str:
        return f"{self.task}{self._search_suffix}{NAMED_SUFFIX}"

    @property
    def _search_suffix(self) -> str:
        """What a named search adds to the study's and the entry's default names."""
        return "" if self.search is None else f"-{self.search}"

    def attrs(self) -> Dict[str, Any]:
        """The protocol as a study stores it; ``search`` only when there is one, so that the studies made before
        searches existed still match theirs."""
        attrs = dataclasses.asdict(self)
        if self.search is None:
            del attrs["search"]
        return {**attrs, "objective": OBJECTIVE}


def default_storage(study: str) -> str:
    return f"sqlite:///{STUDIES / f'{study}.db'}"


# ------------------------------------------------------------------------------------------------ sampling
@lru_cache(maxsize=None)
def _n_actions(task: str) -> int:
    import gymnasium as gym
    import numpy as np

    env = gym.make(task)
    try:
        space = env.action_space
        return int(np.prod(space.shape)) if space.shape else int(space.n)
    finally:
        env.close()


def normalizes_reward(method: str) -> bool:
    """Whether VecNormalize's ``norm_reward`` reaches ``method``'s reward: not for BC (no env) nor for the SLIL
    family, which scores its reward after the rollout and switches reward normalization off (the VecNormalize
    would see the env's reward, not the density reward)."""
    from sb3_slil import SLIL
    from sb3_slil.baselines import get_method

    row = get_method(method)
    return row.env_settings is not None and not issubclass(row.learner_class(), SLIL)


def to_json(hyperparams: Dict[str, Any]) -> Dict[str, Any]:
    """Sampled hyperparameters as JSON data (a cell's overrides, a trial attribute, a YAML entry):
    ``policy_kwargs`` in RL-Zoo's string form, which every builder reads without ``eval``."""
    from sb3_slil.common.zoo_config import format_policy_kwargs

    data = dict(hyperparams)
    if isinstance(data.get("policy_kwargs"), dict):
        data["policy_kwargs"] = format_policy_kwargs(data["policy_kwargs"])
    try:
        return json.loads(json.dumps(data, allow_nan=False))
    except (TypeError, ValueError) as exc:
        raise TuningError(f"sampled hyperparameters are not JSON data: {exc}") from None


def sample_hyperparams(trial, method: str, task: str, search: Optional[str] = None) -> Dict[str, Any]:
    """One trial's hyperparameters for ``method`` on ``task``, as JSON data: the method's sampler in
    :data:`sb3_slil.zoo.METHOD_SAMPLERS` (or the named ``search``'s in :data:`sb3_slil.zoo.SEARCH_SAMPLERS`;
    RL-Zoo's signature, with the VecEnv's ``n_envs`` that ``make_learner`` builds), plus ``normalize``
    (:func:`sb3_slil.zoo.sample_normalize`) where the reward passes through VecNormalize."""
    from sb3_slil.baselines import env_settings
    from sb3_slil.zoo import METHOD_SAMPLERS, SEARCH_SAMPLERS, sample_normalize

    n_envs, _ = env_settings(method, task)
    sampler = METHOD_SAMPLERS[method] if search is None else SEARCH_SAMPLERS[method, search]
    params = sampler(trial, _n_actions(task), n_envs, {})
    if normalizes_reward(method):
        params["normalize"] = sample_normalize(trial)
    return to_json(params)


# ----------------------------------------------------------------------------------------------- objective
def trial_seed(number: int) -> int:
    seed = FIRST_SEED + int(number)
    if seed >= MAX_SEED:
        raise TuningError(f"trial {number}: cell seeds stop at {MAX_SEED - 1}; start another study")
    return seed


#: a trial's wall-clock limit in minutes (``run --trial-minutes``, the same for every method): a trial still
#: training past it is pruned, so that it counts towards the budget of trials but costs no more.  RL-Zoo's PPO
#: sampler draws learning rates up to 1 and 8-sample minibatches with up to 20 epochs: on this machine (2 cores,
#: two trials at once) such SLIL trials ran 32-77 minutes and scored about 0, while the longest trial of GAIL's
#: study took 17 minutes and SLIL's longest useful one (0.58) 36.  Trials before the limit existed kept running.
TRIAL_MINUTES = 60.0
#: how many times the settings of a stopped trial are run again (:func:`queue_stopped`)
MAX_RETRIES = 2


class _TimeUp(BaseException):
    """The trial's wall-clock limit passed (raised by SIGALRM wherever the trial is).  A BaseException, as
    KeyboardInterrupt is, so that no ``except Exception`` on the way (a file reader that turns any error into
    a one-line input error) takes it for an error of its own: under load the alarm once fired while the
    demonstrations were being read, and the trial failed as a bad file instead of being pruned."""


@contextlib.contextmanager
def _time_limit(minutes: Optional[float]):
    """Raise :class:`_TimeUp` in the block once ``minutes`` have passed (none: no limit).  Only the main thread
    can take signals, so elsewhere (Optuna's ``n_jobs`` threads) there is no limit."""
    if not minutes or threading.current_thread() is not threading.main_thread():
        yield
        return

    def time_up(_signum, _frame):
        raise _TimeUp()

    previous = signal.signal(signal.SIGALRM, time_up)
    signal.setitimer(signal.ITIMER_REAL, minutes * 60)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _progress(message: str) -> None:
    print(f"tune.py: {message}", flush=True)


def objective(trial, protocol: Protocol, workdir_root: Path, keep: bool = False,
              sample: Optional[Callable[..., Dict[str, Any]]] = None,
              trial_minutes: Optional[float] = TRIAL_MINUTES) -> float:
    """Train and score one trial (the module docstring says how); its value is the last evaluation's scaled
    return.  Records as trial attributes: ``hyperparams`` (what ``make_learner`` got, JSON), ``seed`` (the cell
    seed), ``eval_env_seeds`` (first, last), ``train_env_seeds`` (every training env's seed), ``curve`` ((env
    steps, scaled return) per evaluation), ``mean_return``, ``train_s`` (the trial's seconds), ``learn_s``
    (the runner's training seconds), ``trial_minutes`` (its time limit) and, for a pruned error or a trial past
    its time limit, ``error``.

    :param workdir_root: the trial's cell folder goes beneath it (deleted afterwards unless ``keep``).
    :param sample: ``sample(trial, method, task)`` -> hyperparameters; default :func:`sample_hyperparams` over
        the protocol's search (tests shrink the learner through it).
    :param trial_minutes: the trial is pruned once it has run this long (None: no limit); :data:`TRIAL_MINUTES`.
    """
    import optuna

    sample = sample or partial(sample_hyperparams, search=protocol.search)
    hyperparams = sample(trial, protocol.method, protocol.task)
    seed = trial_seed(trial.number)
    eval_seeds = evaluation_env_seeds(seed, protocol.eval_episodes)
    trial.set_user_attr("hyperparams", hyperparams)
    trial.set_user_attr("seed", seed)
    trial.set_user_attr("eval_env_seeds", [eval_seeds[0], eval_seeds[-1]])
    trial.set_user_attr("trial_minutes", trial_minutes)
    start = time.perf_counter()
    workdir = Path(workdir_root) / f"trial-{trial.number}"
    try:
        with _time_limit(trial_minutes):
            if protocol.method == "bc":
                return _bc_trial(trial, protocol, hyperparams, seed, eval_seeds)
            return _trained_trial(trial, protocol, hyperparams, seed, workdir, start)
    except optuna.TrialPruned:
        raise
    except _TimeUp:
        message = f"still training after {trial_minutes:g} minutes, the trials' time limit"
        trial.set_user_attr("error", message)
        _progress(f"trial {trial.number} pruned: {message}")
        raise optuna.TrialPruned(message) from None
    except (AssertionError, ValueError) as exc:
        # RL-Zoo's rule (ExperimentManager.objective): a sampled setting that blows up (NaN actions from a wild
        # learning rate) or that the learner refuses is pruned, not a failure that stops the study
        message = (str(exc).strip().splitlines() or [type(exc).__name__])[0][:300]
        trial.set_user_attr("error", f"{type(exc).__name__}: {message}")
        _progress(f"trial {trial.number} pruned by an error: {type(exc).__name__}: {message}")
        raise optuna.TrialPruned(message) from exc
    finally:
        trial.set_user_attr("train_s", round(time.perf_counter() - start, 1))
        if not keep:
            shutil.rmtree(workdir, ignore_errors=True)


def _bc_trial(trial, protocol: Protocol, hyperparams, seed: int, eval_seeds: List[int]) -> float:
    from sb3_slil.baselines import make_learner
    from sb3_slil.experts.evaluation import evaluate_learner

    learner = make_learner("bc", protocol.task, n_demonstrations=protocol.n_demonstrations, seed=seed,
                           device="cpu", **hyperparams).learn(0)
    result = evaluate_learner(learner, protocol.task, protocol.eval_episodes, eval_seeds[0],
                              learner.get_vec_normalize_env())
    value = float(result["scaled_return"])
    trial.set_user_attr("train_env_seeds", [])
    trial.set_user_attr("curve", [[0, value]])
    trial.set_user_attr("mean_return", result["mean_return"])
    _progress(f"trial {trial.number}: BC, {hyperparams.get('n_epochs')} epochs: scaled return {value:.3f} "
              f"(return {result['mean_return']:.1f}, length {result['mean_length']:.0f})")
    return value


def _trained_trial(trial, protocol: Protocol, hyperparams, seed: int, workdir: Path, start: float) -> float:
    import optuna

    from runner.train import train_learner_cell
    from sb3_slil.baselines import env_settings

    n_envs, _ = env_settings(protocol.method, protocol.task, **hyperparams)
    points = protocol.evaluations
    trial.set_user_attr("train_env_seeds", sorted({s for chunk in range(len(points))
                                                   for s in training_env_seeds(seed, chunk, n_envs)}))
    cell = Cell.make(EXPERIMENT, protocol.task, protocol.method, protocol.n_demonstrations, seed, points[0],
                     hyperparams)
    value = float("nan")
    for step, target in enumerate(points, 1):
        # the runner's chunk loop goes on from the folder's last checkpoint: one more chunk a call, so that
        # Optuna sees every evaluation as it comes
        curve = train_learner_cell(dataclasses.replace(cell, timesteps=target), workdir, protocol.eval_every,
                                   protocol.eval_episodes)
        row = curve[-1]
        value = float(row["scaled_return"])
        trial.set_user_attr("curve", [[r["env_steps"], r["scaled_return"]] for r in curve])
        trial.set_user_attr("mean_return", row["mean_return"])
        trial.set_user_attr("learn_s", row["train_s"])  # training alone, without evaluations and reopening
        trial.report(value, step)
        _progress(f"trial {trial.number}: {row['env_steps']:,}/{protocol.timesteps:,} env steps: scaled return "
                  f"{value:.3f} (return {row['mean_return']:.1f}, length {row['mean_length']:.0f}), "
                  f"{(time.perf_counter() - start) / 60:.1f} min")
        if trial.should_prune():
            raise optuna.TrialPruned(f"scaled return {value:.3f} at {row['env_steps']:,} env steps is below the "
                                     "median of the earlier trials there")
    return value


# ------------------------------------------------------------------------------------------------- studies
def open_study(protocol: Protocol, study: Optional[str] = None, storage: Optional[str] = None,
               n_startup_trials: int = 10, sampler_seed: Optional[int] = None, create: bool = True):
    """The study (made when ``create`` and absent), with RL-Zoo's sampler and pruner settings, heartbeats on,
    and the trials of dead processes marked failed.

    :raises TuningError: the study does not exist (``create=False``), or was made with another protocol or by
        another program.
    """
    import optuna
    from optuna.samplers import TPESampler

    study = study or protocol.default_study()
    storage = storage or default_storage(study)
    if storage.startswith("sqlite:///"):
        path = Path(storage[len("sqlite:///"):])
        if not create and not path.is_file():
            raise TuningError(f"{path}: no study file (run `python benchmarks/tune.py run` first)")
        path.parent.mkdir(parents=True, exist_ok=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        rdb = optuna.storages.RDBStorage(storage, engine_kwargs={"connect_args": {"timeout": 60}}
                                         if storage.startswith("sqlite") else None,
                                         heartbeat_interval=HEARTBEAT_INTERVAL, grace_period=GRACE_PERIOD)
        sampler = TPESampler(n_startup_trials=n_startup_trials, seed=sampler_seed, multivariate=True)
    pruner = optuna.pruners.MedianPruner(n_startup_trials=n_startup_trials,
                                         n_warmup_steps=len(protocol.evaluations) // 3)
    if not create and study not in optuna.study.get_all_study_names(rdb):
        raise TuningError(f"{storage}: no study {study!r}")
    handle = optuna.create_study(storage=rdb, study_name=study, sampler=sampler, pruner=pruner,
                                 direction="maximize", load_if_exists=True)
    made_with = handle.user_attrs.get("protocol")
    if made_with is None:
        if handle.trials:
            raise TuningError(f"study {study!r} in {storage} was not made by benchmarks/tune.py (its values are "
                              f"not {OBJECTIVE}); name another study")
        handle.set_user_attr("protocol", protocol.attrs())
    elif made_with != protocol.attrs():
        differ = ", ".join(f"{k}={made_with.get(k)!r} there, {v!r} here" for k, v in protocol.attrs().items()
                           if made_with.get(k) != v)
        raise TuningError(f"study {study!r} was made with another protocol ({differ}): every trial of a study has "
                          "the same budget and search space, so name another study")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        optuna.storages.fail_stale_trials(handle)
    return handle


def counts(study) -> Dict[str, int]:
    from optuna.trial import TrialState

    states = [t.state for t in study.get_trials(deepcopy=False)]
    return {s.name.lower(): states.count(s) for s in (TrialState.COMPLETE, TrialState.PRUNED, TrialState.FAIL,
                                                      TrialState.RUNNING)}


def queue_stopped(study, max_retries: int = MAX_RETRIES) -> List[int]:
    """Queue again the settings of each failed trial, so that they run before the sampler draws new ones: a trial
    only fails when its process is stopped or dies (an error prunes it), so its settings were drawn and never
    scored.  A retry is a new trial (its own number, hence its own seeds) with ``retry_of``, the first trial's
    number; one setting is queued at most ``max_retries`` times, so a setting that kills its process every time
    stops being retried.  Returns the numbers of the trials whose settings were queued."""
    from optuna.trial import TrialState

    trials = study.get_trials(deepcopy=False)
    # the first trial of a setting -> its retries, waiting ones included
    tries = Counter(t.user_attrs["retry_of"] for t in trials if t.user_attrs.get("retry_of") is not None)
    settled = {t.user_attrs.get("retry_of", t.number) for t in trials
               if t.state in (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING, TrialState.WAITING)}
    queued = []
    for trial in reversed(trials):  # a setting's latest failure names it
        first = trial.user_attrs.get("retry_of", trial.number)
        if trial.state != TrialState.FAIL or not trial.params or first in settled \
                or tries[first] >= max_retries:
            continue
        study.enqueue_trial(trial.params, user_attrs={"retry_of": first})
        tries[first] += 1
        settled.add(first)
        queued.append(trial.number)
    return sorted(queued)


def run(protocol: Protocol, n_trials: Optional[int] = None, max_total_trials: Optional[int] = None,
        study: Optional[str] = None, storage: Optional[str] = None, n_startup_trials: int = 10,
        sampler_seed: Optional[int] = None, keep: bool = False,
        sample: Optional[Callable[..., Dict[str, Any]]] = None, trial_minutes: Optional[float] = TRIAL_MINUTES,
        retry_stopped: bool = True):
    """Add trials to the study: ``n_trials`` in this process, and (with ``max_total_trials``) none once the study
    holds that many complete, pruned or running ones, as RL-Zoo's ``--n-trials`` and ``--max-total-trials``;
    each trial pruned past ``trial_minutes`` (:data:`TRIAL_MINUTES`); with ``retry_stopped``, the settings of
    failed trials first (:func:`queue_stopped`).  Returns the study."""
    from optuna.study import MaxTrialsCallback
    from optuna.trial import TrialState

    from sb3_slil.common.paths import cache_dir

    handle = open_study(protocol, study, storage, n_startup_trials, sampler_seed)
    if retry_stopped:
        for number in queue_stopped(handle):
            _progress(f"trial {number} was stopped before its score: its settings are queued to run again")
    counted = (TrialState.COMPLETE, TrialState.PRUNED, TrialState.RUNNING)
    callbacks = []
    if max_total_trials is not None:
        if len(handle.get_trials(deepcopy=False, states=counted)) >= max_total_trials:
            _progress(f"study {handle.study_name} has {max_total_trials} trials already: nothing to do")
            return handle
        callbacks.append(MaxTrialsCallback(max_total_trials, states=counted))

    def report(study_, frozen) -> None:
        done = counts(study_)
        best = ""
        if done["complete"]:
            best_trial = study_.best_trial
            best = f"; best {best_trial.value:.3f} (trial {best_trial.number})"
        value = "" if frozen.value is None else f" {frozen.value:.3f}"
        _progress(f"study {study_.study_name}: trial {frozen.number} {frozen.state.name.lower()}{value} after "
                  f"{frozen.user_attrs.get('train_s', 0) / 60:.1f} min; {done['complete']} complete, "
                  f"{done['pruned']} pruned, {done['fail']} failed{best}")

    callbacks.append(report)
    workdir_root = cache_dir() / "tuning" / handle.study_name
    _progress(f"study {handle.study_name} ({storage or default_storage(handle.study_name)}): "
              f"{', '.join(f'{v} {k}' for k, v in counts(handle).items())}; each trial {protocol.method} on "
              f"{protocol.task}, {protocol.n_demonstrations or 'all'} demonstrations, {protocol.timesteps:,} env "
              f"steps, evaluated at {', '.join(f'{p:,}' for p in protocol.evaluations)}")
    handle.optimize(lambda trial: objective(trial, protocol, workdir_root, keep, sample, trial_minutes),
                    n_trials=n_trials if n_trials is not None or max_total_trials is not None else 1,
                    callbacks=callbacks, gc_after_trial=True)
    return handle


# ------------------------------------------------------------------------------------- the winner, written
def base_entry(method: str, task: str) -> Dict[str, Any]:
    """The settings a trial of ``method`` trains on before its sampled ones: the task's ``slil.yml`` entry as the
    file has it (without SLIL's own keys for a method whose builder drops them), or nothing for BC, whose
    builder reads no file."""
    import yaml

    from sb3_slil import SLIL
    from sb3_slil.baselines import get_method
    from sb3_slil.common.zoo_config import entry_key, slil_hyperparams_file, slil_only_keys

    if get_method(method).env_settings is None:
        return {}
    path = slil_hyperparams_file()
    with open(path) as handle:
        entry = dict(yaml.safe_load(handle)[entry_key(path, task)])
    if not issubclass(get_method(method).learner_class(), SLIL):
        entry = {k: v for k, v in entry.items() if k not in set(slil_only_keys())}
    return entry


def tuned_entry(protocol: Protocol, trial) -> Dict[str, Any]:
    """A trial's YAML entry: :func:`base_entry` with the trial's hyperparameters over it (a sampled ``normalize``
    stays a mapping, which RL-Zoo and :func:`sb3_slil.common.zoo_config.vecnormalize_kwargs` both read)."""
    return {**base_entry(protocol.method, protocol.task), **trial.user_attrs["hyperparams"]}


#: the first lines of a hyperparameters file made for a method's named entries (one RL-Zoo cannot train, or kde,
#: whose RL-Zoo config is slil.yml)
NEW_FILE_HEADER = """\
# {method} hyperparameters in RL-Zoo's format: named entries only (e.g. Walker2d-v4-tuned), written by
# `python benchmarks/tune.py write --method {method}`;
# make_learner("{method}", env, **entry_hyperparams("{method}", NAME)) builds one (sb3_slil.common.zoo_config).
# {why}
"""
WHY_NO_ZOO_CONFIG = {"kde": "RL-Zoo's --algo kde reads slil.yml.",
                     "gail": "RL-Zoo cannot train GAIL (no SB3 algorithm).",
                     "bc": "RL-Zoo cannot train BC (no SB3 algorithm)."}


def write_command(protocol: Protocol) -> str:
    """The command that writes (``--force``: rewrites) the protocol's entry, as the entry's first line gives it:
    a named search's entry comes from another study than the method's own, so the command names the search."""
    search = f" --search {protocol.search}" if protocol.search else ""
    return f"python benchmarks/tune.py write --method {protocol.method}{search}"


def write_best(protocol: Protocol, study: Optional[str] = None, storage: Optional[str] = None,
               entry: Optional[str] = None, force: bool = False, path: Optional[Path] = None,
               trial: Optional[int] = None, reason: Optional[str] = None) -> Path:
    """Write the study's best complete trial as entry ``entry`` (default :meth:`Protocol.default_entry`:
    ``<task>-tuned``, ``<task>-<search>-tuned`` for a named search) of the method's
    hyperparameters file (or ``path``), and link a new file into the repository's hyperparams/.  Returns the
    file.

    :param trial: write this complete trial instead of the best; ``reason`` (required then) goes into the
        entry's comment beside the best trial's number and value, so a reader sees what was passed over and why
        (e.g. a trial within the evaluation's noise of the best at a tenth of its cost)."""
    from optuna.trial import TrialState

    from sb3_slil.common.zoo_config import hyperparams_file, write_entry

    entry = entry or protocol.default_entry()
    if not entry.endswith(NAMED_SUFFIX):  # an env id, or a key RL-Zoo could read as one: not a named entry
        raise TuningError(f"--entry {entry!r}: a named entry's name ends in {NAMED_SUFFIX!r} (e.g. "
                          f"{protocol.task}{NAMED_SUFFIX}), so that nothing reads it by env id")
    handle = open_study(protocol, study, storage, create=False)
    complete = handle.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    if not complete:
        raise TuningError(f"study {handle.study_name}: no complete trial yet")
    best = top = handle.best_trial
    if (reason or "").strip() and trial in (None, top.number):
        raise TuningError(f"--reason explains a --trial other than the best ({top.number}); without one it would "
                          "be dropped")
    if trial is not None and trial != top.number:
        chosen = [t for t in complete if t.number == trial]
        if not chosen:
            raise TuningError(f"study {handle.study_name}: --trial {trial} is not a complete trial (complete: "
                              f"{', '.join(str(t.number) for t in complete)})")
        if not (reason or "").strip():
            raise TuningError(f"--trial {trial} is not the best trial ({top.number}, {top.value:.3f}): say why "
                              "with --reason, which goes into the entry's comment")
        best = chosen[0]
    done = counts(handle)
    first, last = best.user_attrs["eval_env_seeds"]
    target = Path(path) if path is not None else hyperparams_file(protocol.method)
    trial_is = (f"one BC fit on {protocol.n_demonstrations or 'all'} demonstrations of {protocol.task}"
                if protocol.method == "bc" else f"{protocol.timesteps:,} env steps on {protocol.task} with "
                                                f"{protocol.n_demonstrations or 'all'} demonstrations")
    comment = [f"Tuned {datetime.date.today().isoformat()}: the best of {done['complete']} complete and "
               f"{done['pruned']} pruned trials of study {handle.study_name}",
               f"({storage or _relative(default_storage(handle.study_name))}), each {trial_is}.",
               f"Trial {best.number}: scaled return {best.value:.3f} on {protocol.eval_episodes} deterministic "
               f"episodes with the true reward,",
               f"env seeds {first}-{last}, which no training used."]
    if best is not top:
        comment[0] = comment[0].replace("the best of", "chosen from", 1)
        comment += textwrap.wrap(f"Not the best trial: trial {top.number} scored {top.value:.3f}. Why: "
                                 f"{reason.strip()}", 110)
    if protocol.method != "bc":
        comment.append("Over the task's slil.yml entry as it was then"
                       + ("." if protocol.method in WHY_NO_ZOO_CONFIG else
                          f"; the {protocol.task} entry above is unchanged."))
    header = NEW_FILE_HEADER.format(method=protocol.method, why=WHY_NO_ZOO_CONFIG.get(protocol.method, ""))
    new = not target.exists()
    write_entry(target, entry, tuned_entry(protocol, best), comment=tuple(comment), header=header, replace=force,
                by=f"`{write_command(protocol)}` (--force)")
    if new and path is None:
        link = REPOSITORY / "hyperparams" / target.name
        if not link.exists():
            link.symlink_to(Path("..") / target.relative_to(REPOSITORY))
    return target


def _relative(storage: str) -> str:
    return storage.replace(f"sqlite:///{REPOSITORY}/", "sqlite:///")


def show(protocol: Protocol, study: Optional[str] = None, storage: Optional[str] = None) -> str:
    """One line per trial: state, value, the evaluations reached, time, hyperparameters."""
    handle = open_study(protocol, study, storage, create=False)
    lines = [f"study {handle.study_name}: " + ", ".join(f"{v} {k}" for k, v in counts(handle).items())]
    for trial in handle.get_trials(deepcopy=False):
        value = "" if trial.value is None else f"{trial.value:.3f}"
        curve = " ".join(f"{s // 1000}k:{v:.2f}" for s, v in trial.user_attrs.get("curve", []))
        error = f" error: {trial.user_attrs['error']}" if "error" in trial.user_attrs else ""
        retry = f" (retry of trial {trial.user_attrs['retry_of']})" if "retry_of" in trial.user_attrs else ""
        lines.append(f"  trial {trial.number:3d} {trial.state.name.lower():8s} {value:>6s}  [{curve}]  "
                     f"{trial.user_attrs.get('train_s', 0) / 60:.1f} min{retry}{error}  "
                     f"{json.dumps(trial.user_attrs.get('hyperparams', trial.params), sort_keys=True)}")
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------------ CLI
def _search_names() -> List[tuple]:
    from sb3_slil.zoo import SEARCH_SAMPLERS

    return sorted(SEARCH_SAMPLERS)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="tune.py", description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    commands = parser.add_subparsers(dest="command", required=True)
    shared = argparse.ArgumentParser(add_help=False)
    shared.add_argument("--method", required=True, help=f"one of {', '.join(METHODS)}")
    shared.add_argument("--task", default="Walker2d-v4")
    shared.add_argument("--n-demonstrations", type=int, default=4, help="expert trajectories (0: all bundled)")
    shared.add_argument("--timesteps", type=int, default=200_000, help="env steps a trial")
    shared.add_argument("--eval-every", type=int, default=50_000, help="env steps between a trial's evaluations")
    shared.add_argument("--eval-episodes", type=int, default=10, help="episodes an evaluation")
    shared.add_argument("--search", help="a named wider search space of the method (sb3_slil.zoo.SEARCH_SAMPLERS: "
                                         + ", ".join(f"{m} {n}" for m, n in _search_names()) + ")")
    shared.add_argument("--study", help="the study's name (default <method>-<task>-n<demonstrations>[-<search>])")
    shared.add_argument("--storage", help="an Optuna RDB URL (default sqlite:///benchmarks/results/studies/"
                                          "<study>.db)")
    go = commands.add_parser("run", parents=[shared], help="add trials to the study")
    go.add_argument("--n-trials", type=int,
                    help="trials this process runs (default 1, or up to --max-total-trials)")
    go.add_argument("--max-total-trials", type=int, help="stop once the study holds this many complete, pruned or "
                                                         "running trials")
    go.add_argument("--n-startup-trials", type=int, default=10, help="random trials before TPE, and trials "
                                                                     "before pruning starts (RL-Zoo's 10)")
    go.add_argument("--sampler-seed", type=int, help="seed of TPE (default: a fresh one, so that parallel "
                                                     "processes do not draw the same settings)")
    go.add_argument("--keep", action="store_true", help="keep each trial's cell folder")
    go.add_argument("--trial-minutes", type=float, default=TRIAL_MINUTES,
                    help=f"prune a trial still training after this many minutes (default {TRIAL_MINUTES:g}; keep "
                         "it equal across the methods' studies)")
    go.add_argument("--no-retry", action="store_true",
                    help=f"do not first run again the settings of stopped (failed) trials (each at most "
                         f"{MAX_RETRIES} times)")
    commands.add_parser("show", parents=[shared], help="list the study's trials")
    write = commands.add_parser("write", parents=[shared], help="write the best trial into the method's "
                                                                "hyperparameters file")
    write.add_argument("--entry", help="the entry's name (default <task>-tuned)")
    write.add_argument("--force", action="store_true", help="replace an entry written before")
    write.add_argument("--trial", type=int, help="write this complete trial instead of the best (needs --reason)")
    write.add_argument("--reason", help="why --trial is not the best one (goes into the entry's comment)")
    return parser


class _Stopped(KeyboardInterrupt):
    """SIGTERM, raised where the process is: Optuna then marks the running trial failed, as for Ctrl-C."""


def _stop(signum, _frame):
    raise _Stopped(signum)


def main(argv=None) -> int:
    import logging

    import optuna

    from sb3_slil.common.errors import SLILInputError

    args = build_parser().parse_args(argv)
    try:
        protocol = Protocol(args.method, args.task, args.n_demonstrations if args.n_demonstrations > 0 else None,
                            args.timesteps, args.eval_every, args.eval_episodes, args.search)
        if args.command == "run":
            for name in ("n_trials", "max_total_trials"):
                value = getattr(args, name)
                if value is not None and value < 1:
                    raise TuningError(f"--{name.replace('_', '-')} must be at least 1, got {value}")
            optuna.logging.get_logger("optuna").setLevel(logging.WARNING)  # our lines say it, shorter
            signal.signal(signal.SIGTERM, _stop)
            # one thread, as a runner worker: with torch's default (every core) a trial beside a sweep's cell
            # took both cores in turns, and that cell's chunks ran 1.6 times as long (RESULTS, "Tuning")
            import torch

            torch.set_num_threads(1)
            if args.trial_minutes <= 0:
                raise TuningError(f"--trial-minutes must be positive, got {args.trial_minutes:g}")
            run(protocol, args.n_trials, args.max_total_trials, args.study, args.storage, args.n_startup_trials,
                args.sampler_seed, args.keep, trial_minutes=args.trial_minutes,
                retry_stopped=not args.no_retry)
        elif args.command == "show":
            print(show(protocol, args.study, args.storage))
        else:
            path = write_best(protocol, args.study, args.storage, args.entry, args.force, trial=args.trial,
                              reason=args.reason)
            print(f"tune.py: wrote entry {args.entry or protocol.default_entry()} into {path}")
        return 0
    except (TuningError, SLILInputError) as exc:
        print(f"tune.py: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        signum = exc.args[0] if isinstance(exc, _Stopped) else signal.SIGINT
        print(f"tune.py: stopped by {signal.Signals(signum).name}; the trial is marked failed, and a rerun goes "
              "on with the study", file=sys.stderr)
        return 128 + signum


if __name__ == "__main__":
    sys.exit(main())
