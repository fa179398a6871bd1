"""Loading SLIL and expert zips without unpickling: round trips, tampered zips, refusals, the bundled experts."""

import base64
import io
import json
import shutil
import zipfile
from pathlib import Path

import cloudpickle
import numpy as np
import pytest
import torch
from sb3_contrib import TRPO
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env

from sb3_slil import SLIL
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.paths import DATA_DIR
from sb3_slil.common.safe_zip import SAFE_MEMBER, MissingDescription, load_model, save_model
from sb3_slil.experts import load_expert
from sb3_slil.experts.__main__ import main as experts_cli

TINY = dict(n_steps=64, batch_size=64, n_epochs=2, policy_kwargs={"net_arch": [16]}, seed=0, lambda_gate=1)
BUNDLED_ZIPS = sorted((DATA_DIR / "experts").glob("*/mode*.zip"))


class CreatesFile:
    """Unpickling this opens ``path`` for writing: the file appears exactly when a loader unpickled it."""

    def __init__(self, path):
        self.path = str(path)

    def __reduce__(self):
        return open, (self.path, "w")


def _members(path) -> dict:
    with zipfile.ZipFile(path) as archive:
        return {name: archive.read(name) for name in archive.namelist()}


def _write_zip(path, members: dict) -> Path:
    with zipfile.ZipFile(path, "w") as archive:
        for name, content in members.items():
            archive.writestr(name, content)
    return Path(path)


def _with_pickled_payload(source, target, marker) -> Path:
    """``source`` with one pickled entry of its ``data`` member replaced by a payload that creates ``marker``."""
    members = _members(source)
    data = json.loads(members["data"])
    data["observation_space"] = {":type:": "<class 'gymnasium.spaces.box.Box'>",
                                 ":serialized:": base64.b64encode(cloudpickle.dumps(CreatesFile(marker))).decode()}
    members["data"] = json.dumps(data)
    return _write_zip(target, members)


def _without_description(source, target) -> Path:
    members = _members(source)
    del members[SAFE_MEMBER]
    return _write_zip(target, members)


def _predictions(model, obs):
    out = []
    for deterministic in (True, False):
        torch.manual_seed(0)
        out.append(model.predict(obs, deterministic=deterministic)[0])
    return out


def _assert_same_model(a, b, obs):
    for (name, x), (other, y) in zip(a.policy.state_dict().items(), b.policy.state_dict().items(), strict=True):
        assert name == other and torch.equal(x, y), name
    assert a.observation_space == b.observation_space and a.action_space == b.action_space
    for space in ("observation_space", "action_space"):
        s, t = getattr(a, space), getattr(b, space)
        assert s.dtype == t.dtype
        if hasattr(s, "low"):
            assert s.low.tobytes() == t.low.tobytes() and s.high.tobytes() == t.high.tobytes()
    for pa, pb in zip(_predictions(a, obs), _predictions(b, obs), strict=True):
        assert pa.dtype == pb.dtype and pa.tobytes() == pb.tobytes()  # bitwise, deterministic and sampled


# ------------------------------------------------------------------------------------------------ round trips
@pytest.mark.parametrize("env_id", ["CartPole-v1", "sb3_slil/Reacher1-v0"])  # Discrete and Box actions
def test_safe_round_trip_predicts_bitwise_the_same(env_id, tmp_path, no_unpickling):
    model = SLIL("MlpPolicy", env_id, bc_coef=0.5, **TINY).learn(128)
    model.save(tmp_path / "slil")  # SB3's rule: ".zip" is added
    loaded = SLIL.load(tmp_path / "slil", safe=True, device="cpu")
    obs = np.stack([model.observation_space.sample() for _ in range(64)])
    _assert_same_model(model, loaded, obs)
    saved, restored = model.policy.optimizer.state_dict(), loaded.policy.optimizer.state_dict()
    assert saved["param_groups"] == restored["param_groups"] and saved["state"].keys() == restored["state"].keys()
    for key, state in saved["state"].items():  # Adam's moments come back too, so training continues as it was
        assert all(torch.equal(value, restored["state"][key][name]) for name, value in state.items())
    for name in ("num_timesteps", "n_steps", "batch_size", "n_epochs", "gamma", "learning_rate", "lambda_gate",
                 "bc_coef", "bc_batch_size", "reward", "use_density_reward", "slil_iteration", "_n_updates"):
        assert getattr(loaded, name) == getattr(model, name), name
    assert loaded.clip_range(0.5) == model.clip_range(0.5) and loaded.lr_schedule(0.5) == model.lr_schedule(0.5)
    assert loaded.rollout_buffer_class is model.rollout_buffer_class
    # and it trains on: the env, the bundled demonstrations and flow wired as after SB3's load
    again = SLIL.load(tmp_path / "slil.zip", env=make_vec_env(env_id, n_envs=1), safe=True, device="cpu")
    again.learn(64, reset_num_timesteps=False)
    assert again.num_timesteps == model.num_timesteps + 64


