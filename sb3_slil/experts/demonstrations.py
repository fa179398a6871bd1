"""Expert demonstrations as ``imitation`` trajectories, stored without pickle.

A demonstration file is an ``.npz`` read with ``allow_pickle=False``; its fields:

=============  ==================  =====================================================================
field          shape               meaning
=============  ==================  =====================================================================
format         ()                  :data:`FORMAT_VERSION`
env_id         ()                  the task it was recorded on
obs            (sum(T_i + 1), *O)  observations of all episodes, one after another, last obs included
acts           (sum(T_i), *A)      actions
rews           (sum(T_i),)         the env's reward (the mode-agnostic one on multi-modal tasks)
lengths        (n,)                T_i, the number of actions of episode i
terminal       (n,)                whether episode i ended in a terminal state (not a time limit)
modes          (n,)                the mode each episode reached (``info["mode"]`` at its end), -1 if none
seed           ()                  the seed it was recorded with
=============  ==================  =====================================================================

The bundled training split (``load_demonstrations(env_id)``) ships in the package; the held-out test split is
regenerated from the bundled expert with fixed seeds the first time it is asked for, and cached.
"""

from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path
from typing import List, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from imitation.data.types import TrajectoryWithRew

from sb3_slil.common.atomic import atomic_path
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.paths import DATA_DIR, cache_dir, slug
from sb3_slil.tasks import TASKS, get_task

FORMAT_VERSION = 1
#: seed of the first bundled training episode
TRAIN_SEED = 0
#: seed of the held-out test episodes (far from the training seeds)
TEST_SEED = 10_000
#: the paper evaluates density models on 50 held-out expert trajectories (§5.2)
N_TEST_EPISODES = 50
_FIELDS = ("format", "env_id", "obs", "acts", "rews", "lengths", "terminal", "modes", "seed")


def bundled_path(env_id: str) -> Path:
    return DATA_DIR / "demonstrations" / f"{slug(env_id)}-train.npz"


def save_demonstrations(path: Union[str, Path], env_id: str, trajectories: Sequence[TrajectoryWithRew],
                        modes: Sequence[int], seed: int) -> Path:
    """Write trajectories (atomically) in the format above; observations are stored as float32."""
    path = Path(path)
    arrays = dict(
        format=np.asarray(FORMAT_VERSION), env_id=np.asarray(env_id), seed=np.asarray(seed),
        obs=np.concatenate([t.obs for t in trajectories]).astype(np.float32),
        acts=np.concatenate([t.acts for t in trajectories]),
        rews=np.concatenate([t.rews for t in trajectories]).astype(np.float32),
        lengths=np.asarray([len(t.acts) for t in trajectories], dtype=np.int64),
        terminal=np.asarray([t.terminal for t in trajectories], dtype=bool),
        modes=np.asarray(modes, dtype=np.int64),
    )
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez_compressed(tmp, **arrays)
    return path


def _check_finite(path: Path, name: str, values: np.ndarray, lengths: np.ndarray, extra_rows: int) -> None:
    if not np.issubdtype(values.dtype, np.number):
        raise SLILInputError(f"{path}: field '{name}' has dtype {values.dtype}, expected numbers")
    bad = ~np.isfinite(values.reshape(len(values), -1)).all(axis=1) if values.size else np.zeros(0, bool)
    if bad.any():
        row = int(np.argmax(bad))
        ends = np.cumsum(lengths + extra_rows)
        episode = int(np.searchsorted(ends, row, side="right"))
        raise SLILInputError(f"{path}: field '{name}' holds NaN or inf at row {row} (episode {episode})")


