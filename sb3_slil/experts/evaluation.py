"""Expert and random-policy returns on a task's mode-agnostic reward: the two ends of the paper's scaled return.

``measure_stats`` plays fresh episodes; ``expert_stats`` returns the bundled measurement (or measures once and
caches when nothing is bundled).  On an env other than the paper's tasks nothing is bundled: ``measure_stats``
takes the caller's expert, and ``evaluate_learner`` scales returns by the ``reference`` returns it is given (none
given: it reports the raw return, and ``scaled_return`` is None).
"""

from __future__ import annotations

import json
from typing import Any, Dict, Optional, Sequence

import gymnasium as gym
import numpy as np
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.vec_env import DummyVecEnv

from sb3_slil.common.atomic import write_text_atomic
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.paths import DATA_DIR, cache_dir, slug
from sb3_slil.tasks import TASKS, get_task


class RandomPolicy:
    """Uniform random actions with SB3's ``predict`` signature, seeded."""

    def __init__(self, action_space: gym.Space, seed: int):
        self.action_space = action_space
        self.action_space.seed(seed)

    def predict(self, observation, state=None, episode_start=None, deterministic=False):
        return np.stack([self.action_space.sample() for _ in range(len(observation))]), None


def play(policy, env_id: str, n_episodes: int, seed: int, deterministic: bool = True) -> Dict[str, Any]:
    """Return mean/std, episode lengths and mode frequencies of ``policy`` over ``n_episodes`` in ``env_id``."""
    task = TASKS.get(env_id)
    venv = DummyVecEnv([lambda: gym.make(env_id)])
    venv.seed(seed)
    final_modes = []

    def on_step(local_vars, _globals):
        if local_vars["done"]:
            final_modes.append(int(local_vars["info"].get("mode", -1)))

    returns, lengths = evaluate_policy(policy, venv, n_eval_episodes=n_episodes, deterministic=deterministic,
                                       return_episode_rewards=True, callback=on_step, warn=False)
    venv.close()
    result: Dict[str, Any] = {
        "mean": float(np.mean(returns)), "std": float(np.std(returns)), "episodes": len(returns),
        "mean_length": float(np.mean(lengths)), "seed": seed,
        # the share of episodes that ran to the time limit (none fell or otherwise ended early); None without one
        "full_length": None if not gym.spec(env_id).max_episode_steps else
        float(np.mean(np.asarray(lengths) >= gym.spec(env_id).max_episode_steps)),
    }
    if task is not None and task.multimodal:
        from sb3_slil.metrics import mode_frequencies

        result["mode_frequencies"] = mode_frequencies(final_modes, len(task.modes)).round(4).tolist()
    return result


def measure_stats(env_id: str, n_episodes: int = 50, seed: int = 1000, expert=None) -> Dict[str, Any]:
    """Expert (deterministic, as it records demonstrations) and uniform-random returns over fresh episodes.

    :param expert: anything with SB3's ``predict``; default: the bundled expert of a paper task (any other env
        needs the caller's, e.g. :func:`sb3_slil.experts.storage.load_sb3_expert`)."""
    from sb3_slil.experts.storage import load_expert

    if expert is None:
        get_task(env_id)
    expert = expert if expert is not None else load_expert(env_id, seed=seed)
    env = gym.make(env_id)
    random_policy = RandomPolicy(env.action_space, seed)
    env.close()
    return {
        "env_id": env_id,
        "expert": play(expert, env_id, n_episodes, seed, deterministic=True),
        "random": play(random_policy, env_id, n_episodes, seed + 1, deterministic=False),
    }


def stats_path(env_id: str):
    return DATA_DIR / "stats" / f"{slug(env_id)}.json"


def save_stats(stats: Dict[str, Any], path=None) -> None:
    write_text_atomic(path or stats_path(stats["env_id"]), json.dumps(stats, indent=2) + "\n")


def expert_stats(env_id: str, n_episodes: Optional[int] = None) -> Dict[str, Any]:
    """``{"expert": {mean, std, episodes, ...}, "random": {...}}`` on the mode-agnostic reward.

    The bundled measurement (50 episodes, written by ``python -m sb3_slil.experts stats --save``) when there is
    one; otherwise measured now (``n_episodes``, default 50) and cached.
    """
    get_task(env_id)
    for path in (stats_path(env_id), cache_dir() / "stats" / f"{slug(env_id)}.json"):
        if path.is_file():
            stats = json.loads(path.read_text())
            if n_episodes is None or stats["expert"]["episodes"] == n_episodes:
                return stats
    stats = measure_stats(env_id, n_episodes or 50)
    save_stats(stats, cache_dir() / "stats" / f"{slug(env_id)}.json")
    return stats


