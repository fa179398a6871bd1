"""Train a task's expert the way the paper did: TRPO (sb3-contrib) with RL-Zoo's tuned hyperparameters.

A task may name another algorithm (``Task.expert_algo``: Humanoid's is SAC, which TRPO could not match on two
cores); its RL-Zoo file (``sac.yml``) is read the same way.  Each mode of a task gets its own run folder with
checkpoints; a killed run resumes from its last complete checkpoint.  A checkpoint is a folder written in full
before the ``latest`` pointer is moved to it with one ``os.replace``, so model, normalization statistics and (for
an off-policy algorithm) the replay buffer always match.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any, Callable, Dict, Optional, Tuple

import gymnasium as gym
import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, EvalCallback
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from sb3_slil.common.atomic import atomic_path, copy_atomic, write_text_atomic
from sb3_slil.common.paths import cache_dir, slug
from sb3_slil.common.safe_zip import load_model, save_model, strip_optimizers
from sb3_slil.common.zoo_config import zoo_config, zoo_hyperparams_file
from sb3_slil.experts.storage import (
    MANIFEST,
    expert_algorithms,
    expert_dir,
    restore_vecnormalize,
    save_vecnormalize,
    write_manifest,
)
from sb3_slil.tasks import Task, get_task

#: an off-policy run's replay buffer, beside its model in each checkpoint: its arrays in an ``.npz``, read back
#: with ``allow_pickle=False`` (SB3's own ``save_replay_buffer`` pickles the buffer, and a cache folder that a
#: cluster shares is no place to unpickle from)
REPLAY_BUFFER = "replay_buffer.npz"
#: the pointer file naming a run's best-scoring checkpoint folder (``best-*``; ``--select best``), written the
#: way ``latest`` is
BEST = "best"
#: env seed of the selection's evaluation episodes: far from the demonstrations' (0 and 10,000) and the expert
#: table's (1,000), so the 50 episodes that measure a selected expert are not the ones that selected it
SELECTION_SEED = 50_000
#: episodes per selection evaluation
SELECTION_EPISODES = 10
#: the arrays of SB3's ``ReplayBuffer`` that hold its transitions (``next_observations`` is None when the buffer
#: optimizes memory)
_BUFFER_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")


def expert_config(task: Task) -> Tuple[Dict[str, Any], int, Dict[str, Any] | None, int]:
    """(kwargs of the task's expert algorithm with ``policy``, n_envs, VecNormalize kwargs or None, n_timesteps)
    from RL-Zoo's ``<task.expert_algo>.yml`` (``trpo.yml`` for most tasks), read by the same
    :func:`~sb3_slil.common.zoo_config.zoo_config` as SLIL's ``slil.yml``."""
    config = zoo_config(zoo_hyperparams_file(task.expert_algo), task.zoo_hyperparams or task.env_id)
    algo_kwargs = {**config.algo_kwargs, "policy": config.policy}
    n_timesteps = int(task.n_timesteps or config.n_timesteps)
    return algo_kwargs, config.n_envs, config.normalize_kwargs, n_timesteps


class _Checkpointer(BaseCallback):
    """Saves model and VecNormalize statistics every ``every`` steps and at the end of training."""

    def __init__(self, run: "ModeRun", every: int):
        super().__init__()
        self.run, self.every, self._last = run, every, 0

    def _on_training_start(self) -> None:
        self._last = self.num_timesteps

    def _on_step(self) -> bool:
        if self.num_timesteps - self._last >= self.every:
            checkpoint = self.run.save_checkpoint(self.model)
            self._last = self.num_timesteps
            if self.verbose:
                print(f"checkpoint {checkpoint}", flush=True)
        return True

    def _on_training_end(self) -> None:
        self.run.save_checkpoint(self.model)


class _SaveBest(BaseCallback):
    """Called by SB3's ``EvalCallback`` on a new best mean return: keeps that model as the run's best."""

    def __init__(self, run: "ModeRun"):
        super().__init__()
        self.run = run

    def _on_step(self) -> bool:
        evaluation = self.parent
        self.run.save_best(self.model, {"mean_return": float(evaluation.last_mean_reward),
                                        "episodes": evaluation.n_eval_episodes, "seed": SELECTION_SEED,
                                        "num_timesteps": int(self.model.num_timesteps)})
        return True


class ModeRun:
    """The run folder of one mode of one task: checkpoints, a ``latest`` pointer and a ``done`` marker."""

    def __init__(self, directory: Path):
        self.directory = Path(directory)

    @property
    def latest(self) -> Optional[Path]:
        pointer = self.directory / "latest"
        if not pointer.is_file():
            return None
        checkpoint = self.directory / pointer.read_text().strip()
        return checkpoint if (checkpoint / "model.zip").is_file() else None

    def done_steps(self) -> int:
        """Env steps of the finished run (0 while it is unfinished)."""
        marker = self.directory / "done.json"
        return int(json.loads(marker.read_text())["num_timesteps"]) if marker.is_file() else 0

    @property
    def best(self) -> Optional[Path]:
        """The best-scoring checkpoint of a run trained with selection (``--select best``), or None."""
        pointer = self.directory / BEST
        if not pointer.is_file():
            return None
        best = self.directory / pointer.read_text().strip()
        return best if (best / "model.zip").is_file() and (best / "selection.json").is_file() else None

    def best_score(self) -> float:
        """The mean return that selected :attr:`best` (-inf without one): a resumed run has to beat it."""
        best = self.best
        return -np.inf if best is None else float(json.loads((best / "selection.json").read_text())["mean_return"])

    def save_best(self, model, selection: Dict[str, Any]) -> Path:
        """Write ``model``, its VecNormalize statistics and ``selection`` (its score) into a ``best-*`` folder,
        then point :data:`BEST` at it (one ``os.replace``, as for ``latest``) and drop the previous best."""
        best = self.directory / f"{BEST}-{model.num_timesteps:09d}"
        if best.exists():
            shutil.rmtree(best)
        best.mkdir(parents=True)
        save_model(model, best / "model.zip")
        venv = model.get_vec_normalize_env()
        if venv is not None:
            save_vecnormalize(best / "vecnormalize.npz", venv)
        (best / "selection.json").write_text(json.dumps(selection) + "\n")
        write_text_atomic(self.directory / BEST, best.name)
        for stale in self.directory.glob(f"{BEST}-*"):
            if stale != best and stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
        return best

    def save_checkpoint(self, model, extra: Optional[Dict[str, str]] = None,
                        save: Optional[Callable[[Path], None]] = None) -> Path:
        """Write model, VecNormalize statistics and ``extra`` (file name -> text, e.g. a learning curve that must
        match the model) into a new checkpoint folder, then point ``latest`` at it.

        :param save: writes the model to the path it is given; default SB3's zip with its plain-JSON description
            (loadable without pickle) and, for an off-policy algorithm, its replay buffer beside it
            (:data:`REPLAY_BUFFER`).  A learner that is no SB3 algorithm (a baseline) passes its own ``save``.
        """
        checkpoint = self.directory / f"ckpt-{model.num_timesteps:09d}"
        if checkpoint.exists():
            shutil.rmtree(checkpoint)
        checkpoint.mkdir(parents=True)
        (save or (lambda path: _save_with_replay_buffer(model, path)))(checkpoint / "model.zip")
        venv = model.get_vec_normalize_env()
        if venv is not None:
            save_vecnormalize(checkpoint / "vecnormalize.npz", venv)
        for name, text in (extra or {}).items():
            (checkpoint / name).write_text(text)
        write_text_atomic(self.directory / "latest", checkpoint.name)
        # every other checkpoint goes: the previous one, and any a kill left half-written (an off-policy one
        # holds its replay buffer: gigabytes for Humanoid)
        for stale in self.directory.glob("ckpt-*"):
            if stale != checkpoint and stale.is_dir():
                shutil.rmtree(stale, ignore_errors=True)
        return checkpoint


def _save_with_replay_buffer(model, path: Path) -> None:
    save_model(model, path)
    save_replay_buffer(model, path.parent)


def checkpoint_expert(env_id: str, path: Path, seed: int = 0, device: str = "cpu"):
    """The policy of one checkpoint of a training run as a one-mode :class:`~sb3_slil.experts.policy.Expert`: to
    measure a run while it trains (``python -m sb3_slil.experts stats --checkpoint DIR``).

    :param env_id: the task (its ``expert_algo`` says which algorithm to load with).
    :param path: a mode's run folder (its latest checkpoint is taken) or one ``ckpt-*`` folder.
    :param seed: the Expert's seed.
    :param device: where the model runs.
    """
    from sb3_slil.common.errors import SLILInputError
    from sb3_slil.experts.policy import Expert, ExpertComponent
    from sb3_slil.experts.storage import load_normalizer

    path = Path(path)
    checkpoint = path if (path / "model.zip").is_file() else ModeRun(path).latest
    if checkpoint is None:
        raise SLILInputError(f"{path}: neither a checkpoint (model.zip) nor a run folder with a latest checkpoint")
    model = load_model(expert_algorithms()[get_task(env_id).expert_algo], checkpoint / "model.zip", device=device)
    normalization = checkpoint / "vecnormalize.npz"
    normalizer = load_normalizer(normalization) if normalization.is_file() else None
    return Expert([ExpertComponent(model, normalizer)], [1.0], seed=seed)


def _replay_buffer_file(model) -> Optional[str]:
    """Where a checkpoint keeps ``model``'s replay buffer: SB3's off-policy algorithms (SB3's pickle) and any
    learner offering ``save_replay_buffer``/``load_replay_buffer`` under its ``REPLAY_BUFFER_FILE`` (GPRIL's
    arrays); None for a learner without one."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    if isinstance(model, OffPolicyAlgorithm):
        return REPLAY_BUFFER
    if hasattr(model, "save_replay_buffer") and hasattr(model, "load_replay_buffer"):
        return getattr(model, "REPLAY_BUFFER_FILE", REPLAY_BUFFER)
    return None


def save_replay_buffer(model, checkpoint: Path) -> None:
    """Write a model's replay buffer into its checkpoint folder as plain arrays (nothing for a learner without
    one)."""
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    name = _replay_buffer_file(model)
    if name is None:
        return
    path = Path(checkpoint) / name
    if not isinstance(model, OffPolicyAlgorithm):
        model.save_replay_buffer(path)  # a learner's own buffer (GPRIL's), already plain arrays
        return
    buffer = model.replay_buffer
    arrays = {key: getattr(buffer, key) for key in _BUFFER_ARRAYS if getattr(buffer, key, None) is not None}
    with atomic_path(path, suffix=".npz") as tmp:
        with open(tmp, "wb") as f:
            np.savez(f, pos=buffer.pos, full=buffer.full, **arrays)


def restore_replay_buffer(model, checkpoint: Path) -> bool:
    """Load a model's replay buffer from its checkpoint folder, unpickling nothing; whether there was one.
    Without it a resumed SAC would go on learning from a handful of fresh transitions.

    :raises SLILInputError: a buffer file whose arrays do not fit the model's buffer (naming the array).
    """
    from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm

    from sb3_slil.common.errors import SLILInputError

    name = _replay_buffer_file(model)
    path = Path(checkpoint) / str(name)
    if name is None or not path.is_file():
        return False
    if not isinstance(model, OffPolicyAlgorithm):
        model.load_replay_buffer(path)
        return True
    buffer = model.replay_buffer
    try:
        with np.load(path, allow_pickle=False) as saved:
            for key in _BUFFER_ARRAYS:
                own = getattr(buffer, key, None)
                if own is None:
                    continue
                if key not in saved or saved[key].shape != own.shape or saved[key].dtype != own.dtype:
                    found = "missing" if key not in saved else f"{saved[key].dtype} {saved[key].shape}"
                    raise SLILInputError(f"replay buffer {path}: {key} is {found}, the model's buffer holds "
                                         f"{own.dtype} {own.shape}")
                own[...] = saved[key]
            buffer.pos, buffer.full = int(saved["pos"]), bool(saved["full"])
    except SLILInputError:
        raise
    except (ValueError, OSError, KeyError) as exc:  # a cut or foreign file (allow_pickle=False refuses objects)
        raise SLILInputError(f"replay buffer {path}: not a readable array file ({exc!s:.120})") from None
    if not 0 <= buffer.pos < buffer.buffer_size:
        raise SLILInputError(f"replay buffer {path}: pos {buffer.pos} is outside the buffer")
    return True


def _make_venv(env_id: str, env_kwargs: Dict[str, Any], n_envs: int, seed: int,
               normalize_kwargs: Dict[str, Any] | None) -> VecEnv:
    venv = make_vec_env(env_id, n_envs=n_envs, seed=seed, env_kwargs=env_kwargs)
    if normalize_kwargs is not None:
        venv = VecNormalize(venv, **normalize_kwargs)
    return venv


def _selection(task: Task, mode_index: int, run: ModeRun, n_envs: int, normalize_kwargs, every: int):
    """SB3's ``EvalCallback`` scoring the policy on :data:`SELECTION_EPISODES` deterministic episodes (env seed
    :data:`SELECTION_SEED`, the true reward) every ``every`` env steps and keeping each new best in the run."""
    eval_env = _make_venv(task.env_id, task.modes[mode_index].env_kwargs, 1, SELECTION_SEED, normalize_kwargs)
    if isinstance(eval_env, VecNormalize):  # EvalCallback copies the training statistics in before each evaluation
        eval_env.training, eval_env.norm_reward = False, False
    evaluation = EvalCallback(eval_env, callback_on_new_best=_SaveBest(run), n_eval_episodes=SELECTION_EPISODES,
                              eval_freq=max(every // n_envs, 1), deterministic=True, verbose=0)
    evaluation.best_mean_reward = run.best_score()
    return evaluation


def train_mode(task: Task, mode_index: int, run: ModeRun, n_timesteps: int, seed: int,
               checkpoint_every: int, progress_bar: bool, verbose: int = 0, select_every: Optional[int] = None):
    """Train (or resume, or skip when done) one mode's expert; returns the run's last checkpoint.

    :param select_every: also score the policy every this many env steps and keep the best one
        (:meth:`ModeRun.best`), as RL-Zoo's ``--eval-freq`` keeps ``best_model.zip``.
    """
    if run.latest is not None and run.done_steps() >= n_timesteps:
        return run.latest  # finished; a larger budget than before resumes from the last checkpoint
    algo = expert_algorithms()[task.expert_algo]
    algo_kwargs, n_envs, normalize_kwargs, _ = expert_config(task)
    venv = _make_venv(task.env_id, task.modes[mode_index].env_kwargs, n_envs, seed, normalize_kwargs)
    latest = run.latest
    if latest is None:
        model = algo(env=venv, seed=seed, verbose=verbose, **algo_kwargs)
    else:
        if normalize_kwargs is not None:
            restore_vecnormalize(latest / "vecnormalize.npz", venv)
        model = load_model(algo, latest / "model.zip", env=venv, device="cpu")  # unpickles nothing
        restore_replay_buffer(model, latest)
        print(f"resuming {task.env_id} mode {mode_index} from {latest} ({model.num_timesteps} steps done)")
    remaining = n_timesteps - model.num_timesteps
    if remaining > 0:
        checkpointer = _Checkpointer(run, checkpoint_every)
        checkpointer.verbose = int(not progress_bar)
        callback = checkpointer if select_every is None else CallbackList(
            [checkpointer, _selection(task, mode_index, run, n_envs, normalize_kwargs, select_every)])
        model.learn(remaining, callback=callback, reset_num_timesteps=latest is None,
                    progress_bar=progress_bar)
    else:
        run.save_checkpoint(model)
    write_text_atomic(run.directory / "done.json", json.dumps({"num_timesteps": model.num_timesteps}) + "\n")
    venv.close()
    return run.latest


def _selected(run: ModeRun) -> Path:
    if run.best is None:
        from sb3_slil.common.errors import SLILInputError

        raise SLILInputError(f"{run.directory}: this run kept no best checkpoint (it was trained without "
                             f"--select best); train it again in a new --run-dir, or install its last one")
    return run.best


def _manifest_or_none(directory: Path) -> Optional[Dict[str, Any]]:
    path = directory / MANIFEST
    return json.loads(path.read_text()) if path.is_file() else None


def _previous_training(manifest: Optional[Dict[str, Any]], k: int) -> Dict[str, Any]:
    """``n_timesteps`` and ``seed`` of mode ``k`` as an existing manifest records them ({} if it does not)."""
    if manifest is None or k >= len(manifest.get("modes", [])):
        return {}
    entry = manifest["modes"][k]
    if "n_timesteps" in entry:
        return {"n_timesteps": entry["n_timesteps"], "seed": entry["seed"]}
    if "same_expert_as" in entry or "n_timesteps_per_mode" not in manifest:
        return {}
    # a manifest written before per-mode fields: every mode had the top-level budget and seed + k (train_mode)
    return {"n_timesteps": manifest["n_timesteps_per_mode"], "seed": manifest["seed"] + k}


def train_expert(env_id: str, out_dir: Optional[Path] = None, run_dir: Optional[Path] = None,
                 n_timesteps: Optional[int] = None, seed: int = 0, checkpoint_every: int = 50_000,
                 progress_bar: bool = True, modes: Optional[list] = None, select: Optional[str] = None,
                 select_every: int = 25_000) -> Path:
    """Train every mode of ``env_id``'s expert and write it (manifest last) to ``out_dir``.

    :param out_dir: where the finished expert goes; default: the package's bundled data.
    :param run_dir: checkpoints; default ``<cache>/expert_runs/<slug>``.
    :param n_timesteps: per-mode budget; default: the task's (RL-Zoo's ``n_timesteps`` unless overridden).
    :param modes: only these mode indices (the manifest is written once all modes have finished).  Each mode's
        entry records its own ``n_timesteps`` and ``seed``; a mode not trained by this call keeps what the
        folder's manifest said of it (an older manifest without per-mode fields: its top-level budget and
        ``seed + k``), so retraining some modes never misstates how the others were trained.  The top-level
        ``n_timesteps_per_mode`` and ``seed`` are those of this call.
    :param select: which checkpoint becomes the expert (default: the task's ``expert_select``): ``"last"``, or
        ``"best"`` — the one that scored the
        highest mean return on :data:`SELECTION_EPISODES` evaluation episodes, taken every ``select_every`` env
        steps (env seeds apart from the demonstrations' and the expert table's; the manifest records its score).
    """
    task = get_task(env_id)
    select = task.expert_select if select is None else select
    if select not in ("last", "best"):
        from sb3_slil.common.errors import SLILInputError

        raise SLILInputError(f"select must be 'last' or 'best', not {select!r}")
    gym.spec(env_id)  # fail early, with gymnasium's own message, on an env that cannot be made
    out_dir = Path(out_dir) if out_dir is not None else expert_dir(env_id)
    run_dir = Path(run_dir) if run_dir is not None else cache_dir() / "expert_runs" / task.slug
    _, _, normalize_kwargs, default_steps = expert_config(task)
    budget = int(n_timesteps or default_steps)
    out_dir.mkdir(parents=True, exist_ok=True)
    previous = _manifest_or_none(out_dir)
    entries = []
    for k, mode in enumerate(task.modes):
        model_name, norm_name = f"mode{k}.zip", f"mode{k}_normalization.npz"
        entry = {"env_kwargs": mode.env_kwargs, "probability": mode.probability, "model": model_name,
                 "normalization": norm_name if normalize_kwargs is not None else None}
        if mode.same_expert_as is not None:
            entry.update({"same_expert_as": mode.same_expert_as, "same_expert_mode": mode.same_expert_mode})
        entries.append(entry)
        if modes is not None and k not in modes:
            entry.update(_previous_training(previous, k))
            continue
        if mode.same_expert_as is not None:
            # e.g. HalfCheetah2's forward runner is HalfCheetah-v4's expert: train (or reuse) that one, and let
            # the manifest point at it (load_expert reads it from there: each expert is shipped once)
            source = expert_dir(mode.same_expert_as, out_dir.parent)
            if not (source / "expert.json").is_file():
                train_expert(mode.same_expert_as, source, run_dir.parent / slug(mode.same_expert_as),
                             n_timesteps, seed, checkpoint_every, progress_bar)
            for stale in (out_dir / model_name, out_dir / norm_name):
                stale.unlink(missing_ok=True)  # a copy an earlier version made
            entry.update({"model": None, "normalization": None})
            entry.update(_previous_training(_manifest_or_none(source), mode.same_expert_mode))
            continue
        run = ModeRun(run_dir / f"mode{k}")
        checkpoint = train_mode(task, k, run, budget, seed + k, checkpoint_every, progress_bar,
                                select_every=select_every if select == "best" else None)
        entry.update({"n_timesteps": budget, "seed": seed + k})
        if select == "best":
            checkpoint = _selected(run)
            entry["selected"] = json.loads((checkpoint / "selection.json").read_text())
        strip_optimizers(checkpoint / "model.zip", out_dir / model_name)  # an expert only predicts
        if entry["normalization"]:
            copy_atomic(checkpoint / "vecnormalize.npz", out_dir / norm_name)
    if all(e["model"] is None or (out_dir / e["model"]).is_file() for e in entries):
        write_manifest(out_dir, {"env_id": env_id, "algo": task.expert_algo, "n_timesteps_per_mode": budget,
                                 "seed": seed, "modes": entries})
    return out_dir