def test_policy_kwargs_with_an_activation_round_trip(tmp_path):
    kwargs = dict(TINY, policy_kwargs={"net_arch": {"pi": [8], "vf": [8]}, "activation_fn": torch.nn.ReLU,
                                       "ortho_init": False, "log_std_init": -1.0})
    model = SLIL("MlpPolicy", "sb3_slil/Reacher1-v0", **kwargs)
    model.save(tmp_path / "m.zip")
    loaded = SLIL.load(tmp_path / "m.zip", safe=True, device="cpu")
    assert loaded.policy_kwargs == model.policy_kwargs
    _assert_same_model(model, loaded, np.zeros((4, 8)))


def test_sac_round_trips_with_its_train_freq_and_entropy_coefficient(tmp_path, no_unpickling):
    """SAC (the Humanoid expert's algorithm): TrainFreq is a tuple holding an Enum, which JSON cannot hold."""
    from stable_baselines3 import SAC

    model = SAC("MlpPolicy", "Pendulum-v1", learning_starts=32, batch_size=16, train_freq=(2, "step"), seed=0,
                policy_kwargs={"net_arch": [8]}, device="cpu").learn(64)
    save_model(model, tmp_path / "sac.zip")  # SAC's own save writes no description
    loaded = load_model(SAC, tmp_path / "sac.zip", device="cpu")
    _assert_same_model(model, loaded, np.stack([model.observation_space.sample() for _ in range(16)]))
    assert loaded.train_freq == model.train_freq and loaded.train_freq.unit == model.train_freq.unit
    assert torch.equal(loaded.log_ent_coef, model.log_ent_coef) and loaded.target_entropy == model.target_entropy
    # a description whose train_freq is not [n, unit] is refused in one line
    members = _members(tmp_path / "sac.zip")
    description = json.loads(members[SAFE_MEMBER])
    description["attributes"]["train_freq"] = [2, "fortnight"]
    members[SAFE_MEMBER] = json.dumps(description)
    with pytest.raises(SLILInputError, match="train_freq must be"):
        load_model(SAC, _write_zip(tmp_path / "bad.zip", members), device="cpu")


# -------------------------------------------------------------------------------------------- tampered zips
def test_pickle_payload_in_data_runs_only_under_the_pickled_load(tmp_path):
    model = SLIL("MlpPolicy", "CartPole-v1", **TINY)
    model.save(tmp_path / "good.zip")
    marker = tmp_path / "marker"
    tampered = _with_pickled_payload(tmp_path / "good.zip", tmp_path / "tampered.zip", marker)

    # the danger: SB3's own load unpickles data and so runs the payload (whatever happens after that)
    try:
        SLIL.load(tampered, device="cpu", safe=False)
    except Exception:  # noqa: BLE001 - the payload's file object is no space: the load fails after running it
        pass
    assert marker.exists(), "the payload should have shown what SB3's pickled load does"
    marker.unlink()

    loaded = SLIL.load(tampered, device="cpu")  # the default load is the safe one
    assert not marker.exists()
    _assert_same_model(model, loaded, np.zeros((4, 4), dtype=np.float32))