#: a Reacher episode counts as "at a target" when it ends within this distance (m) of one
NEAR_TARGET = 0.05


def evaluate_learner(policy, env_id: str, n_episodes: int, seed: int, normalizer=None,
                     reference: Optional[Sequence[float]] = None) -> Dict[str, Any]:
    """The one evaluation of a learner: deterministic actions, the env's true reward, fresh episodes.

    Episode ``e`` starts from ``env.reset(seed=seed + e)``, so the caller chooses env seeds that no training run
    used (the sweep runner asserts that).  The reward is ``gym.make(env_id)``'s own, mode-agnostic one.

    :param policy: anything with SB3's ``predict`` (a model or a policy).
    :param env_id: the task.
    :param n_episodes: number of episodes.
    :param seed: env seed of the first episode; episode ``e`` uses ``seed + e``.
    :param normalizer: the ``VecNormalize`` the policy was trained behind (its observation statistics are
        applied, never updated: ``training`` is off while evaluating), or None for raw observations.
    :param reference: (expert return, random return) that scale the return; default: a paper task's bundled
        statistics (:func:`expert_stats`).  On any other env without it, ``scaled_return`` is None and the raw
        return is all there is (``python -m sb3_slil.experts stats --env ENV --expert ZIP --algo ALGO`` measures
        the two).
    :return: ``mean_return``, ``std_return``, ``scaled_return`` (expert 1, random 0; bundled statistics or
        ``reference``),
        ``mean_length``, ``episodes``, ``seeds`` (first, last); for multi-modal tasks ``mode_frequencies`` (share
        of episodes ending in each mode); for Reacher tasks ``final_distance`` (mean distance of the fingertip to
        the nearest target at the end of an episode, m) and ``near_target`` (share of episodes ending within
        :data:`NEAR_TARGET` of a target).
    """
    from sb3_slil.metrics import mode_frequencies, scaled_return

    task = TASKS.get(env_id)
    if reference is not None:
        if len(reference) != 2 or not all(isinstance(r, (int, float)) and np.isfinite(r) for r in reference) \
                or reference[0] == reference[1]:
            raise SLILInputError(f"reference must be (expert return, random return), two different finite "
                                 f"numbers, got {reference!r}")
    if n_episodes < 1:
        raise ValueError(f"n_episodes must be >= 1, got {n_episodes}")
    was_training = getattr(normalizer, "training", None)
    if normalizer is not None:
        normalizer.training = False
    env = gym.make(env_id)
    # Reacher: the fixed targets of the scene; the fingertip (x, y) is the last two observation entries
    targets = getattr(env.unwrapped, "targets", None)
    returns, lengths, final_modes, distances = [], [], [], []
    try:
        for episode in range(n_episodes):
            obs, _ = env.reset(seed=seed + episode)
            total, length, done, info, state = 0.0, 0, False, {}, None
            while not done:
                model_obs = obs[None]
                if normalizer is not None:
                    model_obs = normalizer.normalize_obs(model_obs)
                # state and episode_start as SB3's evaluate_policy passes them (recurrent policies, mixtures)
                action, state = policy.predict(model_obs, state=state, episode_start=np.array([length == 0]),
                                               deterministic=True)
                obs, reward, terminated, truncated, info = env.step(action[0])
                total, length, done = total + float(reward), length + 1, terminated or truncated
            returns.append(total)
            lengths.append(length)
            final_modes.append(int(info.get("mode", -1)))
            if targets is not None:
                distances.append(float(np.min(np.linalg.norm(np.asarray(targets) - obs[-2:], axis=1))))
    finally:
        env.close()
        if normalizer is not None:
            normalizer.training = was_training
    if reference is None and task is not None:
        stats = expert_stats(env_id)
        reference = stats["expert"]["mean"], stats["random"]["mean"]
    scaled = None if reference is None else float(scaled_return(np.mean(returns), *map(float, reference)))
    result: Dict[str, Any] = {
        "mean_return": float(np.mean(returns)), "std_return": float(np.std(returns)),
        "scaled_return": scaled,
        "mean_length": float(np.mean(lengths)), "episodes": n_episodes, "seeds": (seed, seed + n_episodes - 1),
    }
    if task is not None and task.multimodal:
        result["mode_frequencies"] = mode_frequencies(final_modes, len(task.modes)).round(4).tolist()
    if targets is not None:
        result["final_distance"] = float(np.mean(distances))
        result["near_target"] = float(np.mean(np.asarray(distances) < NEAR_TARGET))
    return result
