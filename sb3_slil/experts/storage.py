"""Bundled experts on disk: a manifest (``expert.json``), one SB3 zip per mode and its observation statistics.

Layout of ``<data>/experts/<slug>/``::

    expert.json             {"env_id", "algo", "modes": [{"env_kwargs", "probability", "model", "normalization"}]}
    mode0.zip               SB3 model of mode 0
    mode0_normalization.npz VecNormalize observation statistics of mode 0 (absent when trained without)

Statistics are stored as plain arrays (``np.load(allow_pickle=False)``), not as SB3's pickled VecNormalize, and
the models are loaded from the plain-JSON description each zip carries (:mod:`sb3_slil.common.safe_zip`), so
loading an expert unpickles nothing.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Dict, Optional, Tuple, Union

import numpy as np
from stable_baselines3.common.vec_env import VecNormalize

from sb3_slil.common.atomic import atomic_path, write_text_atomic
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.paths import DATA_DIR, slug
from sb3_slil.experts.policy import Expert, ExpertComponent, ObservationNormalizer

MANIFEST = "expert.json"


def expert_dir(env_id: str, root: Optional[Path] = None) -> Path:
    return Path(root or DATA_DIR / "experts") / slug(env_id)


def save_vecnormalize(path: Path, venv: VecNormalize) -> None:
    """All of a VecNormalize's running statistics (enough to resume training), as plain arrays."""
    arrays: Dict[str, np.ndarray] = {
        "obs_mean": venv.obs_rms.mean, "obs_var": venv.obs_rms.var, "obs_count": np.asarray(venv.obs_rms.count),
        "ret_mean": np.asarray(venv.ret_rms.mean), "ret_var": np.asarray(venv.ret_rms.var),
        "ret_count": np.asarray(venv.ret_rms.count),
        "clip_obs": np.asarray(venv.clip_obs), "clip_reward": np.asarray(venv.clip_reward),
        "epsilon": np.asarray(venv.epsilon), "gamma": np.asarray(venv.gamma),
        "norm_obs": np.asarray(venv.norm_obs), "norm_reward": np.asarray(venv.norm_reward),
    }
    with atomic_path(path, suffix=".npz") as tmp:
        np.savez(tmp, **arrays)


def restore_vecnormalize(path: Path, venv: VecNormalize) -> None:
    with np.load(path, allow_pickle=False) as data:
        venv.obs_rms.mean, venv.obs_rms.var = data["obs_mean"].copy(), data["obs_var"].copy()
        venv.obs_rms.count = float(data["obs_count"])
        venv.ret_rms.mean, venv.ret_rms.var = data["ret_mean"].copy(), data["ret_var"].copy()
        venv.ret_rms.count = float(data["ret_count"])


def load_normalizer(path: Path) -> ObservationNormalizer:
    try:
        with np.load(path, allow_pickle=False) as data:
            if not bool(data["norm_obs"]):
                return ObservationNormalizer(np.zeros_like(data["obs_mean"]), np.ones_like(data["obs_var"]),
                                             np.inf, 0.0)
            return ObservationNormalizer(
                data["obs_mean"].copy(), data["obs_var"].copy(), float(data["clip_obs"]), float(data["epsilon"])
            )
    except (OSError, KeyError, ValueError) as exc:
        raise SLILInputError(f"{path}: not a readable normalization file ({exc})") from None


def write_manifest(directory: Path, manifest: dict) -> None:
    write_text_atomic(directory / MANIFEST, json.dumps(manifest, indent=2) + "\n")


def expert_algorithms() -> dict:
    """The algorithm classes an expert may be trained with, by the name ``expert.json``'s ``algo`` records."""
    from sb3_contrib import TRPO
    from stable_baselines3 import PPO, SAC

    return {"trpo": TRPO, "ppo": PPO, "sac": SAC}