def _check_spaces(path: Path, env_id: str, obs: np.ndarray, acts: np.ndarray) -> None:
    env = gym.make(env_id)
    obs_space, act_space = env.observation_space, env.action_space
    env.close()
    if obs.shape[1:] != obs_space.shape:
        raise SLILInputError(f"{path}: field 'obs' has shape {obs.shape[1:]} per step, but {env_id} "
                             f"observations have shape {obs_space.shape}")
    if isinstance(act_space, gym.spaces.Discrete):
        if acts.ndim != 1 or not np.issubdtype(acts.dtype, np.integer):
            raise SLILInputError(f"{path}: field 'acts' must hold integer actions for {env_id}'s Discrete "
                                 f"space, got dtype {acts.dtype} and shape {acts.shape[1:]} per step")
        if acts.size and (acts.min() < act_space.start or acts.max() >= act_space.start + act_space.n):
            raise SLILInputError(f"{path}: field 'acts' holds actions outside {env_id}'s {act_space}")
    else:
        if acts.shape[1:] != act_space.shape:
            raise SLILInputError(f"{path}: field 'acts' has shape {acts.shape[1:]} per step, but {env_id} "
                                 f"actions have shape {act_space.shape}")


def read_demonstrations(path: Union[str, Path], env_id: Optional[str] = None) -> List[TrajectoryWithRew]:
    """Read and validate a demonstration file; with ``env_id``, also check it matches that env's spaces.

    Every problem is one :class:`SLILInputError` line naming the file and the field at fault.
    """
    path = Path(path)
    if not path.is_file():
        raise SLILInputError(f"{path}: no such demonstration file")
    if not zipfile.is_zipfile(path):  # np.load would fall back to unpickling anything that is not a zip
        raise SLILInputError(f"{path}: not a readable .npz demonstration file (not a zip archive)")
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [f for f in _FIELDS if f not in data.files]
            if missing:
                raise SLILInputError(f"{path}: missing field '{missing[0]}' (not a sb3_slil demonstration file?)")
            fields = {name: data[name] for name in _FIELDS}
    except SLILInputError:
        raise
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            raise SLILInputError(f"{path}: holds pickled objects, which are never loaded") from None
        raise SLILInputError(f"{path}: not a readable .npz demonstration file ({exc})") from None
    except Exception as exc:  # zipfile.BadZipFile, EOFError, OSError on truncated or foreign files
        raise SLILInputError(f"{path}: not a readable .npz demonstration file ({type(exc).__name__}: {exc})") \
            from None
    if int(fields["format"]) != FORMAT_VERSION:
        raise SLILInputError(f"{path}: format version {int(fields['format'])}, "
                             f"this sb3_slil reads {FORMAT_VERSION}")
    recorded_on = str(fields["env_id"])
    if env_id is not None and recorded_on != env_id:
        raise SLILInputError(f"{path}: recorded on {recorded_on}, not {env_id}")
    obs, acts, rews, lengths = fields["obs"], fields["acts"], fields["rews"], fields["lengths"]
    n = len(lengths)
    if lengths.ndim != 1 or n == 0 or (lengths < 1).any():
        raise SLILInputError(f"{path}: field 'lengths' must list at least one episode of at least one step")
    for name, expected in (("obs", int(lengths.sum()) + n), ("acts", int(lengths.sum())),
                           ("rews", int(lengths.sum())), ("terminal", n), ("modes", n)):
        if len(fields[name]) != expected:
            raise SLILInputError(f"{path}: field '{name}' has {len(fields[name])} rows, but 'lengths' implies "
                                 f"{expected}")
    _check_finite(path, "obs", obs, lengths, 1)
    _check_finite(path, "acts", acts, lengths, 0)
    _check_finite(path, "rews", rews, lengths, 0)
    _check_spaces(path, recorded_on if env_id is None else env_id, obs, acts)
    obs_ends = np.cumsum(lengths + 1)
    act_ends = np.cumsum(lengths)
    multimodal = recorded_on in TASKS and TASKS[recorded_on].multimodal
    trajectories = []
    for i in range(n):
        o = obs[obs_ends[i] - lengths[i] - 1: obs_ends[i]]
        a = acts[act_ends[i] - lengths[i]: act_ends[i]]
        r = rews[act_ends[i] - lengths[i]: act_ends[i]]
        infos = np.array([{"mode": int(fields["modes"][i])}] * len(a)) if multimodal else None
        trajectories.append(TrajectoryWithRew(obs=o, acts=a, infos=infos, terminal=bool(fields["terminal"][i]),
                                              rews=r))
    return trajectories


