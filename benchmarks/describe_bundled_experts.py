"""Give each bundled expert zip its plain-JSON description, so that ``load_expert`` never unpickles.

The bundled experts (``sb3_slil/data/experts/*/mode*.zip``, sb3-contrib TRPO) were saved before sb3_slil wrote
``sb3_slil_safe.json`` (``sb3_slil.common.safe_zip``) beside SB3's members; experts trained since then carry it
already.  This one-off script writes it from what is known about each expert without decoding the zip's pickled
entries:

- the spaces from the task's env (``gym.make`` with the mode's kwargs; HalfCheetah2's forward mode is
  HalfCheetah-v4's expert, so that env);
- the policy and the hyperparameters from the RL-Zoo ``trpo.yml`` entry the expert was trained with
  (``sb3_slil.experts.training.expert_config``), by building that TRPO and describing it;
- the run's counters (``num_timesteps``, ``seed``, ...) from the zip's ``data`` member, whose plain entries are
  JSON; every other plain entry there, and the readable parts of the pickled ones (space dtypes and shapes, the
  policy_kwargs), must agree with the description, or the zip is left alone.

Nothing but the new member changes (every other member is copied byte for byte, and checked).  Then each zip is
loaded both ways — SB3's pickled load of our own file, and the safe one — and the two must hold equal weights and
predict bitwise the same actions (deterministic and sampled) on 256 observations; ``tests/test_safe_load.py``
repeats that check on every bundled zip.

    python benchmarks/describe_bundled_experts.py [--env Hopper-v4 ...]
"""

from __future__ import annotations

import argparse
import io
import json
import sys
import zipfile
from pathlib import Path
from typing import Any, Dict, List

import numpy as np
import torch

#: what the run itself produced rather than the config: taken from the zip's plain JSON
RUN_COUNTERS = ("num_timesteps", "_total_timesteps", "_num_timesteps_at_start", "_n_updates", "_episode_num",
                "_current_progress_remaining", "start_time", "seed")


def _serialized(value: Any) -> bool:
    return isinstance(value, dict) and ":serialized:" in value


def config_description(env_id: str, mode_index: int, data: Dict[str, Any]) -> Dict[str, Any]:
    """The description of ``env_id``'s mode ``mode_index`` expert, from its task, its config and ``data``'s
    plain entries (``data``: the zip's ``data`` member as JSON, pickled entries left encoded)."""
    import gymnasium as gym
    from stable_baselines3.common.vec_env import DummyVecEnv

    from sb3_slil.common.safe_zip import DERIVED, OWN_FIELDS, RUNTIME_STATE, describe_model
    from sb3_slil.experts.storage import expert_algorithms
    from sb3_slil.experts.training import expert_config
    from sb3_slil.tasks import get_task

    task = get_task(env_id)
    mode = task.modes[mode_index]
    # a mode that reuses another task's expert (HalfCheetah2 forward) was trained on that task's env and config
    source = get_task(mode.same_expert_as) if mode.same_expert_as else task
    env_kwargs = source.modes[mode.same_expert_mode].env_kwargs if mode.same_expert_as else mode.env_kwargs
    algo_kwargs, n_envs, _, _ = expert_config(source)
    policy = algo_kwargs.pop("policy")
    venv = DummyVecEnv([lambda: gym.make(source.env_id, **env_kwargs)] * n_envs)
    algo = expert_algorithms()[source.expert_algo]
    description = describe_model(algo(policy, venv, device="cpu", **algo_kwargs))
    venv.close()

    attributes = description["attributes"]
    where = f"{env_id} mode {mode_index}"
    for key in RUN_COUNTERS:
        if _serialized(data.get(key)) or key not in data:
            raise SystemExit(f"{where}: the zip's {key} is not plain JSON")
        attributes[key] = data[key]
    described = {*attributes, *description["attribute_classes"], *OWN_FIELDS, *RUNTIME_STATE, *DERIVED}
    if set(data) != described:
        raise SystemExit(f"{where}: the zip's attributes {sorted(set(data) ^ described)} differ from the config's")
    for key, value in data.items():
        if not _serialized(value) and key in attributes and attributes[key] != value:
            raise SystemExit(f"{where}: the zip says {key}={value!r}, the config {attributes[key]!r}")
    for space in ("observation_space", "action_space"):
        saved, ours = data[space], description[space]
        if ours["type"] == "Box" and (saved.get("dtype") != ours["dtype"] or saved.get("_shape") != ours["shape"]):
            raise SystemExit(f"{where}: {space} is {saved.get('dtype')} {saved.get('_shape')} in the zip, "
                             f"{ours['dtype']} {ours['shape']} for the env")
    saved_kwargs = data["policy_kwargs"]
    readable = {k: v for k, v in saved_kwargs.items() if not k.startswith(":")} if _serialized(saved_kwargs) \
        else saved_kwargs
    ours = {**description["policy_kwargs"],
            **{k: f"<class '{v}'>" for k, v in description["policy_kwargs_classes"].items()}}
    if readable != ours:
        raise SystemExit(f"{where}: policy_kwargs are {readable} in the zip, {ours} in the config")
    return description