def test_pickle_payload_in_the_weights_is_refused(tmp_path):
    SLIL("MlpPolicy", "CartPole-v1", **TINY).save(tmp_path / "good.zip")
    marker = tmp_path / "marker"
    members = _members(tmp_path / "good.zip")
    buffer = io.BytesIO()
    torch.save({"weight": CreatesFile(marker)}, buffer)  # a .pth member holding an object, not tensors
    members["policy.pth"] = buffer.getvalue()
    tampered = _write_zip(tmp_path / "tampered.zip", members)
    with pytest.raises(SLILInputError, match="policy.pth is not a plain tensor file") as info:
        SLIL.load(tampered, safe=True, device="cpu")
    assert "\n" not in str(info.value) and str(tampered) in str(info.value)
    assert not marker.exists()


def test_description_cannot_name_other_classes_or_attributes(tmp_path):
    SLIL("MlpPolicy", "CartPole-v1", **TINY).save(tmp_path / "good.zip")
    cases = {
        "policy_class": ("os.system", "is not one of"),
        "attribute_classes": ({"rollout_buffer_class": "subprocess.Popen"}, "not an allow-listed class"),
        "policy_kwargs_classes": ({"activation_fn": "builtins.eval"}, "not an allow-listed class"),
        "attributes": ({"predict": 1, "n_steps": 64}, "does not have: predict"),
        "algorithm": ("TRPO", "holds a TRPO model, not SLIL"),
    }
    for field, (value, message) in cases.items():
        members = _members(tmp_path / "good.zip")
        description = json.loads(members[SAFE_MEMBER])
        description[field] = value
        members[SAFE_MEMBER] = json.dumps(description)
        path = _write_zip(tmp_path / f"{field}.zip", members)
        with pytest.raises(SLILInputError, match=message):
            SLIL.load(path, safe=True, device="cpu")


# ---------------------------------------------------------------------------------------------- refusals
def test_zip_without_description_is_refused_in_one_line(tmp_path):
    PPO("MlpPolicy", "CartPole-v1", n_steps=64, policy_kwargs={"net_arch": [8]}).save(tmp_path / "sb3.zip")
    with pytest.raises(MissingDescription) as info:
        SLIL.load(tmp_path / "sb3.zip", safe=True)
    message = str(info.value)
    assert "\n" not in message and str(tmp_path / "sb3.zip") in message and SAFE_MEMBER in message
    assert isinstance(info.value, SLILInputError)
    with pytest.raises(SLILInputError, match="holds a TRPO model, not SLIL"):
        SLIL.load(BUNDLED_ZIPS[0], safe=True)
    with pytest.raises(SLILInputError, match="not a zip file"):
        SLIL.load(Path(__file__), safe=True)


def test_undescribable_settings_save_but_refuse_a_safe_load(tmp_path):
    model = SLIL("MlpPolicy", "CartPole-v1", **dict(TINY, learning_rate=lambda progress: 1e-3 * progress))
    with pytest.warns(UserWarning, match="learning_rate"):
        model.save(tmp_path / "schedule.zip")
    with pytest.raises(SLILInputError, match="cannot be loaded safely .*learning_rate"):
        SLIL.load(tmp_path / "schedule.zip", safe=True)
    assert SLIL.load(tmp_path / "schedule.zip", safe=False).learning_rate(1.0) == pytest.approx(1e-3)  # SB3's way


# -------------------------------------------------------------------------------------------------- experts
def _with_optimizers_of(model, path, target) -> Path:
    """``path`` with the optimizer members ``strip_optimizers`` took out put back, from ``model``'s (fresh)
    optimizers: SB3's pickled load insists on every state dict."""
    from stable_baselines3.common.save_util import recursive_getattr

    members = _members(path)
    for name in json.loads(members[SAFE_MEMBER]).get("stripped", []):
        buffer = io.BytesIO()
        torch.save(recursive_getattr(model, name).state_dict(), buffer)
        members[f"{name}.pth"] = buffer.getvalue()
    return _write_zip(target, members)


