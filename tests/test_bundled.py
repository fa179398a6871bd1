"""The data the package ships: an expert, demonstrations, statistics and a pretrained flow for every task."""

import gymnasium as gym
import numpy as np
import pytest

from sb3_slil.common.paths import DATA_DIR
from sb3_slil.experts import expert_stats, load_demonstrations, load_expert
from sb3_slil.experts.demonstrations import N_TEST_EPISODES
from sb3_slil.flows import load_pretrained
from sb3_slil.tasks import TASK_IDS, TASKS


def test_bundled_data_stays_under_64_mb():
    """A guard against checking in a replay buffer or a run folder, not a tight fit.

    It was 50 MiB until the SAC Humanoid expert walked: its 25 demonstrations (376-d states, mostly 1000-step
    episodes) are 24 MiB compressed where the falling TRPO expert's 162-step ones were 4, and its SAC zip (actor,
    twin critics and their target, optimizer states SB3's loader requires) is 7 MiB."""
    total = sum(p.stat().st_size for p in DATA_DIR.rglob("*") if p.is_file())
    assert total < 64 * 2**20, f"bundled data is {total / 2**20:.1f} MB"


def test_each_expert_is_shipped_once_and_without_optimizer_state():
    import hashlib
    import zipfile

    zips = sorted((DATA_DIR / "experts").glob("*/*.zip"))
    digests = [hashlib.sha256(path.read_bytes()).hexdigest() for path in zips]
    assert len(set(digests)) == len(digests), "a bundled expert zip is a byte copy of another"
    for path in zips:
        with zipfile.ZipFile(path) as archive:
            assert not [n for n in archive.namelist() if n.endswith("optimizer.pth")], path


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_expert_is_bundled_with_its_modes(env_id):
    expert = load_expert(env_id)
    task = TASKS[env_id]
    assert expert.n_modes == len(task.modes)
    np.testing.assert_allclose(expert.mode_probabilities, [m.probability for m in task.modes])
    env = gym.make(env_id)
    obs, _ = env.reset(seed=0)
    action, _ = expert.predict(obs, deterministic=True)
    assert env.action_space.contains(action)


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_at_least_25_training_trajectories_are_bundled(env_id):
    trajectories = load_demonstrations(env_id)
    assert len(trajectories) >= 25
    assert len(load_demonstrations(env_id, n=4)) == 4
    env = gym.make(env_id)
    assert trajectories[0].obs.shape[1:] == env.observation_space.shape
    if TASKS[env_id].multimodal:
        modes = {t.infos[-1]["mode"] for t in trajectories}
        assert len(modes) > 1, f"{env_id}: demonstrations show a single mode"


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_expert_is_clearly_above_random(env_id):
    stats = expert_stats(env_id)
    expert, random = stats["expert"], stats["random"]
    assert expert["episodes"] == random["episodes"] == 50
    margin = expert["mean"] - random["mean"]
    assert margin > 3 * (expert["std"] + random["std"]) / np.sqrt(50) and margin > 0.2 * abs(random["mean"])


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_pretrained_flow_is_bundled(env_id):
    flow = load_pretrained(env_id, device="cpu")
    env = gym.make(env_id)
    assert flow.env_id == env_id and flow.metadata["env_id"] == env_id  # so another task's flow can be refused
    assert flow.dim == env.observation_space.shape[0]
    assert flow.calibration is not None
    obs, _ = env.reset(seed=0)
    assert np.isfinite(flow.log_prob(obs.astype(np.float32))).all()


@pytest.mark.parametrize("env_id", ["CartPole-v1", "sb3_slil/Reacher2-v0"])
def test_test_split_is_regenerated_identically_and_cached(env_id, tmp_path, monkeypatch):
    monkeypatch.setenv("SB3_SLIL_CACHE", str(tmp_path / "a"))
    first = load_demonstrations(env_id, "test", n=3)
    cached = list((tmp_path / "a" / "demonstrations").iterdir())
    assert len(cached) == 1 and f"-{N_TEST_EPISODES}.npz" in cached[0].name
    monkeypatch.setenv("SB3_SLIL_CACHE", str(tmp_path / "b"))
    second = load_demonstrations(env_id, "test", n=3)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a.obs, b.obs)
    train = load_demonstrations(env_id, "train", n=3)
    assert not np.array_equal(train[0].obs[:5], first[0].obs[:5]), "test split must differ from the train split"


def test_the_cached_flow_of_n_demonstrations_is_keyed_by_the_demonstrations(tmp_path, monkeypatch):
    """Re-recorded demonstrations (a retrained expert) must never meet a flow fitted to the old ones."""
    import shutil

    from sb3_slil.experts import demonstrations
    from sb3_slil.flows.pretrained import pretrained_path

    before = pretrained_path("Hopper-v4", n_trajectories=4)
    copy = tmp_path / "Hopper-v4-train.npz"
    shutil.copy(demonstrations.bundled_path("Hopper-v4"), copy)
    copy.write_bytes(copy.read_bytes() + b"\0")  # other bytes: other demonstrations
    monkeypatch.setattr(demonstrations, "bundled_path", lambda env_id: copy)
    assert pretrained_path("Hopper-v4", n_trajectories=4) != before
    assert pretrained_path("Hopper-v4") == DATA_DIR / "flows" / "Hopper-v4-dcnf.zip"  # the bundled one stays put