def check_both_ways(zip_bytes: bytes, n: int = 256) -> None:
    """SB3's pickled load (our own file) and the safe load agree on weights and actions, bit for bit."""
    from sb3_contrib import TRPO

    from sb3_slil.common.safe_zip import load_model

    pickled = TRPO.load(io.BytesIO(zip_bytes), device="cpu")
    safe = load_model(TRPO, io.BytesIO(zip_bytes), device="cpu")
    for (name, a), (other, b) in zip(pickled.policy.state_dict().items(), safe.policy.state_dict().items(),
                                     strict=True):
        if name != other or not torch.equal(a, b):
            raise SystemExit(f"weights differ at {name}")
    if pickled.observation_space != safe.observation_space or pickled.action_space != safe.action_space:
        raise SystemExit("spaces differ")
    obs = np.random.default_rng(0).normal(size=(n, *pickled.observation_space.shape)).astype(np.float32)
    for deterministic in (True, False):
        actions = []
        for model in (pickled, safe):
            torch.manual_seed(0)
            actions.append(model.predict(obs, deterministic=deterministic)[0])
        if actions[0].tobytes() != actions[1].tobytes():
            raise SystemExit(f"actions differ (deterministic={deterministic})")


def describe_expert(directory: Path) -> List[str]:
    """Add the description to every mode zip of the expert in ``directory``; one line per zip."""
    from sb3_slil.common.atomic import atomic_path
    from sb3_slil.common.safe_zip import SAFE_MEMBER, with_description

    manifest = json.loads((directory / "expert.json").read_text())
    lines = []
    for k, mode in enumerate(manifest["modes"]):
        path = directory / mode["model"]
        old = path.read_bytes()
        with zipfile.ZipFile(io.BytesIO(old)) as archive:
            data = json.loads(archive.read("data"))
        new = with_description(old, config_description(manifest["env_id"], k, data))
        with zipfile.ZipFile(io.BytesIO(old)) as before, zipfile.ZipFile(io.BytesIO(new)) as after:
            names = [n for n in before.namelist() if n != SAFE_MEMBER]
            if [n for n in after.namelist() if n != SAFE_MEMBER] != names \
                    or any(before.read(n) != after.read(n) for n in names):
                raise SystemExit(f"{path}: a member other than {SAFE_MEMBER} would change")
        check_both_ways(new)
        if new != old:
            with atomic_path(path) as tmp:
                tmp.write_bytes(new)
        lines.append(f"{manifest['env_id']} mode {k}: {SAFE_MEMBER} {'written' if new != old else 'unchanged'}; "
                     f"other members byte-identical; pickled and safe loads predict identically")
    return lines


def main(argv=None) -> int:
    from sb3_slil.experts.storage import expert_dir
    from sb3_slil.tasks import TASKS

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", action="append", default=None, help="task id (default: every bundled expert)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    for env_id in args.env or list(TASKS):
        directory = expert_dir(env_id)
        if (directory / "expert.json").is_file():
            print("\n".join(describe_expert(directory)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
