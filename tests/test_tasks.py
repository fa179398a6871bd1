import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env

from sb3_slil.common.errors import UnknownTaskError
from sb3_slil.tasks import TASK_IDS, TASKS, get_task
from sb3_slil.tasks.half_cheetah import BACKWARD, FORWARD
from sb3_slil.tasks.reacher import REACH_RADIUS, target_positions


def test_ten_tasks_in_paper_order():
    assert len(TASK_IDS) == 10
    assert TASK_IDS[0] == "CartPole-v1" and TASK_IDS[-1] == "Humanoid-v4"


@pytest.mark.parametrize("env_id", TASK_IDS)
def test_task_makes_and_passes_check_env(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs.astype(env.observation_space.dtype))
    env.close()


def test_registration_needs_no_import_and_loads_no_torch():
    code = (
        "import sys, gymnasium as gym\n"
        "assert 'torch' not in sys.modules, 'import gymnasium pulled in torch'\n"
        "env = gym.make('sb3_slil/Reacher4-v0'); env.reset(seed=0)\n"
        "print(env.spec.max_episode_steps)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "50"


def _place_fingertip(env, xy):
    """Put the arm's fingertip at ``xy`` by inverse kinematics (links 0.1 and 0.11)."""
    l1, l2 = 0.1, 0.11
    x, y = xy
    c2 = (x * x + y * y - l1 * l1 - l2 * l2) / (2 * l1 * l2)
    q2 = np.arccos(np.clip(c2, -1, 1))
    q1 = np.arctan2(y, x) - np.arctan2(l2 * np.sin(q2), l1 + l2 * np.cos(q2))
    env.unwrapped.set_state(np.array([q1, q2]), np.zeros(2))


@pytest.mark.parametrize("n_targets", [1, 2, 4])
def test_reacher_reports_the_target_reached_as_mode(n_targets):
    env = gym.make(f"sb3_slil/Reacher{n_targets}-v0")
    env.reset(seed=0)
    for k, target in enumerate(target_positions(n_targets)):
        _place_fingertip(env, target)
        _, reward, _, _, info = env.step(np.zeros(2, dtype=np.float32))
        assert info["mode"] == k and info["target_reached"]
        assert -REACH_RADIUS < reward <= 0  # nearest-target reward: at any target, close to zero


def test_reacher_observation_does_not_reveal_the_targets():
    a, b = gym.make("sb3_slil/Reacher4-v0"), gym.make("sb3_slil/Reacher2-v0")
    obs_a, _ = a.reset(seed=3)
    obs_b, _ = b.reset(seed=3)
    assert obs_a.shape == (8,)
    np.testing.assert_allclose(obs_a, obs_b)  # same arm state, different targets: same observation


def test_reacher_mode_agnostic_reward_vs_per_mode_reward():
    targets = target_positions(4)
    agnostic = gym.make("sb3_slil/Reacher4-v0")
    only_first = gym.make("sb3_slil/Reacher4-v0", target=0)
    for env in (agnostic, only_first):
        env.reset(seed=0)
        _place_fingertip(env, targets[2])
    _, r_agnostic, _, _, _ = agnostic.step(np.zeros(2, dtype=np.float32))
    _, r_first, _, _, info = only_first.step(np.zeros(2, dtype=np.float32))
    assert info["mode"] == 2
    assert r_agnostic > -REACH_RADIUS  # at target 2: near zero for the mode-agnostic reward
    assert r_first < -0.1  # but far from target 0


def _run_with_velocity(env, sign, steps=20):
    env.reset(seed=0)
    rewards, infos = [], []
    for _ in range(steps):
        qpos, qvel = env.unwrapped.data.qpos.copy(), env.unwrapped.data.qvel.copy()
        qvel[0] = 3.0 * sign
        env.unwrapped.set_state(qpos, qvel)
        _, r, _, _, info = env.step(np.zeros(6, dtype=np.float32))
        rewards.append(r)
        infos.append(info)
    return np.array(rewards), infos


def test_half_cheetah2_mode_is_the_sign_of_running_velocity():
    env = gym.make("sb3_slil/HalfCheetah2-v0")
    _, forward = _run_with_velocity(env, +1)
    _, backward = _run_with_velocity(env, -1)
    assert forward[-1]["mode"] == FORWARD and backward[-1]["mode"] == BACKWARD


def test_half_cheetah2_mode_agnostic_reward_pays_speed_either_way():
    env = gym.make("sb3_slil/HalfCheetah2-v0")
    rewards_fwd, infos_fwd = _run_with_velocity(env, +1)
    rewards_bwd, infos_bwd = _run_with_velocity(env, -1)
    speed_bwd = np.array([abs(i["x_velocity"]) for i in infos_bwd])
    assert rewards_bwd.mean() > 1.0 and rewards_fwd.mean() > 1.0
    np.testing.assert_allclose(rewards_bwd, speed_bwd + np.array([i["reward_ctrl"] for i in infos_bwd]))
    backward_runner = gym.make("sb3_slil/HalfCheetah2-v0", direction=-1)
    rewards, _ = _run_with_velocity(backward_runner, +1)
    assert rewards.mean() < -1.0  # the per-mode reward of the backward expert punishes running forward


def test_unknown_task_is_one_clear_error():
    with pytest.raises(UnknownTaskError, match="unknown task 'Reacher3-v0'; the paper's tasks are") as caught:
        get_task("Reacher3-v0")
    assert isinstance(caught.value, KeyError) and str(caught.value).startswith("unknown task")  # no quotes


def test_multimodal_tasks_state_their_mode_probabilities():
    for env_id, expected in [("sb3_slil/Reacher2-v0", 2), ("sb3_slil/Reacher4-v0", 4),
                             ("sb3_slil/HalfCheetah2-v0", 2)]:
        task = TASKS[env_id]
        assert len(task.modes) == expected
        np.testing.assert_allclose([m.probability for m in task.modes], 1.0 / expected)