def episode_modes(trajectories: Sequence[TrajectoryWithRew]) -> np.ndarray:
    """The mode of each trajectory (-1 where none was recorded)."""
    return np.asarray([t.infos[-1]["mode"] if t.infos is not None else -1 for t in trajectories])


def rollout_expert(env_id: str, n_episodes: int, seed: int, expert=None, deterministic: bool = True):
    """Run the expert for ``n_episodes`` in one env seeded with ``seed``: (trajectories, episode modes)."""
    from imitation.data import rollout
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_slil.experts.storage import load_expert

    if n_episodes < 1:
        raise SLILInputError(f"--n-episodes must be at least 1, got {n_episodes}")
    get_task(env_id)
    policy = load_expert(env_id if expert is None else expert, seed=seed) if not hasattr(expert, "predict") \
        else expert
    venv = DummyVecEnv([lambda: gym.make(env_id)])
    venv.seed(seed)
    policy.seed(seed)
    trajectories = rollout.generate_trajectories(
        lambda o, s, e: policy.predict(o, s, e, deterministic=deterministic), venv,
        rollout.make_sample_until(min_episodes=n_episodes), rng=np.random.default_rng(seed),
    )
    venv.close()
    # one env finishes exactly n episodes; imitation shuffles them (with the seeded rng, so reproducibly)
    trajectories = list(trajectories)[:n_episodes]
    modes = [int(t.infos[-1].get("mode", -1)) for t in trajectories]
    return trajectories, modes


def record_demonstrations(env_id: str, n_episodes: int, seed: int = TRAIN_SEED,
                          out: Optional[Union[str, Path]] = None, expert=None) -> Path:
    """Record expert episodes to ``out`` (default: the bundled training split of ``env_id``)."""
    trajectories, modes = rollout_expert(env_id, n_episodes, seed, expert)
    return save_demonstrations(out or bundled_path(env_id), env_id, trajectories, modes, seed)


def _expert_fingerprint(env_id: str) -> str:
    from sb3_slil.experts.storage import MANIFEST, expert_dir

    digest = hashlib.sha256()
    directory = expert_dir(env_id)
    for name in sorted(p.name for p in directory.iterdir() if p.is_file()):
        digest.update((directory / name).read_bytes())
    if not (directory / MANIFEST).is_file():
        raise SLILInputError(f"no bundled expert for {env_id}: cannot regenerate its test demonstrations")
    return digest.hexdigest()[:12]


def load_demonstrations(env_id: str, split: str = "train", n: Optional[int] = None) -> List[TrajectoryWithRew]:
    """Expert trajectories of a task.

    :param env_id: one of the paper's tasks.
    :param split: ``"train"`` — the bundled ones (recorded with seed :data:`TRAIN_SEED`); ``"test"`` — held-out
        ones regenerated from the bundled expert with seed :data:`TEST_SEED` and cached.
    :param n: the first ``n`` trajectories (default: all; at least :data:`N_TEST_EPISODES` for ``"test"``).
    """
    get_task(env_id)
    if split == "train":
        trajectories = read_demonstrations(bundled_path(env_id), env_id)
    elif split == "test":
        count = max(n or 0, N_TEST_EPISODES)
        cached = cache_dir() / "demonstrations" / f"{slug(env_id)}-test-{_expert_fingerprint(env_id)}-{count}.npz"
        if not cached.is_file():
            record_demonstrations(env_id, count, TEST_SEED, cached)
        trajectories = read_demonstrations(cached, env_id)
    else:
        raise SLILInputError(f"split must be 'train' or 'test', got {split!r}")
    if n is not None:
        if n > len(trajectories):
            raise SLILInputError(f"{env_id}: asked for {n} {split} trajectories, {len(trajectories)} exist")
        trajectories = trajectories[:n]
    return trajectories