def load_expert(env_id_or_path: Union[str, Path], seed: int = 0, device: str = "cpu", safe: bool = True) -> Expert:
    """The expert of a task (bundled) or in a folder, as an :class:`Expert` with SB3's ``predict``.

    :param env_id_or_path: a task id (``"Walker2d-v4"``) or a folder holding ``expert.json``.
    :param seed: seeds the mixture's mode draws.
    :param device: where the models run.
    :param safe: rebuild each model from its zip's plain-JSON description, unpickling nothing (a zip without
        one is refused).  ``False`` uses SB3's pickled load, which runs whatever code the zip carries: only for
        zips saved before sb3_slil described them, from a source you trust.
    """
    from sb3_slil.common.safe_zip import load_model

    algos = expert_algorithms()
    as_folder = isinstance(env_id_or_path, Path) or Path(env_id_or_path).is_dir()
    directory = Path(env_id_or_path) if as_folder else expert_dir(env_id_or_path)
    manifest_path = directory / MANIFEST
    if not manifest_path.is_file():
        if as_folder:
            raise SLILInputError(f"{directory}: no expert here ({MANIFEST} is missing)")
        from sb3_slil.tasks import get_task

        get_task(env_id_or_path)
        raise SLILInputError(f"no bundled expert for {env_id_or_path}: {manifest_path} does not exist "
                             f"(train one with `python -m sb3_slil.experts train --env {env_id_or_path}`)")
    try:
        manifest = json.loads(manifest_path.read_text())
        algo = algos[manifest["algo"]]
        modes = manifest["modes"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise SLILInputError(f"{manifest_path}: malformed expert manifest ({exc!r})") from None
    components = []
    for k, mode in enumerate(modes):
        model_path, normalization = _mode_files(directory, manifest_path, k, mode)
        model = load_model(algo, model_path, device=device) if safe else algo.load(model_path, device=device)
        normalizer = load_normalizer(normalization) if normalization is not None else None
        components.append(ExpertComponent(model, normalizer))
    return Expert(components, [m["probability"] for m in modes], seed=seed)


def _mode_files(directory: Path, manifest_path: Path, k: int, mode: dict) -> Tuple[Path, Optional[Path]]:
    """(model zip, normalization statistics or None) of mode ``k``: its own files, or, for a mode that is another
    task's expert (``same_expert_as``, e.g. HalfCheetah2's forward runner), that expert's files in the folder
    beside this one (each expert is shipped once)."""
    try:
        if mode.get("same_expert_as") is not None and mode.get("model") is None:
            source = expert_dir(mode["same_expert_as"], directory.parent)
            index = int(mode.get("same_expert_mode", 0))  # manifests older than the field: mode 0
            source_mode = json.loads((source / MANIFEST).read_text())["modes"][index]
            return _mode_files(source, source / MANIFEST, index, source_mode)
        model_path = directory / mode["model"]
        normalization = directory / mode["normalization"] if mode.get("normalization") else None
    except (OSError, json.JSONDecodeError, KeyError, IndexError, TypeError, ValueError) as exc:
        raise SLILInputError(f"{manifest_path}: mode {k} names no readable model ({exc!r:.120})") from None
    if not model_path.is_file():
        raise SLILInputError(f"{manifest_path}: mode {k} model {model_path} is missing")
    return model_path, normalization


#: RL-Zoo's names of the SB3 and sb3-contrib algorithms a user's own expert zip may hold (``--algo``)
SB3_ALGOS = ("a2c", "ars", "crossq", "ddpg", "dqn", "ppo", "qrdqn", "sac", "td3", "tqc", "trpo")


def sb3_algorithm(name: str) -> type:
    """The algorithm class of RL-Zoo's name ``name`` (one of :data:`SB3_ALGOS`)."""
    if name not in SB3_ALGOS:
        raise SLILInputError(f"unknown algorithm {name!r}; known: {', '.join(SB3_ALGOS)}")
    import sb3_contrib
    import stable_baselines3

    module = sb3_contrib if name in ("ars", "crossq", "qrdqn", "tqc", "trpo") else stable_baselines3
    return getattr(module, {"crossq": "CrossQ", "qrdqn": "QRDQN"}.get(name, name.upper()))


def rl_zoo_vecnormalize(model_path: Path) -> Optional[Path]:
    """Where RL-Zoo keeps the VecNormalize statistics of the model it saved as ``model_path``
    (``logs/<algo>/<env>_<n>/<env>.zip`` beside ``.../<env>/vecnormalize.pkl``), if that file exists."""
    candidate = model_path.with_suffix("") / "vecnormalize.pkl"
    return candidate if candidate.is_file() else None


def load_sb3_expert(path: Union[str, Path], algo: str, seed: int = 0, device: str = "cpu", safe: bool = True,
                    vecnormalize: Optional[Union[str, Path]] = None) -> Expert:
    """A user's own SB3 model zip (RL-Zoo's ``logs/sac/Pendulum-v1_1/Pendulum-v1.zip``, or any ``model.save``)
    as an :class:`Expert`, which callers give raw observations.

    :param algo: the algorithm that saved it, by RL-Zoo's name (:data:`SB3_ALGOS`).
    :param safe: rebuild the model from the zip's plain-JSON description (what sb3_slil's own zips carry),
        unpickling nothing; a zip saved by SB3 itself has none and is refused.  ``False`` uses SB3's pickled load,
        which runs whatever code the zip carries: only for a zip you made or trust.
    :param vecnormalize: SB3's pickled ``VecNormalize`` file the expert was trained behind (RL-Zoo's
        ``vecnormalize.pkl``), whose observation statistics are applied; ``safe=False`` only, as it is a pickle.
        Default: the one RL-Zoo saved beside ``path``, if any (and refused, naming it, when ``safe``).
    :raises SLILInputError: one line naming the file (missing, not a zip, no description, another algorithm).
    """
    from sb3_slil.common.safe_zip import MissingDescription, load_model

    path = Path(path)
    if not path.is_file() and path.with_suffix(".zip").is_file():
        path = path.with_suffix(".zip")
    if not path.is_file():
        raise SLILInputError(f"{path}: no such expert zip")
    cls = sb3_algorithm(algo)
    found = rl_zoo_vecnormalize(path) if vecnormalize is None else Path(vecnormalize)
    if safe:
        if found is not None:
            raise SLILInputError(f"{path}: its VecNormalize statistics {found} are a pickle, which a safe load "
                                 f"never reads; only if you trust where they came from, load with safe=False")
        try:
            model = load_model(cls, path, device=device)
        except MissingDescription as exc:
            raise MissingDescription(exc.path, "load it with safe=False (--unsafe-pickle)") from None
    else:
        try:
            model = cls.load(path, device=device)
        except Exception as exc:  # a zip of another algorithm, a damaged file: SB3's own errors
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise SLILInputError(f"{path}: not a {cls.__name__} model that Stable-Baselines3 can load "
                                 f"({type(exc).__name__}: {first})") from None
    normalizer = None
    if found is not None:
        if not found.is_file():
            raise SLILInputError(f"{found}: no such VecNormalize file")
        import pickle

        with open(found, "rb") as handle:  # SB3's VecNormalize.load unpickles the same way (safe=False only)
            venv = pickle.load(handle)
        if not isinstance(venv, VecNormalize):
            raise SLILInputError(f"{found}: not a VecNormalize file (a pickled {type(venv).__name__})")
        if venv.norm_obs:
            normalizer = ObservationNormalizer(np.asarray(venv.obs_rms.mean), np.asarray(venv.obs_rms.var),
                                               float(venv.clip_obs), float(venv.epsilon))
    return Expert([ExpertComponent(model, normalizer)], [1.0], seed=seed)
