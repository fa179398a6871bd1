"""The cell functions of trained learners: build through ``make_learner`` (SLIL from ``slil.yml`` as RL-Zoo reads
it, like every PPO-based method), evaluate, checkpoint, reopen through ``load_learner``; plain PPO on the task's
own reward (:func:`train_ppo_cell`, the learners' ceiling) the same way, through SB3 and the safe zip format.

Every chunk of ``eval_every`` env steps starts from the last checkpoint (the first from a fresh model), with the
RNGs and training envs reseeded from the cell's seed and the chunk's index.  An uninterrupted cell therefore does
exactly what a killed and resumed one does, and both give the same numbers on CPU.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

from runner.cells import Cell
from runner.seeds import assert_disjoint, evaluation_env_seeds, training_env_seeds

CURVE = "curve.json"
#: a cell override the runner keeps for itself rather than handing it to the learner: ``gym.make`` keyword
#: arguments for the envs a cell *trains* on (e.g. ``{"terminate_when_unhealthy": false}``, the seals-style task
#: of ``imitation_protocol``).  Evaluation always runs on ``gym.make(task)`` itself.
ENV_KWARGS = "env_kwargs"


def learner_of(cell: Cell) -> Tuple[str, Dict[str, Any]]:
    """(method of ``sb3_slil.baselines.METHODS``, its hyperparameters) that a cell trains: a method of the
    interface with the cell's overrides, or a learner of the SLIL family (``sb3_slil.slil.ABLATIONS``: ``slil``,
    ``bc_only``, ``density_only``, ``slil_raw``), which is ``make_learner("slil")`` with that learner's SLIL
    kwargs under the cell's overrides.  So "slil" is one learner wherever it runs (ablation, comparison)."""
    from sb3_slil.baselines import METHODS
    from sb3_slil.slil import ABLATIONS

    kwargs = {k: v for k, v in cell.kwargs.items() if k != ENV_KWARGS}  # the runner's own (env_kwargs_of)
    if cell.method in METHODS:
        return cell.method, kwargs
    if cell.method in ABLATIONS:
        return "slil", {**ABLATIONS[cell.method], **kwargs}
    raise ValueError(f"unknown method {cell.method!r}; known: {', '.join(sorted({*METHODS, *ABLATIONS}))}")


def env_kwargs_of(cell: Cell) -> Optional[Dict[str, Any]]:
    """The cell's :data:`ENV_KWARGS` override (``gym.make`` keyword arguments of its training envs), or None.

    :raises ValueError: an override that is not a mapping of names."""
    value = dict(cell.overrides).get(ENV_KWARGS)
    if value is None:
        return None
    if not isinstance(value, dict) or not all(isinstance(k, str) and k.isidentifier() for k in value):
        raise ValueError(f"{ENV_KWARGS} must map gym.make's keyword names to values, got {value!r}")
    return dict(value) or None


def training_env(task: str, n_envs: int, normalize: Optional[Dict[str, Any]], seed: Optional[int],
                 env_kwargs: Optional[Dict[str, Any]] = None):
    """The VecEnv a cell trains on: ``sb3_slil``'s ``make_env`` (what ``make_learner`` builds from an env id), or,
    with ``env_kwargs``, the same stack (``n_envs`` copies seeded from ``seed``, VecNormalize on top) over
    ``gym.make(task, **env_kwargs)``."""
    from sb3_slil.common.vec_env import make_env

    if not env_kwargs:
        return make_env(task, n_envs, normalize, seed)
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_slil.common.spaces import check_state_space

    venv = make_vec_env(task, n_envs=n_envs, seed=seed, env_kwargs=dict(env_kwargs))
    check_state_space(venv.observation_space, task)
    return VecNormalize(venv, **normalize) if normalize is not None else venv


