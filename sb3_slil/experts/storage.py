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
