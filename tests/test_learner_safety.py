"""Every method's learner saves in a format that loads without unpickling by default: round trips, tampered
zips, another method's zip, a cut zip, settings a file may not set, and RL-Zoo's schedules."""

import base64
import io
import json
import zipfile

import cloudpickle
import numpy as np
import pytest
import torch

from sb3_slil.baselines import METHODS, load_learner, make_learner
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.learner_zip import WEIGHTS_MEMBER, LegacyLearner
from sb3_slil.common.safe_zip import SAFE_MEMBER
from sb3_slil.experts import load_demonstrations

PPO_TINY = dict(n_envs=1, n_steps=64, batch_size=64, n_epochs=1, policy_kwargs={"net_arch": [8]})
TINY = {
    "slil": PPO_TINY,
    "bc": dict(n_epochs=1, policy_kwargs={"net_arch": [8]}),
    "gail": dict(PPO_TINY, demo_batch_size=64, n_disc_updates_per_round=1),
    "kde": dict(PPO_TINY, lambda_gate=1),
    "dril": dict(PPO_TINY, ensemble_epochs=1),
    "pwil_ppo": PPO_TINY,
    "pwil": dict(policy_kwargs={"net_arch": [8]}, learning_starts=32, buffer_size=500, batch_size=32,
                 expert_transitions=100),
    "gpril": dict(n_steps=64, predecessor_steps=2, policy_steps=2, flow_transforms=1, predecessor_net_arch=[8],
                  policy_kwargs={"net_arch": [8]}),
}
SB3_BASED = ("slil", "kde", "dril", "pwil", "pwil_ppo")  # SB3 algorithms: SB3's zip plus the safe description
OWN_FORMAT = ("bc", "gail", "gpril")  # the learner-zip format


def _env(method):
    return "sb3_slil/Reacher1-v0" if method == "pwil" else "CartPole-v1"  # SAC needs Box actions


def _saved(method, tmp_path, steps=64):
    env_id = _env(method)
    demonstrations = {"demonstrations": load_demonstrations(env_id, n=2)} if method == "slil" else \
        {"n_demonstrations": 2}
    learner = make_learner(method, env_id, seed=0, device="cpu", **demonstrations, **TINY[method]).learn(steps)
    path = tmp_path / f"{method}.zip"
    learner.save(path)
    return learner, path