def _steps_a_vecenv(method: str) -> bool:
    """Whether ``method``'s learner is an SB3 algorithm, trained on a VecEnv the caller builds and seeds (the
    others, GAIL and GPRIL, build their own env from the env id)."""

    from stable_baselines3.common.base_class import BaseAlgorithm

    from sb3_slil.baselines import get_method

    return issubclass(get_method(method).learner_class(), BaseAlgorithm)


def checkpoints(workdir: Path):
    """The cell folder's checkpoint series (``sb3_slil.experts.training.ModeRun`` under ``run/``)."""
    from sb3_slil.experts.training import ModeRun

    return ModeRun(Path(workdir) / "run")


def last_checkpoint(workdir: Path) -> Path:
    """The last checkpoint folder of a cell that has one (the experiments read a finished cell's learner)."""
    latest = checkpoints(workdir).latest
    if latest is None:
        raise FileNotFoundError(f"{workdir}: no checkpoint")
    return latest


def reopen_learner(cell: Cell, checkpoint: Path, seed: Optional[int] = None, tensorboard_log: Optional[str] = None,
                   replay_buffer: bool = True):
    """The learner a cell's checkpoint folder holds (``model.zip``, ``vecnormalize.npz``, the replay buffer),
    through ``load_learner``, unpickling nothing: the one way the runner and the experiments reopen a
    checkpoint.  An SB3-algorithm learner gets the VecEnv ``make_learner`` builds for the cell (same ``n_envs``
    and VecNormalize settings), its envs seeded from ``seed`` and the checkpoint's VecNormalize statistics
    restored; GAIL and GPRIL rebuild their env from the recorded env id, with ``seed`` (None: the seed they
    saved).  A cell with :data:`ENV_KWARGS` gets its training env built with them either way (GAIL then takes
    that VecEnv in place of its env id, seeded from ``seed``, or from the cell's first training seed when None).

    :param replay_buffer: also restore the replay buffer (PWIL's SAC, GPRIL): what a chunk that trains on needs.
    """
    from sb3_slil.baselines import env_settings, load_learner
    from sb3_slil.experts.storage import restore_vecnormalize
    from sb3_slil.experts.training import restore_replay_buffer

    method, kwargs = learner_of(cell)
    env_kwargs = env_kwargs_of(cell)
    checkpoint = Path(checkpoint)
    options: Dict[str, Any] = {"device": "cpu"}
    if tensorboard_log is not None:
        options["tensorboard_log"] = tensorboard_log
    if _steps_a_vecenv(method):
        n_envs, normalize = env_settings(method, cell.task, **kwargs)
        venv = training_env(cell.task, n_envs, normalize, seed, env_kwargs)
        if normalize is not None:
            restore_vecnormalize(checkpoint / "vecnormalize.npz", venv)
        learner = load_learner(method, checkpoint / "model.zip", env=venv, **options)
    elif env_kwargs:
        # the learner restores its own VecNormalize statistics (GAIL keeps them in its zip)
        n_envs, normalize = env_settings(method, cell.task, **kwargs)
        env_seed = seed if seed is not None else training_env_seeds(cell.seed, 0, n_envs)[0]
        learner = load_learner(method, checkpoint / "model.zip",
                               env=training_env(cell.task, n_envs, normalize, env_seed, env_kwargs),
                               **({} if seed is None else {"seed": seed}), **options)
    else:
        learner = load_learner(method, checkpoint / "model.zip", **({} if seed is None else {"seed": seed}),
                               **options)
    if not _steps_a_vecenv(method):
        # GAIL's zips saved before package 96438e1 keep the observation statistics only; with norm_reward their
        # return statistics (what scales the reward it trains on) would start over each chunk, so both come from
        # the checkpoint's file too (for a newer zip the same values it holds)
        normalizer = learner.get_vec_normalize_env() if hasattr(learner, "get_vec_normalize_env") else None
        if normalizer is not None and (checkpoint / "vecnormalize.npz").is_file():
            restore_vecnormalize(checkpoint / "vecnormalize.npz", normalizer)
    if replay_buffer:
        # every chunk reopens its learner: one with a replay buffer goes on with the transitions of the chunks
        # before, as one unbroken run would
        restore_replay_buffer(learner, checkpoint)
    return learner


