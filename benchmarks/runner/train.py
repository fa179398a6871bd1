"""The SLIL-family cell function: train through the library exactly as RL-Zoo would, evaluate, checkpoint, resume.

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


def method_kwargs(method: str) -> Dict[str, Any]:
    """SLIL kwargs of a method of the SLIL family (``sb3_slil.slil.ABLATIONS``; ``slil`` is SLIL as it is)."""
    from sb3_slil.slil import ABLATIONS as ablations

    if method not in ablations:
        raise ValueError(f"unknown SLIL-family method {method!r}; known: {', '.join(sorted(ablations))}")
    return dict(ablations[method])


def slil_setup(cell: Cell) -> Tuple[Dict[str, Any], int, Any]:
    """(SLIL kwargs, n_envs, VecNormalize kwargs or None) of a cell: the task's ``slil.yml`` entry read as RL-Zoo
    reads it, then the method's kwargs, then the cell's overrides (``n_envs`` and ``normalize`` among them)."""
    from sb3_slil.common.zoo_config import slil_config, vecnormalize_kwargs

    config = slil_config(cell.task)
    kwargs = {**config.algo_kwargs, **method_kwargs(cell.method), **cell.kwargs}
    n_envs = int(kwargs.pop("n_envs", config.n_envs))
    normalize = config.normalize_kwargs
    if "normalize" in kwargs:
        normalize = vecnormalize_kwargs(kwargs.pop("normalize"), f"cell {cell.id}")
        if normalize is not None and "gamma" in kwargs:
            normalize["gamma"] = kwargs["gamma"]
    if cell.n_demonstrations is not None:
        kwargs["n_demonstrations"] = cell.n_demonstrations
    return kwargs, n_envs, normalize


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

    from sb3_slil.experts.training import ModeRun

    eval_seeds = evaluation_env_seeds(cell.seed, n_eval)
    run = ModeRun(Path(workdir) / "run")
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


def train_slil_cell(cell: Cell, workdir: Path, eval_every: int, n_eval: int) -> List[Dict[str, Any]]:
    """Train one SLIL-family cell to ``cell.timesteps`` env steps and return its learning curve (one row per
    evaluation), resuming from the cell folder's last checkpoint.

    :param cell: the run (task, method, seed, budget, SLIL overrides).
    :param workdir: the cell's folder: checkpoints (model, VecNormalize statistics and the curve so far, switched
        together), TensorBoard logs under ``tb/``.
    :param eval_every: env steps between evaluations (and checkpoints).
    :param n_eval: evaluation episodes, on env seeds no training run uses (:mod:`runner.seeds`).
    """
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_slil import SLIL
    from sb3_slil.experts.storage import restore_vecnormalize

    kwargs, n_envs, normalize = slil_setup(cell)

    def open_learner(seed: int, latest: Optional[Path], tensorboard: str):
        venv = make_vec_env(cell.task, n_envs=n_envs, seed=seed)
        if normalize is not None:
            venv = VecNormalize(venv, **normalize)
        if latest is None:
            model = SLIL("MlpPolicy", venv, seed=seed, device="cpu", tensorboard_log=tensorboard, **kwargs)
        else:
            if normalize is not None:
                restore_vecnormalize(latest / "vecnormalize.npz", venv)
            model = SLIL.load(latest / "model.zip", env=venv, device="cpu", tensorboard_log=tensorboard)
        _reseed(model, seed)
        return model

    def learn(model, steps: int):
        return model.learn(steps, reset_num_timesteps=False, tb_log_name="SLIL")

    return _train_in_chunks(cell, workdir, eval_every, n_eval, n_envs, open_learner, learn)


def train_learner_cell(cell: Cell, workdir: Path, eval_every: int, n_eval: int) -> List[Dict[str, Any]]:
    """Train one cell of any baseline method (``sb3_slil.baselines.METHODS``; ``cell.kwargs`` are its
    hyperparameters over the task's settings) through ``make_learner`` / ``load_learner``, resuming as
    :func:`train_slil_cell` does.  SB3-algorithm learners get the VecEnv ``make_learner`` would build, seeded per
    chunk; the others (GAIL, GPRIL) rebuild theirs from the env id with the chunk's seed."""
    import importlib

    from stable_baselines3.common.base_class import BaseAlgorithm

    from sb3_slil.baselines import METHODS, env_settings, load_learner, make_learner
    from sb3_slil.baselines.common import make_env
    from sb3_slil.experts.storage import restore_vecnormalize
    from sb3_slil.experts.training import restore_replay_buffer, save_replay_buffer

    n_envs, normalize = env_settings(cell.method, cell.task, **cell.kwargs)
    module, _, class_name = METHODS[cell.method]
    sb3_algorithm = issubclass(getattr(importlib.import_module(module), class_name), BaseAlgorithm)

    def open_learner(seed: int, latest: Optional[Path], tensorboard: str):
        common = {"device": "cpu", "tensorboard_log": tensorboard}
        if not sb3_algorithm:
            if latest is None:
                return make_learner(cell.method, cell.task, n_demonstrations=cell.n_demonstrations, seed=seed,
                                    **common, **cell.kwargs)
            learner = load_learner(cell.method, latest / "model.zip", seed=seed, **common)
            restore_replay_buffer(learner, latest)  # GPRIL's own buffer, as SAC's below
            return learner
        venv = make_env(cell.task, n_envs, normalize, seed)
        if latest is None:
            model = make_learner(cell.method, venv, n_demonstrations=cell.n_demonstrations, seed=seed, **common,
                                 **cell.kwargs)
        else:
            if normalize is not None:
                restore_vecnormalize(latest / "vecnormalize.npz", venv)
            model = load_learner(cell.method, latest / "model.zip", env=venv, **common)
            # every chunk reopens its learner: one with a replay buffer (PWIL's SAC, GPRIL) goes on with the
            # transitions of the chunks before, as one unbroken run would
            restore_replay_buffer(model, latest)
        _reseed(model, seed)
        return model

    def learn(learner, steps: int):
        if sb3_algorithm:
            return learner.learn(steps, reset_num_timesteps=False, tb_log_name=cell.method)
        return learner.learn(steps)

    def save(learner, path: Path) -> None:
        learner.save(path)
        save_replay_buffer(learner, path.parent)

    return _train_in_chunks(cell, workdir, eval_every, n_eval, n_envs, open_learner, learn, save)


def train_bc_cell(cell: Cell, n_eval: int, epochs: int) -> Dict[str, Any]:
    """The library's BC (``make_learner("bc")``: ``imitation`` BC, 70/30 split, best validation epoch) on the
    cell's demonstrations; one evaluation row (BC steps no env)."""
    from sb3_slil.baselines import make_learner

    learner = make_learner("bc", cell.task, n_demonstrations=cell.n_demonstrations, seed=cell.seed, device="cpu",
                           n_epochs=epochs, **cell.kwargs).learn(0)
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