class CreatesFile:
    """Unpickling this opens ``path`` for writing: the file appears exactly when a loader unpickled it."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return open, (self.path, "w")


def _members(path):
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _write(path, members):
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return path


def _pickled_payload(marker):
    return {":type:": "<class 'gymnasium.spaces.box.Box'>",
            ":serialized:": base64.b64encode(cloudpickle.dumps(CreatesFile(marker))).decode()}


@pytest.mark.parametrize("method", list(METHODS))
def test_every_learner_round_trips_without_unpickling(method, tmp_path, no_unpickling):
    learner, path = _saved(method, tmp_path)
    loaded = load_learner(method, path, device="cpu")
    import gymnasium as gym

    space = gym.make(_env(method)).observation_space
    space.seed(0)
    obs = np.stack([space.sample() for _ in range(8)]).astype(np.float32)
    np.testing.assert_array_equal(learner.predict(obs, deterministic=True)[0],
                                  loaded.predict(obs, deterministic=True)[0])


@pytest.mark.parametrize("method", SB3_BASED)
def test_a_payload_in_sb3_s_data_never_runs_under_the_default_load(method, tmp_path):
    _, path = _saved(method, tmp_path)
    marker = tmp_path / "marker"
    members = _members(path)
    data = json.loads(members["data"])
    data["observation_space"] = _pickled_payload(marker)
    tampered = _write(tmp_path / "tampered.zip", members | {"data": json.dumps(data)})
    load_learner(method, tampered, device="cpu")  # the description is intact: it loads, from that alone
    assert not marker.exists()
    with pytest.raises(Exception):  # noqa: B017 - the payload's file object is no space: the load fails after it
        load_learner(method, tampered, device="cpu", safe=False)
    assert marker.exists(), "the pickled load should run the payload: the test would not see a leak otherwise"


@pytest.mark.parametrize("method", list(METHODS))
def test_a_payload_in_the_weights_is_refused_in_one_line(method, tmp_path):
    _, path = _saved(method, tmp_path)
    marker = tmp_path / "marker"
    buffer = io.BytesIO()
    torch.save({"weight": CreatesFile(marker)}, buffer)
    member = WEIGHTS_MEMBER if method in OWN_FORMAT else "policy.pth"
    tampered = _write(tmp_path / "tampered.zip", _members(path) | {member: buffer.getvalue()})
    with pytest.raises(SLILInputError, match="not a plain tensor file") as info:
        load_learner(method, tampered, device="cpu")
    assert "\n" not in str(info.value) and not marker.exists()


@pytest.mark.parametrize("method", OWN_FORMAT)
def test_a_zip_of_the_old_pickled_format_loads_only_when_told_unsafe(method, tmp_path):
    from stable_baselines3.common.save_util import save_to_zip_file

    marker = tmp_path / "marker"
    path = tmp_path / "old.zip"
    save_to_zip_file(path, data={"method": method, "env_id": "CartPole-v1", "payload": CreatesFile(marker)},
                     params={})
    with pytest.raises(LegacyLearner, match="safe=False"):
        load_learner(method, path, device="cpu")
    assert not marker.exists()


def test_another_method_s_zip_is_refused_naming_both(tmp_path):
    _, slil = _saved("slil", tmp_path)
    _, pwil_ppo = _saved("pwil_ppo", tmp_path)
    _, bc = _saved("bc", tmp_path)
    for method, path, saved in [("slil", pwil_ppo, "pwil_ppo"), ("pwil_ppo", slil, "slil"), ("gail", bc, "bc"),
                                ("bc", slil, "slil")]:
        with pytest.raises(SLILInputError, match=f"holds a '{saved}' learner, not '{method}'"):
            load_learner(method, path, device="cpu")


@pytest.mark.parametrize("method", ["slil", "bc"])
def test_a_cut_zip_is_named_damaged_in_one_line(method, tmp_path):
    _, path = _saved(method, tmp_path)
    content = path.read_bytes()
    for keep in (len(content) // 2, len(content) - 30):
        cut = tmp_path / f"cut{keep}.zip"
        cut.write_bytes(content[:keep])
        with pytest.raises(SLILInputError, match="damaged") as info:
            load_learner(method, cut, device="cpu")
        assert "\n" not in str(info.value) and str(cut) in str(info.value)


@pytest.mark.parametrize("field, value, message", [("bc_coef", -5.0, "bc_coef must be"),
                                                   ("lambda_gate", 0, "lambda_gate must be")])
@pytest.mark.parametrize("safe", [True, False])
def test_a_loaded_slil_goes_through_the_constructor_s_checks(field, value, message, safe, tmp_path):
    from sb3_slil import SLIL

    _, path = _saved("slil", tmp_path)
    members = _members(path)
    description, data = json.loads(members[SAFE_MEMBER]), json.loads(members["data"])
    description["attributes"][field] = data[field] = value
    tampered = _write(tmp_path / "tampered.zip", members | {SAFE_MEMBER: json.dumps(description),
                                                            "data": json.dumps(data)})
    with pytest.raises(SLILInputError, match=message):
        SLIL.load(tampered, device="cpu", safe=safe)


def test_rl_zoo_s_schedules_are_described(tmp_path, no_unpickling):
    """RL-Zoo hands SB3 ``constant_fn`` for numbers and its ``linear_schedule`` for ``lin_<x>``."""
    import warnings

    from rl_zoo3.utils import linear_schedule
    from stable_baselines3.common.utils import constant_fn

    from sb3_slil import SLIL

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # constant_fn's deprecation
        learning_rate = constant_fn(3e-4)
    model = SLIL("MlpPolicy", "CartPole-v1", demonstrations=load_demonstrations("CartPole-v1", n=2), device="cpu",
                 learning_rate=learning_rate, clip_range=linear_schedule(0.2),
                 **{k: v for k, v in PPO_TINY.items() if k != "n_envs"})
    model.save(tmp_path / "zoo.zip")
    loaded = SLIL.load(tmp_path / "zoo.zip", device="cpu")
    for progress in (1.0, 0.5, 0.1):
        assert loaded.lr_schedule(progress) == pytest.approx(3e-4)
        assert loaded.clip_range(progress) == pytest.approx(0.2 * progress)


@pytest.mark.parametrize("method, task", [("slil", "CartPole-v1"), ("pwil", "sb3_slil/Reacher1-v0")])
def test_a_resumed_runner_cell_unpickles_nothing(method, task, tmp_path, no_unpickling):
    """The runner reopens each chunk's learner from the cell folder's checkpoint (model, VecNormalize statistics,
    SAC's replay buffer): a folder a cluster shares, so nothing in it may be unpickled."""
    from runner.cells import Cell
    from runner.train import train_learner_cell

    overrides = {k: v for k, v in TINY[method].items() if not (method == "slil" and k == "n_envs")}
    cell = Cell.make("comparison", task, method, 2, 0, 128, overrides)
    if method == "slil":
        # SLIL's default flow for n_demonstrations=2 would be fitted first (minutes); the bundled one will do
        cell = Cell.make("ablation", task, method, None, 0, 128, {**overrides, "n_envs": 1})
    rows = train_learner_cell(cell, tmp_path, 64, 1)
    assert [r["env_steps"] for r in rows] == [64, 128]  # the second chunk reopened the first's checkpoint