def _read_curve(checkpoint) -> List[Dict[str, Any]]:
    if checkpoint is None or not (checkpoint / CURVE).is_file():
        return []
    return json.loads((checkpoint / CURVE).read_text())


def _evaluation_row(learner, cell: Cell, n_eval: int, eval_seeds: List[int], train_s: float) -> Dict[str, Any]:
    from sb3_slil.experts.evaluation import evaluate_learner

    result = evaluate_learner(learner, cell.task, n_eval, eval_seeds[0], learner.get_vec_normalize_env())
    row = {"env_steps": int(learner.num_timesteps), "mean_return": round(result["mean_return"], 6),
           "scaled_return": round(result["scaled_return"], 6), "mean_length": result["mean_length"],
           "std_return": round(result["std_return"], 6), "eval_episodes": n_eval,
           "eval_seeds": f"{eval_seeds[0]}-{eval_seeds[-1]}", "train_s": round(train_s, 3)}
    if "mode_frequencies" in result:
        row["mode_frequencies"] = json.dumps(result["mode_frequencies"])
    for key in ("final_distance", "near_target"):
        if key in result:
            row[key] = round(result[key], 6)
    return row


def _train_in_chunks(cell: Cell, workdir: Path, eval_every: int, n_eval: int, n_envs: int,
                     open_learner: Callable[[int, Optional[Path], str], Any],
                     learn: Callable[[Any, int], Any],
                     save: Optional[Callable[[Any, Path], None]] = None) -> List[Dict[str, Any]]:
    """The chunk loop every trained cell shares: each chunk of ``eval_every`` env steps opens the learner (fresh,
    or from the last checkpoint) with env seeds from (cell seed, chunk), trains to the chunk's end, evaluates and
    checkpoints model, VecNormalize statistics and the curve together.

    :param open_learner: ``open_learner(train_seed, checkpoint or None, tensorboard_dir)`` -> a learner ready
        to train, its envs seeded from ``train_seed``.
    :param learn: ``learn(learner, env_steps)`` trains that many more env steps.
    :param save: ``save(learner, model_path)`` writes what the next chunk's ``open_learner`` reads back; default
        the learner's own ``save``.
    """
    import functools
    import time

    eval_seeds = evaluation_env_seeds(cell.seed, n_eval)
    run = checkpoints(workdir)
    curve = _read_curve(run.latest)
    tensorboard = str(Path(workdir) / "tb")
    while not curve or curve[-1]["env_steps"] < cell.timesteps:
        chunk = len(curve)
        train_seeds = training_env_seeds(cell.seed, chunk, n_envs)
        assert_disjoint(train_seeds, eval_seeds)
        learner = open_learner(train_seeds[0], run.latest, tensorboard)
        start = time.perf_counter()
        target = min(cell.timesteps, (chunk + 1) * eval_every)
        learn(learner, max(target - learner.num_timesteps, 1))
        train_s = time.perf_counter() - start + (curve[-1]["train_s"] if curve else 0.0)
        curve.append(_evaluation_row(learner, cell, n_eval, eval_seeds, train_s))
        run.save_checkpoint(learner, extra={CURVE: json.dumps(curve, indent=1)},
                            save=learner.save if save is None else functools.partial(save, learner))
        env = learner.get_env() if hasattr(learner, "get_env") else getattr(learner, "env", None)
        if env is not None:
            env.close()
    return curve


def _reseed(model, seed: int) -> None:
    """Every chunk starts alike, fresh or resumed: RNGs and env seeds from (seed, chunk), envs reset by learn()."""
    model.set_random_seed(seed)
    model._last_obs = None


