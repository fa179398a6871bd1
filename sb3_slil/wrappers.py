"""The density reward as env wrappers: any SB3 algorithm can train on log P_E(s) from a flow.

The reward itself — its modes (``"soft"`` by default, ``"calibrated"``, the paper's ``"raw"``), the calibration
against the expert's own states and the absorbing-state treatment of termination — is
:class:`sb3_slil.rewards.DensityReward`.  The env's own reward is kept in ``info["original_env_rew"]`` as
``imitation``'s ``RewardVecEnvWrapper`` does.

``DCNFRewardWrapper`` wraps one gymnasium env (one solve per step: convenient, slow); ``VecDCNFRewardWrapper``
wraps a VecEnv and scores all of its envs' states in one batched solve.  Every mode is a function of the state
reached alone, so scoring step by step and scoring a whole rollout at once give the same rewards, terminal and
truncated steps included.
"""

from __future__ import annotations

from collections import deque
from typing import List, Optional

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_slil.common.errors import SLILInputError
from sb3_slil.rewards import DEFAULT_REWARD, DensityReward, FlowLike, resolve_flow

__all__ = ["DCNFRewardWrapper", "VecDCNFRewardWrapper", "DensityReward", "resolve_flow"]


class DCNFRewardWrapper(gym.Wrapper):
    """A gymnasium env whose reward is the density reward of the state reached.

    :param env: the env (its observations are what the flow scores: put it inside any normalization).
    :param flow: a ``DCNF``, a flow zip path, or an env id (its pretrained flow) — so RL-Zoo's ``env_wrapper``
        can name it.
    :param reward: the reward mode (:data:`sb3_slil.rewards.REWARD_MODES`); ``reward_min``, ``reward_max`` and
        ``absorbing`` as :class:`~sb3_slil.rewards.DensityReward` (``None``: the mode's defaults).
    """

    def __init__(self, env: gym.Env, flow: FlowLike = None, reward: str = DEFAULT_REWARD,
                 reward_min: Optional[float] = None, reward_max: Optional[float] = None,
                 absorbing: Optional[bool] = None, device="auto"):
        super().__init__(env)
        if flow is None:
            if env.spec is None:
                raise SLILInputError("DCNFRewardWrapper needs flow= for an env without a registered id")
            flow = env.spec.id
        self.reward_fn = DensityReward(flow, reward, reward_min, reward_max, absorbing, device)
        name = env.spec.id if env.spec else type(env.unwrapped).__name__
        self.reward_fn.check_observation_size(env.observation_space, f"DCNFRewardWrapper({name})")

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["original_env_rew"] = reward
        return obs, float(self.reward_fn(obs[None])[0]), terminated, truncated, info


class VecDCNFRewardWrapper(VecEnvWrapper):
    """The VecEnv form: every step scores the states all envs reached in one batched flow solve.

    For an env whose episode just ended the scored state is its ``terminal_observation`` (the state it reached),
    not the first observation of the next episode.

    :param reward: the reward mode; ``reward_min``, ``reward_max``, ``absorbing`` and ``n_trajectories`` as
        :class:`~sb3_slil.rewards.DensityReward`.

    With ``deferred=True`` (how SLIL uses it) steps return a reward of 0 and only remember the states reached;
    :meth:`score_pending` then scores a whole rollout in one solve, which is what keeps scoring off the hot path.
    """

    def __init__(self, venv: VecEnv, flow: FlowLike, reward: str = DEFAULT_REWARD,
                 reward_min: Optional[float] = None, reward_max: Optional[float] = None,
                 absorbing: Optional[bool] = None, device="auto", deferred: bool = False,
                 n_trajectories: Optional[int] = None):
        super().__init__(venv)
        self.reward_fn = DensityReward(flow, reward, reward_min, reward_max, absorbing, device, n_trajectories)
        self.reward_fn.check_observation_size(venv.observation_space, "VecDCNFRewardWrapper")
        self.deferred = deferred
        self._running = np.zeros(self.num_envs)
        self._pending_states: List[np.ndarray] = []
        self._pending_dones: List[np.ndarray] = []
        #: wrapped (density) returns of the last 100 finished episodes
        self.episode_returns: deque = deque(maxlen=100)

    def reset(self):
        self._running[:] = 0
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        reached = np.array(obs, dtype=np.float32, copy=True)
        for i, (done, info) in enumerate(zip(dones, infos, strict=True)):
            info["original_env_rew"] = rewards[i]
            if done and "terminal_observation" in info:
                reached[i] = info["terminal_observation"]
        if self.deferred:
            self._pending_states.append(reached)
            self._pending_dones.append(np.array(dones, dtype=bool))
            return obs, np.zeros(self.num_envs, dtype=np.float32), dones, infos
        scored = self.reward_fn(reached)
        self._track_episodes(scored[None], np.asarray(dones, dtype=bool)[None])
        return obs, scored, dones, infos

    def _track_episodes(self, rewards: np.ndarray, dones: np.ndarray) -> None:
        for step_rewards, step_dones in zip(rewards, dones, strict=True):
            self._running += step_rewards
            for i in np.flatnonzero(step_dones):
                self.episode_returns.append(float(self._running[i]))
                self._running[i] = 0

    def clear_pending(self) -> None:
        self._pending_states.clear()
        self._pending_dones.clear()

    def score_pending(self) -> np.ndarray:
        """Rewards of all steps since the last call, shape (steps, n_envs), from one batched solve."""
        if not self._pending_states:
            return np.zeros((0, self.num_envs), dtype=np.float32)
        states = np.stack(self._pending_states)  # (steps, n_envs, dim)
        rewards = self.reward_fn(states.reshape(-1, states.shape[-1])).reshape(states.shape[:2])
        self._track_episodes(rewards, np.stack(self._pending_dones))
        self.clear_pending()
        return rewards