@pytest.mark.parametrize("path", BUNDLED_ZIPS, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_bundled_expert_loads_safely_and_predicts_as_the_pickled_load(path, tmp_path):
    from sb3_slil.experts.storage import MANIFEST, expert_algorithms

    algo = expert_algorithms()[json.loads((path.parent / MANIFEST).read_text())["algo"]]  # TRPO; Humanoid: SAC
    safe = load_model(algo, path, device="cpu")
    # our own bundled file, read SB3's way: the reference (bundled experts ship without optimizer state)
    pickled = algo.load(_with_optimizers_of(safe, path, tmp_path / "whole.zip"), device="cpu")
    obs = np.random.default_rng(1).normal(size=(128, *pickled.observation_space.shape)).astype(np.float32)
    _assert_same_model(pickled, safe, obs)
    with zipfile.ZipFile(path) as archive:
        data = json.loads(archive.read("data"))
    plain = {k: v for k, v in data.items() if not (isinstance(v, dict) and ":serialized:" in v)}
    for name, value in plain.items():  # every setting SB3 stored as plain JSON, the description states alike
        assert getattr(safe, name) == value, name
    assert safe.policy_kwargs == pickled.policy_kwargs and safe.lr_schedule(0.3) == pickled.lr_schedule(0.3)


def test_load_expert_unpickles_nothing(no_unpickling):
    with pytest.raises(AssertionError, match="an unpickling load was called"):
        TRPO.load(BUNDLED_ZIPS[0], device="cpu")  # the fixture does stop SB3's own load
    expert = load_expert("sb3_slil/Reacher2-v0")
    assert expert.n_modes == 2
    actions, modes = expert.predict(np.zeros((3, 8)), deterministic=True)
    assert actions.shape == (3, 2) and modes.shape == (3,)


@pytest.fixture
def tampered_expert(tmp_path):
    """A copy of the bundled CartPole expert whose zip's data member carries a file-creating payload."""
    directory = tmp_path / "expert"
    shutil.copytree(DATA_DIR / "experts" / "CartPole-v1", directory)
    marker = tmp_path / "marker"
    _with_pickled_payload(DATA_DIR / "experts" / "CartPole-v1" / "mode0.zip", directory / "mode0.zip", marker)
    return directory, marker


def test_tampered_expert_runs_no_code(tampered_expert, tmp_path, capsys):
    directory, marker = tampered_expert
    try:
        load_expert(directory, safe=False)
    except Exception:  # noqa: BLE001 - as above: the pickled load fails after running the payload
        pass
    assert marker.exists()
    marker.unlink()

    expert = load_expert(directory)
    assert not marker.exists()
    bundled = load_expert("CartPole-v1")
    obs = np.random.default_rng(0).normal(size=(32, 4)).astype(np.float32)
    assert np.array_equal(expert.predict(obs, deterministic=True)[0], bundled.predict(obs, deterministic=True)[0])

    out = tmp_path / "demos.npz"
    argv = ["record", "--env", "CartPole-v1", "--n-episodes", "1", "--expert", str(directory), "--out", str(out)]
    assert experts_cli(argv) == 0
    assert out.is_file() and not marker.exists()


def test_record_refuses_an_undescribed_expert_unless_told(tmp_path, capsys):
    directory = tmp_path / "old"
    shutil.copytree(DATA_DIR / "experts" / "CartPole-v1", directory)
    bundled = DATA_DIR / "experts" / "CartPole-v1" / "mode0.zip"  # as SB3 saved it: with its optimizer
    whole = _with_optimizers_of(load_model(TRPO, bundled, device="cpu"), bundled, tmp_path / "whole.zip")
    _without_description(whole, directory / "mode0.zip")
    argv = ["record", "--env", "CartPole-v1", "--n-episodes", "1", "--expert", str(directory),
            "--out", str(tmp_path / "demos.npz")]
    assert experts_cli(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(directory / "mode0.zip") in err and "--unsafe-pickle" in err
    assert experts_cli([*argv, "--unsafe-pickle"]) == 0
    assert (tmp_path / "demos.npz").is_file()