def train_learner_cell(cell: Cell, workdir: Path, eval_every: int, n_eval: int) -> List[Dict[str, Any]]:
    """Train one cell to ``cell.timesteps`` env steps and return its learning curve (one row per evaluation),
    resuming from the cell folder's last checkpoint.  Every learner is built by ``make_learner`` and reopened by
    :func:`reopen_learner` (``load_learner``): a method of ``sb3_slil.baselines.METHODS`` or a learner of the SLIL
    family (:func:`learner_of`), ``cell.kwargs`` its hyperparameters over the task's settings.  SB3-algorithm
    learners get the VecEnv ``make_learner`` would build, seeded per chunk; the others (GAIL, GPRIL) rebuild
    theirs from the env id with the chunk's seed.  An :data:`ENV_KWARGS` override changes the training envs only
    (:func:`training_env`; GAIL is then handed the VecEnv); evaluation stays on ``gym.make(cell.task)``.

    :param cell: the run (task, method, seed, budget, overrides).
    :param workdir: the cell's folder: checkpoints (model, VecNormalize statistics, replay buffer and the curve so
        far, switched together), TensorBoard logs under ``tb/``.
    :param eval_every: env steps between evaluations (and checkpoints).
    :param n_eval: evaluation episodes, on env seeds no training run uses (:mod:`runner.seeds`).
    """
    from sb3_slil.baselines import env_settings, make_learner
    from sb3_slil.experts.training import save_replay_buffer

    method, kwargs = learner_of(cell)
    env_kwargs = env_kwargs_of(cell)
    n_envs, normalize = env_settings(method, cell.task, **kwargs)
    sb3_algorithm = _steps_a_vecenv(method)

    def open_learner(seed: int, latest: Optional[Path], tensorboard: str):
        if latest is not None:
            learner = reopen_learner(cell, latest, seed, tensorboard)
        elif sb3_algorithm or env_kwargs:
            # GAIL takes a VecEnv as well as an env id: with env_kwargs it gets the one built with them
            learner = make_learner(method, training_env(cell.task, n_envs, normalize, seed, env_kwargs),
                                   n_demonstrations=cell.n_demonstrations, seed=seed, device="cpu",
                                   tensorboard_log=tensorboard, **kwargs)
        else:
            learner = make_learner(method, cell.task, n_demonstrations=cell.n_demonstrations, seed=seed,
                                   device="cpu", tensorboard_log=tensorboard, **kwargs)
        if sb3_algorithm:
            _reseed(learner, seed)
        return learner

    def learn(learner, steps: int):
        if sb3_algorithm:
            return learner.learn(steps, reset_num_timesteps=False, tb_log_name=method)
        return learner.learn(steps)

    def save(learner, path: Path) -> None:
        learner.save(path)
        save_replay_buffer(learner, path.parent)

    return _train_in_chunks(cell, workdir, eval_every, n_eval, n_envs, open_learner, learn, save)


def _whole_budget_progress(model, budget: int):
    """``model._update_current_progress_remaining`` counted over the whole cell budget.  SB3 computes a
    schedule's progress from each ``learn`` call's own total (``1 - t / T_chunk``), so a cell trained chunk by
    chunk would restart a linear schedule (RL-Zoo's ``lin_<x>``) at every chunk; one unbroken
    ``learn(budget)`` computes ``1 - t / budget``, and so does this."""

    def update(num_timesteps: int, _chunk_total: int) -> None:
        type(model)._update_current_progress_remaining(model, num_timesteps, budget)

    return update


