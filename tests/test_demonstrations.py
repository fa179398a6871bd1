import zipfile

import numpy as np
import pytest
from imitation.data.types import TrajectoryWithRew

from sb3_slil.common.errors import SLILInputError
from sb3_slil.experts.demonstrations import (
    FORMAT_VERSION,
    demonstrations_env_id,
    episode_modes,
    read_demonstrations,
    record_demonstrations,
    save_demonstrations,
    validate_trajectories,
)
from sb3_slil.experts.policy import Expert, ExpertComponent


def _trajectories(n=3, length=5, obs_dim=4, discrete=True, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        acts = rng.integers(0, 2, size=length) if discrete else rng.uniform(-1, 1, size=(length, 2))
        out.append(TrajectoryWithRew(obs=rng.normal(size=(length + 1, obs_dim)).astype(np.float32), acts=acts,
                                     infos=None, terminal=True, rews=np.ones(length, dtype=np.float32)))
    return out


@pytest.fixture
def good_file(tmp_path):
    return save_demonstrations(tmp_path / "demo.npz", "CartPole-v1", _trajectories(), [-1, -1, -1], seed=0)


def _rewrite(path, **changes):
    with np.load(path, allow_pickle=False) as data:
        fields = {k: data[k] for k in data.files}
    fields.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        del fields[key]
    np.savez(path, **fields)
    return path


def test_round_trip(good_file):
    trajectories = read_demonstrations(good_file, "CartPole-v1")
    originals = _trajectories()
    assert len(trajectories) == 3
    for got, want in zip(trajectories, originals, strict=False):
        np.testing.assert_array_equal(got.obs, want.obs)
        np.testing.assert_array_equal(got.acts, want.acts)
        assert got.terminal


def test_missing_file(tmp_path):
    with pytest.raises(SLILInputError, match="no such demonstration file"):
        read_demonstrations(tmp_path / "nope.npz")


def test_truncated_file(good_file):
    data = good_file.read_bytes()
    good_file.write_bytes(data[: len(data) // 2])
    with pytest.raises(SLILInputError, match="not a readable .npz demonstration file"):
        read_demonstrations(good_file)


def test_not_an_npz(tmp_path):
    path = tmp_path / "demo.npz"
    path.write_text("hello")
    with pytest.raises(SLILInputError, match="not a readable"):
        read_demonstrations(path)


def test_pickle_payload_is_never_loaded(good_file, tmp_path):
    evil = tmp_path / "evil.npz"
    with np.load(good_file, allow_pickle=False) as data:
        fields = {k: data[k] for k in data.files}
    fields["obs"] = np.array([{"a": 1}], dtype=object)
    np.savez(evil, **fields)
    with pytest.raises(SLILInputError, match="pickled objects"):
        read_demonstrations(evil)


def test_missing_field(good_file):
    _rewrite(good_file, acts=None)
    with pytest.raises(SLILInputError, match="missing field 'acts'"):
        read_demonstrations(good_file)


def test_nan_is_located(good_file):
    with np.load(good_file) as data:
        obs = data["obs"].copy()
    obs[8, 1] = np.nan
    _rewrite(good_file, obs=obs)
    with pytest.raises(SLILInputError, match=r"trajectory 1 field 'obs' holds NaN or inf at step 2"):
        read_demonstrations(good_file)


def test_inconsistent_lengths(good_file):
    _rewrite(good_file, lengths=np.array([5, 5, 6]))
    with pytest.raises(SLILInputError, match="field 'obs' has 18 rows, but 'lengths' implies 19"):
        read_demonstrations(good_file)


def test_observation_shape_must_match_env(tmp_path):
    path = save_demonstrations(tmp_path / "d.npz", "CartPole-v1", _trajectories(obs_dim=5), [-1] * 3, 0)
    with pytest.raises(SLILInputError, match=r"field 'obs' has shape \(5,\) per step, but CartPole-v1"):
        read_demonstrations(path)


def test_action_space_must_match_env(tmp_path):
    path = save_demonstrations(tmp_path / "d.npz", "CartPole-v1", _trajectories(discrete=False), [-1] * 3, 0)
    with pytest.raises(SLILInputError, match="field 'acts' must hold integer actions"):
        read_demonstrations(path)
    bad = [TrajectoryWithRew(obs=t.obs, acts=t.acts + 5, infos=None, terminal=True, rews=t.rews)
           for t in _trajectories()]
    path = save_demonstrations(tmp_path / "e.npz", "CartPole-v1", bad, [-1] * 3, 0)
    with pytest.raises(SLILInputError, match="actions outside"):
        read_demonstrations(path)


def test_recorded_on_another_env(good_file):
    with pytest.raises(SLILInputError, match="was made for CartPole-v1, not Hopper-v4"):
        read_demonstrations(good_file, "Hopper-v4")
    assert demonstrations_env_id(good_file) == "CartPole-v1"
    # deliberate transfer: the id may differ, but the file must still fit the other env's spaces
    with pytest.warns(UserWarning, match="made for CartPole-v1, not Hopper-v4"), \
            pytest.raises(SLILInputError, match=r"has shape \(4,\) per step, but Hopper-v4"):
        read_demonstrations(good_file, "Hopper-v4", allow_other_env=True)


def test_future_format_version(good_file):
    _rewrite(good_file, format=np.asarray(FORMAT_VERSION + 1))
    with pytest.raises(SLILInputError, match="format version"):
        read_demonstrations(good_file)


def test_pickle_free_on_disk(good_file):
    with zipfile.ZipFile(good_file) as archive:
        for name in archive.namelist():
            assert name.endswith(".npy")
            header = archive.read(name)[:128]
            assert b"'descr': '|O'" not in header


def _reacher_expert(seed=0):
    from stable_baselines3 import PPO

    models = [PPO("MlpPolicy", "sb3_slil/Reacher2-v0", n_steps=64, batch_size=64, seed=s,
                  policy_kwargs={"net_arch": [8]}) for s in (0, 1)]
    return Expert([ExpertComponent(m) for m in models], [0.5, 0.5], seed=seed)


def test_record_multimodal_keeps_episode_modes_and_is_seeded(tmp_path):
    path = record_demonstrations("sb3_slil/Reacher2-v0", 6, seed=4, out=tmp_path / "a.npz",
                                 expert=_reacher_expert())
    again = record_demonstrations("sb3_slil/Reacher2-v0", 6, seed=4, out=tmp_path / "b.npz",
                                  expert=_reacher_expert())
    first, second = read_demonstrations(path), read_demonstrations(again)
    assert len(first) == 6 and all(len(t.acts) == 50 for t in first)
    for a, b in zip(first, second, strict=False):
        np.testing.assert_array_equal(a.obs, b.obs)
    modes = episode_modes(first)
    assert set(modes) <= {0, 1}
    assert all(t.infos[-1]["mode"] == m for t, m in zip(first, modes, strict=False))


def test_failed_record_leaves_the_previous_file(good_file, monkeypatch):
    import sb3_slil.experts.demonstrations as demos

    before = good_file.read_bytes()

    def crash(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(np, "savez_compressed", crash)
    with pytest.raises(KeyboardInterrupt):
        demos.save_demonstrations(good_file, "CartPole-v1", _trajectories(n=1), [-1], 0)
    assert good_file.read_bytes() == before


def _with(trajectory, **fields):
    values = dict(obs=trajectory.obs, acts=trajectory.acts, infos=None, terminal=True, rews=trajectory.rews)
    values.update(fields)
    return TrajectoryWithRew(**values)


@pytest.mark.parametrize("field, row", [("obs", 3), ("acts", 0), ("rews", 4)])
def test_in_memory_trajectories_get_the_file_checks(field, row):
    """A trajectory list used to skip the NaN/inf checks that files get (issue 11, item 3)."""
    trajectories = _trajectories(discrete=False)
    values = getattr(trajectories[2], field).astype(np.float32).copy()
    values[row] = np.inf if field == "acts" else np.nan
    trajectories[2] = _with(trajectories[2], **{field: values})
    message = rf"^demos: trajectory 2 field '{field}' holds NaN or inf at step {row}$"
    with pytest.raises(SLILInputError, match=message):
        validate_trajectories(trajectories, "demos")


def test_in_memory_trajectories_must_fit_the_spaces():
    import gymnasium as gym

    assert len(validate_trajectories(iter(_trajectories()), "demos", env_id="CartPole-v1")) == 3
    with pytest.raises(SLILInputError, match=r"trajectory 0 field 'obs' has shape \(5,\) per step, but CartPole"):
        validate_trajectories(_trajectories(obs_dim=5), "demos", env_id="CartPole-v1")
    with pytest.raises(SLILInputError, match="trajectory 0 field 'acts' must hold integer actions"):
        validate_trajectories(_trajectories(discrete=False), "demos", env_id="CartPole-v1")
    box = gym.spaces.Box(-1, 1, (3,))
    with pytest.raises(SLILInputError, match=r"trajectory 0 field 'acts' has shape \(2,\) per step, but the env"):
        validate_trajectories(_trajectories(discrete=False), "demos", action_space=box)
    mixed = _trajectories() + _trajectories(n=1, obs_dim=6)
    with pytest.raises(SLILInputError, match=r"trajectory 3 field 'obs' has shape \(6,\) per step, trajectory 0"):
        validate_trajectories(mixed, "demos")
    with pytest.raises(SLILInputError, match="demos: no trajectories"):
        validate_trajectories([], "demos")
    with pytest.raises(SLILInputError, match="trajectory 1 is a dict, not an imitation Trajectory"):
        validate_trajectories([_trajectories()[0], {"obs": 1}], "demos")


def test_box_actions_outside_the_bounds_are_refused_with_a_count():
    """Issue 28 §4: a list's Box actions were not checked against the bounds (a RescaleAction left 69% outside)."""
    import gymnasium as gym

    box = gym.spaces.Box(-0.5, 0.5, (2,))
    inside = _trajectories(discrete=False)
    inside = [_with(t, acts=np.clip(t.acts, -0.5, 0.5)) for t in inside]
    inside[0] = _with(inside[0], acts=np.full_like(inside[0].acts, 0.5 * (1 + 1e-7)))  # within the tolerance
    assert len(validate_trajectories(inside, "demos", action_space=box)) == 3
    outside = list(inside)
    acts = outside[1].acts.copy()
    acts[0, 1], acts[3, 0] = 0.6, -0.51
    outside[1] = _with(outside[1], acts=acts)
    message = (r"^demos: trajectory 1 field 'acts' has 2 of 10 coordinates outside the env's action bounds "
               r"\[-0.5, 0.5\]$")
    with pytest.raises(SLILInputError, match=message):
        validate_trajectories(outside, "demos", action_space=box)
    uneven = gym.spaces.Box(np.array([-1.0, -0.25], dtype=np.float32), np.array([1.0, 0.25], dtype=np.float32))
    acts = np.zeros((5, 2), dtype=np.float32)
    acts[:, 0], acts[2, 1] = -1.0, 0.3
    with pytest.raises(SLILInputError, match=r"^demos: trajectory 0 field 'acts' has 1 of 10 coordinates outside "
                                             r"the env's action bounds \[\[-1, -0.25\], \[1, 0.25\]\]$"):
        validate_trajectories([_with(inside[1], acts=acts)], "demos", action_space=uneven)


def test_discrete_actions_out_of_range_are_counted_and_messages_say_the_env_s_once():
    import gymnasium as gym

    bad = _trajectories()
    bad[2] = _with(bad[2], acts=np.array([0, 1, 2, -1, 1]))
    with pytest.raises(SLILInputError, match=r"^demos: trajectory 2 field 'acts' holds 2 of 5 actions outside the "
                                             r"env's Discrete\(2\) \(integers 0 to 1\)$"):
        validate_trajectories(bad, "demos", action_space=gym.spaces.Discrete(2))
    with pytest.raises(SLILInputError, match=r"outside CartPole-v1's Discrete\(2\)"):
        validate_trajectories(bad, "demos", env_id="CartPole-v1")
    with pytest.raises(SLILInputError, match="integer actions for the env's Discrete space") as info:
        validate_trajectories(_trajectories(discrete=False), "demos", action_space=gym.spaces.Discrete(2))
    assert "'s's" not in str(info.value)
