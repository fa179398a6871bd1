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

:func:`validate_trajectories` is the one place where demonstrations are checked (finite numbers, shapes, the
env's spaces), whether they come from a file or as a list of ``imitation`` trajectories; the file reader adds only
what is particular to files (fields, row counts, format version, the recorded env id).
"""

from __future__ import annotations

import hashlib
import zipfile
from pathlib import Path
from typing import Iterable, List, Optional, Sequence, Union

import gymnasium as gym
import numpy as np
from imitation.data.types import Trajectory, TrajectoryWithRew

from sb3_slil.common.atomic import atomic_path
from sb3_slil.common.env_ids import check_same_env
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
#: Box actions may exceed the bounds by this much, relative to the bound (absolute below |bound| = 1)
BOUNDS_RTOL = 1e-6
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


def _check_numbers(where: str, index: int, name: str, values) -> None:
    if not isinstance(values, np.ndarray):
        raise SLILInputError(f"{where}: trajectory {index} field '{name}' is a {type(values).__name__}, expected "
                             f"a numpy array")
    if not (np.issubdtype(values.dtype, np.number) or values.dtype == bool):
        raise SLILInputError(f"{where}: trajectory {index} field '{name}' has dtype {values.dtype}, expected "
                             f"numbers")
    if values.size and not np.isfinite(values).all():
        step = int(np.argmax(~np.isfinite(values.reshape(len(values), -1)).all(axis=1)))
        raise SLILInputError(f"{where}: trajectory {index} field '{name}' holds NaN or inf at step {step}")


def _bounds_text(bound: np.ndarray) -> str:
    """A Box bound for a message: one number when every coordinate shares it, else the array on one line."""
    flat = np.asarray(bound).reshape(-1)
    if flat.size and (flat == flat[0]).all():
        return f"{flat[0]:g}"
    return "[" + ", ".join(f"{value:g}" for value in flat) + "]"


def _check_spaces(where: str, index: int, obs: np.ndarray, acts: np.ndarray, observation_space: gym.Space,
                  action_space: gym.Space, whose: str) -> None:
    if observation_space is not None and observation_space.shape is not None \
            and obs.shape[1:] != observation_space.shape:
        raise SLILInputError(f"{where}: trajectory {index} field 'obs' has shape {obs.shape[1:]} per step, but "
                             f"{whose} observations have shape {observation_space.shape}")
    if action_space is None:
        return
    if isinstance(action_space, gym.spaces.Discrete):
        if acts.ndim != 1 or not np.issubdtype(acts.dtype, np.integer):
            raise SLILInputError(f"{where}: trajectory {index} field 'acts' must hold integer actions for "
                                 f"{whose} Discrete space, got dtype {acts.dtype} and shape "
                                 f"{acts.shape[1:]} per step")
        start, n = int(action_space.start), int(action_space.n)
        outside = int(((acts < start) | (acts >= start + n)).sum())
        if outside:
            raise SLILInputError(f"{where}: trajectory {index} field 'acts' holds {outside} of {acts.size} "
                                 f"actions outside {whose} {action_space} (integers {start} to {start + n - 1})")
        return
    if action_space.shape is not None and acts.shape[1:] != action_space.shape:
        raise SLILInputError(f"{where}: trajectory {index} field 'acts' has shape {acts.shape[1:]} per step, but "
                             f"{whose} actions have shape {action_space.shape}")
    if isinstance(action_space, gym.spaces.Box) and acts.size:
        # a relative tolerance of BOUNDS_RTOL (an absolute one below |bound| = 1): float32 bounds, float64 actions
        low, high = action_space.low.astype(np.float64), action_space.high.astype(np.float64)
        values = acts.astype(np.float64)
        outside = (values < low - BOUNDS_RTOL * np.maximum(1.0, np.abs(low))) \
            | (values > high + BOUNDS_RTOL * np.maximum(1.0, np.abs(high)))
        if outside.any():
            raise SLILInputError(f"{where}: trajectory {index} field 'acts' has {int(outside.sum())} of "
                                 f"{outside.size} coordinates outside {whose} action bounds "
                                 f"[{_bounds_text(low)}, {_bounds_text(high)}]")


def _env_spaces(where: str, env_id: str):
    try:
        env = gym.make(env_id)
    except Exception as exc:  # gymnasium's NameNotFound, missing dependencies, a broken custom env
        raise SLILInputError(f"{where}: cannot make {env_id} to check the spaces ({type(exc).__name__}: {exc})") \
            from None
    spaces = env.observation_space, env.action_space
    env.close()
    return spaces


def validate_trajectories(trajectories: Iterable[Trajectory], where: str,
                          observation_space: Optional[gym.Space] = None, action_space: Optional[gym.Space] = None,
                          env_id: Optional[str] = None) -> List[Trajectory]:
    """Check demonstrations however they arrived (a file, a list built in memory) and return them as a list.

    Every trajectory must be an ``imitation`` ``Trajectory`` with numpy ``obs`` (one row more than ``acts``) and
    ``acts`` of at least one step, finite numbers in ``obs``, ``acts`` and ``rews`` (when it has rewards), the
    same per-step shapes as the first trajectory, and — when spaces are known — observations of the observation
    space's shape and actions that fit the action space (integers in range for ``Discrete``; the shape, and every
    coordinate within the bounds up to :data:`BOUNDS_RTOL`, for ``Box``).  What a list of trajectories without an
    env id cannot show is which task recorded them: another task's with the same shapes and bounds passes.

    :param trajectories: the demonstrations (any iterable; it is read once).
    :param where: names their source in messages, e.g. the file path or ``"demonstrations"``.
    :param observation_space: the observation space they must fit (default: ``env_id``'s, if given).
    :param action_space: the action space they must fit (default: ``env_id``'s, if given).
    :param env_id: a task whose spaces to use where none are passed, and to name in messages.
    :raises SLILInputError: one line naming ``where``, the trajectory index and the field at fault.
    """
    trajectories = list(trajectories)
    if not trajectories:
        raise SLILInputError(f"{where}: no trajectories")
    if env_id is not None and (observation_space is None or action_space is None):
        env_obs_space, env_act_space = _env_spaces(where, env_id)
        observation_space = observation_space or env_obs_space
        action_space = action_space or env_act_space
    whose = f"{env_id}'s" if env_id else "the env's"
    first_obs_shape = first_act_shape = None
    for i, t in enumerate(trajectories):
        if not isinstance(t, Trajectory):
            raise SLILInputError(f"{where}: trajectory {i} is a {type(t).__name__}, not an imitation Trajectory")
        obs, acts = t.obs, t.acts
        _check_numbers(where, i, "obs", obs)
        _check_numbers(where, i, "acts", acts)
        if isinstance(t, TrajectoryWithRew):
            _check_numbers(where, i, "rews", t.rews)
        if len(acts) < 1 or obs.ndim < 1 or len(obs) != len(acts) + 1:
            raise SLILInputError(f"{where}: trajectory {i} has {len(obs)} observations and {len(acts)} actions "
                                 f"(it needs at least one action and one observation more than actions)")
        if first_obs_shape is None:
            first_obs_shape, first_act_shape = obs.shape[1:], acts.shape[1:]
        elif obs.shape[1:] != first_obs_shape or acts.shape[1:] != first_act_shape:
            name, got, want = (("obs", obs.shape[1:], first_obs_shape) if obs.shape[1:] != first_obs_shape
                               else ("acts", acts.shape[1:], first_act_shape))
            raise SLILInputError(f"{where}: trajectory {i} field '{name}' has shape {got} per step, trajectory 0 "
                                 f"has {want}")
        _check_spaces(where, i, obs, acts, observation_space, action_space, whose)
    return trajectories


def demonstrations_env_id(path: Union[str, Path]) -> str:
    """The env id a demonstration file was recorded on (its ``env_id`` field), read without the rest."""
    return str(_read_fields(Path(path), ("env_id",))["env_id"])


def _read_fields(path: Path, names: Sequence[str]) -> dict:
    if not path.is_file():
        raise SLILInputError(f"{path}: no such demonstration file")
    if not zipfile.is_zipfile(path):  # np.load would fall back to unpickling anything that is not a zip
        raise SLILInputError(f"{path}: not a readable .npz demonstration file (not a zip archive)")
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [f for f in names if f not in data.files]
            if missing:
                raise SLILInputError(f"{path}: missing field '{missing[0]}' (not a sb3_slil demonstration file?)")
            return {name: data[name] for name in names}
    except SLILInputError:
        raise
    except ValueError as exc:
        if "allow_pickle" in str(exc):
            raise SLILInputError(f"{path}: holds pickled objects, which are never loaded") from None
        raise SLILInputError(f"{path}: not a readable .npz demonstration file ({exc})") from None
    except Exception as exc:  # zipfile.BadZipFile, EOFError, OSError on truncated or foreign files
        raise SLILInputError(f"{path}: not a readable .npz demonstration file ({type(exc).__name__}: {exc})") \
            from None


def read_demonstrations(path: Union[str, Path], env_id: Optional[str] = None,
                        allow_other_env: bool = False, observation_space: Optional[gym.Space] = None,
                        action_space: Optional[gym.Space] = None) -> List[TrajectoryWithRew]:
    """Read and validate a demonstration file; with ``env_id``, also check it was recorded on that env and fits
    that env's spaces.

    :param allow_other_env: accept a file recorded on another env than ``env_id`` (deliberate transfer; its
        spaces must still fit ``env_id``'s).
    :param observation_space: the spaces the file must fit (with ``action_space``); default: those of
        ``env_id`` (or of the env the file records), made with ``gym.make``.  A caller that holds the env passes
        its spaces, so an env that ``gym.make`` cannot build here (a custom VecEnv) is no obstacle.
    :raises SLILInputError: one line naming the file and the field at fault.
    """
    path = Path(path)
    fields = _read_fields(path, _FIELDS)
    if fields["format"].shape != () or int(fields["format"]) != FORMAT_VERSION:
        raise SLILInputError(f"{path}: format version {fields['format']}, this sb3_slil reads {FORMAT_VERSION}")
    recorded_on = str(fields["env_id"])
    check_same_env(recorded_on, env_id, f"demonstrations {path}", allow_other_env)
    obs, acts, rews, lengths = fields["obs"], fields["acts"], fields["rews"], fields["lengths"]
    if lengths.ndim != 1 or len(lengths) == 0 or not np.issubdtype(lengths.dtype, np.integer) \
            or (lengths < 1).any():
        raise SLILInputError(f"{path}: field 'lengths' must list at least one episode of at least one step")
    n = len(lengths)
    for name, expected in (("obs", int(lengths.sum()) + n), ("acts", int(lengths.sum())),
                           ("rews", int(lengths.sum())), ("terminal", n), ("modes", n)):
        if fields[name].ndim < 1 or len(fields[name]) != expected:
            raise SLILInputError(f"{path}: field '{name}' has {len(fields[name]) if fields[name].ndim else 0} "
                                 f"rows, but 'lengths' implies {expected}")
    obs_ends = np.cumsum(lengths + 1)
    act_ends = np.cumsum(lengths)
    multimodal = recorded_on in TASKS and TASKS[recorded_on].multimodal
    trajectories = []
    for i in range(n):
        o = obs[obs_ends[i] - lengths[i] - 1: obs_ends[i]]
        a = acts[act_ends[i] - lengths[i]: act_ends[i]]
        r = rews[act_ends[i] - lengths[i]: act_ends[i]]
        infos = np.array([{"mode": int(fields["modes"][i])}] * len(a)) if multimodal else None
        try:
            trajectories.append(TrajectoryWithRew(obs=o, acts=a, infos=infos,
                                                  terminal=bool(fields["terminal"][i]), rews=r))
        except ValueError as exc:  # imitation's own checks, e.g. rewards that are not floats
            raise SLILInputError(f"{path}: trajectory {i} is not a valid imitation trajectory ({exc})") from None
    return validate_trajectories(trajectories, str(path), observation_space, action_space,
                                 env_id=env_id or recorded_on)


#: what ``demonstrations=`` takes, for messages
DEMONSTRATION_SOURCES = ("a list of imitation trajectories, a .npz demonstration file (python -m sb3_slil.experts "
                         "record) or a folder written by imitation.data.serialize.save")


def read_imitation_folder(path: Union[str, Path], observation_space: Optional[gym.Space] = None,
                          action_space: Optional[gym.Space] = None,
                          env_id: Optional[str] = None) -> List[Trajectory]:
    """Trajectories from a folder written by ``imitation.data.serialize.save`` (the Hugging Face ``datasets``
    format ``imitation`` and its datasets on the Hub use), read without unpickling anything.

    ``imitation.data.serialize.load`` reads the folder's Arrow tables (``datasets.load_from_disk``: JSON and
    Arrow, no pickle).  Each step's ``infos`` are stored as jsonpickle strings, and decoding one can build any
    Python object, so they are dropped unread: the trajectories come back with ``infos=None``.  (For a *file*,
    ``serialize.load`` falls back to ``np.load(allow_pickle=True)``, so it is only ever called on folders.)
    The folder records no env id: its shapes are checked against the spaces (or ``env_id``'s) only.

    :raises SLILInputError: one line naming the folder and what is wrong.
    """
    path = Path(path)
    if not path.is_dir():
        raise SLILInputError(f"{path}: no such folder of imitation demonstrations")
    if not (path / "state.json").is_file() or not (path / "dataset_info.json").is_file():
        raise SLILInputError(f"{path}: not a folder written by imitation.data.serialize.save (no state.json and "
                             f"dataset_info.json)")
    from imitation.data import serialize

    try:
        loaded = serialize.load(path)
        trajectories = []
        for i in range(len(loaded)):
            t = loaded[i]  # arrays from the Arrow table; t.infos is imitation's lazy jsonpickle list, left unread
            common = dict(obs=np.asarray(t.obs), acts=np.asarray(t.acts), infos=None, terminal=bool(t.terminal))
            trajectories.append(TrajectoryWithRew(**common, rews=np.asarray(t.rews, dtype=np.float64))
                                if isinstance(t, TrajectoryWithRew) else Trajectory(**common))
    except SLILInputError:
        raise
    except Exception as exc:  # datasets' own errors, a damaged table, imitation's shape checks
        raise SLILInputError(f"{path}: not readable as imitation demonstrations ({type(exc).__name__}: "
                             f"{str(exc).splitlines()[0] if str(exc) else ''})") from None
    return validate_trajectories(trajectories, str(path), observation_space, action_space, env_id)


def no_bundled_demonstrations(env_id: Optional[str]) -> str:
    """The message for an env without bundled demonstrations and none passed."""
    if env_id is None:
        return f"demonstrations= is needed for an env without a registered id: {DEMONSTRATION_SOURCES}"
    return (f"{env_id} is not one of the paper's tasks, so no demonstrations ship for it: pass demonstrations= "
            f"({DEMONSTRATION_SOURCES})")


def resolve_demonstrations(demonstrations, env_id: Optional[str], observation_space: Optional[gym.Space] = None,
                           action_space: Optional[gym.Space] = None, n: Optional[int] = None,
                           allow_other_env: bool = False) -> List[Trajectory]:
    """Expert trajectories however a caller names them, checked the same way for every learner.

    :param demonstrations: a list (any iterable) of ``imitation`` trajectories; a path (``Path``, a string ending
        in ``.npz``, or any string naming an existing file or folder): a demonstration ``.npz``
        (:func:`read_demonstrations`) or a folder written by ``imitation.data.serialize.save``
        (:func:`read_imitation_folder`); one of the paper's tasks (its bundled training demonstrations); or None:
        ``env_id``'s bundled ones.
    :param env_id: the env in use (``None``: an env without an id); a file that records another env is refused
        unless ``allow_other_env``.
    :param observation_space: the env's spaces (with ``action_space``), which the trajectories must fit.
    :param n: the first ``n`` trajectories only.
    :raises SLILInputError: one line naming the source and the field, shape or env id at fault.
    """
    if demonstrations is None:
        if env_id is None or env_id not in TASKS:
            raise SLILInputError(no_bundled_demonstrations(env_id))
        demonstrations = env_id
    where = "demonstrations"
    if isinstance(demonstrations, (str, Path)):
        where = f"demonstrations {demonstrations}"
        path = Path(demonstrations)
        if isinstance(demonstrations, Path) or str(demonstrations).endswith(".npz") or path.exists():
            if path.is_dir():
                trajectories = read_imitation_folder(path, observation_space, action_space, env_id)
            else:
                trajectories = read_demonstrations(path, env_id, allow_other_env, observation_space, action_space)
        else:
            name = str(demonstrations)
            if name not in TASKS:
                from sb3_slil.common.errors import UnknownTaskError

                raise UnknownTaskError(f"unknown task {name!r} for demonstrations=, and no such file or folder: "
                                       f"it takes {DEMONSTRATION_SOURCES}, or a task id of the paper's "
                                       f"({', '.join(TASKS)})")
            check_same_env(name, env_id, f"demonstrations={name!r}", allow_other_env)
            trajectories = load_demonstrations(name)
    else:
        trajectories = list(demonstrations)
    trajectories = validate_trajectories(trajectories, where, observation_space, action_space)
    if n is not None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise SLILInputError(f"n_demonstrations must be a positive integer, got {n!r}")
        if n > len(trajectories):
            raise SLILInputError(f"n_demonstrations={n}, but the {where} hold {len(trajectories)} trajectories")
        trajectories = trajectories[: int(n)]
    return trajectories


def episode_modes(trajectories: Sequence[TrajectoryWithRew]) -> np.ndarray:
    """The mode of each trajectory (-1 where none was recorded)."""
    return np.asarray([t.infos[-1]["mode"] if t.infos is not None else -1 for t in trajectories])


def check_recordable(env_id: str, has_expert: bool, out=None, writes: bool = True) -> None:
    """Refuse, before any expert is loaded, a recording that cannot work: an env other than the paper's tasks
    without an expert of the caller's own or without a file to write, or with observations other than a flat Box.

    :raises SLILInputError: one line (an :class:`~sb3_slil.common.errors.UnknownTaskError` when no expert is
        available) saying what to pass.
    """
    if env_id in TASKS:
        return
    from sb3_slil.common.errors import UnknownTaskError
    from sb3_slil.common.spaces import check_state_space

    if not has_expert:
        raise UnknownTaskError(f"unknown task {env_id!r}: no expert ships for it, so pass your own (expert=; on "
                               f"the command line --expert ZIP --algo ALGO)")
    if writes and out is None:
        raise SLILInputError(f"{env_id} is not one of the paper's tasks: say where to write its demonstrations "
                             f"(out=; --out on the command line)")
    check_state_space(_env_spaces(env_id, env_id)[0], env_id)


def rollout_expert(env_id: str, n_episodes: int, seed: int, expert=None, deterministic: bool = True):
    """Run the expert for ``n_episodes`` in one env seeded with ``seed``: (trajectories, episode modes)."""
    from imitation.data import rollout
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_slil.experts.storage import load_expert

    if n_episodes < 1:
        raise SLILInputError(f"--n-episodes must be at least 1, got {n_episodes}")
    check_recordable(env_id, expert is not None, writes=False)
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
    """Record expert episodes to ``out`` (default: the bundled training split of ``env_id``, a paper task's)."""
    check_recordable(env_id, expert is not None, out)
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