def train_ppo_cell(cell: Cell, workdir: Path, eval_every: int, n_eval: int, policy: str, kwargs: Dict[str, Any],
                   n_envs: int, normalize: Optional[Dict[str, Any]]) -> List[Dict[str, Any]]:
    """Plain SB3 PPO on the task's own reward (no imitation: the learner's ceiling), trained, evaluated,
    checkpointed and resumed in chunks as every learner cell is (:func:`_train_in_chunks`).

    Checkpoints are SB3 zips with their plain-JSON description (``safe_zip.save_model``), reopened with
    ``safe_zip.load_model`` (unpickling nothing) on a fresh VecEnv whose VecNormalize statistics, reward
    statistics included, are restored from the checkpoint.  Evaluation is :func:`_evaluation_row`'s: the true
    reward of a fresh env, observations normalized by the training statistics (frozen), so a VecNormalize with
    ``norm_reward`` changes what PPO is trained on, never what is reported.

    :param policy: PPO's policy (``"MlpPolicy"``).
    :param kwargs: PPO's keyword arguments as RL-Zoo hands them (schedules already built, ``policy_kwargs`` a
        dict).
    :param n_envs: envs of the training VecEnv.
    :param normalize: VecNormalize kwargs, or None for none.
    """
    from stable_baselines3 import PPO

    from sb3_slil.common.safe_zip import load_model, save_model
    from sb3_slil.common.vec_env import make_env
    from sb3_slil.experts.storage import restore_vecnormalize

    def open_learner(seed: int, latest: Optional[Path], tensorboard: str):
        venv = make_env(cell.task, n_envs, normalize, seed)
        if latest is None:
            learner = PPO(policy, venv, seed=seed, device="cpu", tensorboard_log=tensorboard, **kwargs)
        else:
            if normalize is not None:
                restore_vecnormalize(latest / "vecnormalize.npz", venv)
            learner = load_model(PPO, latest / "model.zip", env=venv, device="cpu", tensorboard_log=tensorboard)
        _reseed(learner, seed)
        return learner

    def learn(learner, steps: int):
        # an instance attribute for this call only: the checkpoint written after it must not carry it
        learner._update_current_progress_remaining = _whole_budget_progress(learner, cell.timesteps)
        try:
            return learner.learn(steps, reset_num_timesteps=False, tb_log_name=cell.method)
        finally:
            del learner._update_current_progress_remaining

    def save(learner, path: Path) -> None:
        save_model(learner, path)

    return _train_in_chunks(cell, workdir, eval_every, n_eval, n_envs, open_learner, learn, save)


def train_bc_cell(cell: Cell, n_eval: int, epochs: int) -> Dict[str, Any]:
    """The library's BC (``make_learner("bc")``: ``imitation`` BC, 70/30 split, best validation epoch) on the
    cell's demonstrations, ``cell.kwargs`` its hyperparameters (as ``benchmarks/tune.py``'s BC trial hands them
    over); one evaluation row (BC steps no env).

    :param epochs: the epochs of a cell whose overrides name none (a tuned entry's ``n_epochs`` wins)."""
    from sb3_slil.baselines import make_learner

    learner = make_learner("bc", cell.task, n_demonstrations=cell.n_demonstrations, seed=cell.seed, device="cpu",
                           **{"n_epochs": epochs, **cell.kwargs}).learn(0)
    row = _evaluation_row(learner, cell, n_eval, evaluation_env_seeds(cell.seed, n_eval), 0.0)
    del row["train_s"]
    return row


def check_slil_override(key: str, value: Any) -> None:
    """Refuse an override that SLIL (or PPO beneath it) does not take, before any cell runs."""
    import inspect

    from stable_baselines3 import PPO

    from sb3_slil import SLIL

    known = {"n_envs", "normalize"}
    for cls in (SLIL, PPO):
        known |= set(inspect.signature(cls.__init__).parameters) - {"self", "policy", "env", "kwargs",
                                                                   "ppo_kwargs", "_init_setup_model"}
    if key not in known:
        raise ValueError(f"SLIL takes no argument {key!r}; it takes: {', '.join(sorted(known))}")
    if key == "reward":  # a typo would otherwise fail every cell, one by one, only when it runs
        from sb3_slil.rewards import check_reward_mode

        check_reward_mode(value)
