"""What every baseline needs before its own algorithm starts: the demonstrations and the task's PPO settings, read
and checked the same way for every method, so a comparison differs only in the method.

The helpers SLIL shares with the baselines live below both, in :mod:`sb3_slil.common` (argument checks in
``checks``, the VecEnv and its VecNormalize in ``vec_env``, expert pairs and batches in ``expert_data``); they are
imported here too, where the baselines have always found them.
"""

from __future__ import annotations

from pathlib import Path
from typing import List, Optional, Sequence, Union

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_slil.common.checks import check_seed, non_negative_float, non_negative_int, positive_float, positive_int
from sb3_slil.common.env_ids import env_id_of
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.expert_data import expert_pairs
from sb3_slil.common.vec_env import find_normalize, install_beneath_normalize, make_env
from sb3_slil.common.zoo_config import ppo_settings, slil_only_keys, task_config

DemonstrationsLike = Union[None, str, Path, Sequence]


def load_demonstrations(demonstrations: DemonstrationsLike, env_id: Optional[str], observation_space,
                        action_space, n_demonstrations: Optional[int] = None,
                        allow_other_env: bool = False) -> List:
    """Expert trajectories from a list, a demonstration ``.npz``, a folder written by
    ``imitation.data.serialize.save`` or a paper task's id (default: ``env_id``'s bundled ones), checked against
    the env's spaces (flat Box observations only) and, where they record one, its id
    (:func:`sb3_slil.experts.demonstrations.resolve_demonstrations`).

    :raises SLILInputError: one line naming the source and the shape or env id at fault.
    """
    from sb3_slil.common.spaces import check_state_space
    from sb3_slil.experts.demonstrations import resolve_demonstrations

    if observation_space is not None:
        check_state_space(observation_space, env_id or "the env")
    return resolve_demonstrations(demonstrations, env_id, observation_space, action_space, n_demonstrations,
                                  allow_other_env)


def imitation_logger(tensorboard_log: Optional[Union[str, Path]], verbose: int, name: str):
    """``imitation``'s logger (an SB3 ``Logger`` that also averages over sub-steps): TensorBoard under
    ``tensorboard_log/name`` when given, stdout when ``verbose``; a temporary folder otherwise, because GAIL's
    per-round averaging writes beneath the logger's folder."""
    from imitation.util import logger as imit_logger

    formats = (["stdout"] if verbose else []) + (["tensorboard"] if tensorboard_log is not None else [])
    folder = None if tensorboard_log is None else Path(tensorboard_log) / name
    return imit_logger.configure(folder, formats)


def read_learner_of(method: str, path: Union[str, Path], device, env=None, safe: bool = True):
    """(data, params, env) of a ``method`` learner's zip (:mod:`sb3_slil.common.learner_zip`, unpickling nothing
    unless ``safe=False``): refuses another method's zip, and ``env`` defaults to the env id the learner
    recorded."""
    from sb3_slil.common.learner_zip import read_learner

    data, params = read_learner(path, device, safe=safe)
    if data["method"] != method:
        raise SLILInputError(f"{path}: a {data['method']!r} learner, not {method!r}")
    env = env if env is not None else data["env_id"]
    if env is None:
        raise SLILInputError(f"{path}: the learner was made on an env without an id; pass env=")
    return data, params, env


class StateActionRewardVecWrapper(VecEnvWrapper):
    """Base of the rewards of (s_t, a_t): remembers each step's state and action, replaces the reward by
    :meth:`score` of them and keeps the env's own in ``info["original_env_rew"]``.

    The reward of step t is scored at the state the action was taken in, not the next one; after an episode's
    end that state is the next episode's first (auto-reset), as SB3's VecEnvs return it.
    """

    def __init__(self, venv: VecEnv):
        super().__init__(venv)
        self._obs: Optional[np.ndarray] = None
        self._actions: Optional[np.ndarray] = None

    def score(self, obs: np.ndarray, actions: np.ndarray, dones: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def on_reset(self) -> None:
        """Called when all envs reset."""

    def reset(self):
        self.on_reset()
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        scored = np.asarray(self.score(self._obs, self._actions, dones), dtype=np.float32)
        for info, reward in zip(infos, rewards, strict=True):
            info["original_env_rew"] = reward
        self._obs = obs
        return obs, scored, dones, infos


__all__ = ["check_seed", "env_id_of", "expert_pairs", "find_normalize", "imitation_logger",
           "install_beneath_normalize", "load_demonstrations", "make_env", "non_negative_float",
           "non_negative_int", "positive_float", "positive_int", "ppo_settings",
           "read_learner_of", "slil_only_keys", "StateActionRewardVecWrapper",
           "task_config"]
