"""The density reward of SLIL's second stage: log P_E(s) from a flow, calibrated (paper Eq. 4, DESIGN §5).

An uncalibrated log-density is mostly negative, so summed over an episode it pays the agent to end episodes
early.  The reward is therefore measured against where the expert's own states fall under the flow::

    r(s) = clip((log P_E(s) − q_low) / (q_median − q_low), −1, r_max)

with q_low and q_median the 5% quantile and the median of the expert states' log-density (stored with the flow
by ``DCNF.calibrate``): a typical expert state earns about +1, the expert's rarest 5% about 0 and anything far
off at worst −1, never NaN.  The env's own reward is kept in ``info["original_env_rew"]`` as ``imitation``'s
``RewardVecEnvWrapper`` does.

``DCNFRewardWrapper`` wraps one gymnasium env (one solve per step: convenient, slow); ``VecDCNFRewardWrapper``
wraps a VecEnv and scores all of its envs' states in one batched solve.
"""

from __future__ import annotations

from collections import deque
from pathlib import Path
from typing import List, Optional, Union

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_slil.common.errors import SLILInputError

FlowLike = Union["DCNF", str, Path]  # noqa: F821  (a DCNF, a flow zip, or an env id with a pretrained flow)


def resolve_flow(flow: FlowLike, device="auto"):
    """A DCNF from a DCNF, a path to a flow zip, or a task id (its bundled pretrained flow)."""
    from sb3_slil.flows import DCNF, load_pretrained

    if isinstance(flow, DCNF):
        return flow
    if isinstance(flow, Path) or (isinstance(flow, str) and (flow.endswith(".zip") or Path(flow).exists())):
        return DCNF.load(flow, device)
    if isinstance(flow, str):
        return load_pretrained(flow, device)
    raise SLILInputError(f"flow must be a DCNF, a flow zip path or an env id, got {type(flow).__name__}")


class DensityReward:
    """Calibrated density reward for a batch of raw states (see the module docstring)."""

    def __init__(self, flow: FlowLike, reward_min: float = -1.0, reward_max: Optional[float] = 3.0,
                 device="auto"):
        self.flow = resolve_flow(flow, device)
        calibration = self.flow.calibration
        if not calibration:
            raise SLILInputError("the flow has no calibration: call flow.calibrate(expert_states) before using it "
                                 "as a reward")
        self.low, self.median = calibration["log_prob_low"], calibration["log_prob_median"]
        self.scale = max(self.median - self.low, 1e-6)
        self.reward_min, self.reward_max = reward_min, reward_max

    def check_observation_size(self, space: gym.Space, where: str) -> None:
        shape = getattr(space, "shape", None)
        if shape is None or len(shape) != 1 or shape[0] != self.flow.dim:
            raise SLILInputError(f"{where}: observations have shape {shape}, but the flow was trained on "
                                 f"{self.flow.dim}-dimensional states")

    def __call__(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=np.float32).reshape(len(states), -1)
        bad = ~np.isfinite(states).all(axis=1)
        if bad.any():
            raise ValueError(f"non-finite observation from env {int(np.argmax(bad))}: {states[np.argmax(bad)]}")
        log_prob = self.flow.log_prob(states)
        reward = (log_prob - self.low) / self.scale
        reward = np.nan_to_num(reward, nan=self.reward_min, neginf=self.reward_min, posinf=self.reward_max or 0.0)
        return np.clip(reward, self.reward_min, self.reward_max).astype(np.float32)


class DCNFRewardWrapper(gym.Wrapper):
    """A gymnasium env whose reward is the calibrated expert state density of the state reached.

    :param env: the env (its observations are what the flow scores: put it inside any normalization).
    :param flow: a ``DCNF``, a flow zip path, or an env id (its pretrained flow) — so RL-Zoo's ``env_wrapper``
        can name it.
    """

    def __init__(self, env: gym.Env, flow: FlowLike = None, reward_min: float = -1.0,
                 reward_max: Optional[float] = 3.0, device="auto"):
        super().__init__(env)
        if flow is None:
            if env.spec is None:
                raise SLILInputError("DCNFRewardWrapper needs flow= for an env without a registered id")
            flow = env.spec.id
        self.reward_fn = DensityReward(flow, reward_min, reward_max, device)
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

    With ``deferred=True`` (how SLIL uses it) steps return a reward of 0 and only remember the states reached;
    :meth:`score_pending` then scores a whole rollout in one solve, which is what keeps scoring off the hot path.
    """

    def __init__(self, venv: VecEnv, flow: FlowLike, reward_min: float = -1.0,
                 reward_max: Optional[float] = 3.0, device="auto", deferred: bool = False):
        super().__init__(venv)
        self.reward_fn = DensityReward(flow, reward_min, reward_max, device)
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
