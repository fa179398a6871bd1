"""A rollout buffer whose density rewards arrive all at once, when the rollout is complete.

SB3's ``collect_rollouts`` adds each step's reward to the buffer (plus γ·V(s_T) on time-outs) and calls
``compute_returns_and_advantage`` at the end.  With the reward wrapper in deferred mode the per-step rewards are
0, so adding the batch-scored density rewards just before the returns are computed gives exactly
r_t + γ·V(s_T): the same numbers as scoring step by step, for one flow solve per rollout.
"""

from __future__ import annotations

from typing import Callable, Optional

import numpy as np
import torch as th
from stable_baselines3.common.buffers import RolloutBuffer


class DeferredRewardRolloutBuffer(RolloutBuffer):
    #: returns the rewards of the rollout just collected, shape (buffer_size, n_envs); set by SLIL
    reward_source: Optional[Callable[[], np.ndarray]] = None

    def compute_returns_and_advantage(self, last_values: th.Tensor, dones: np.ndarray) -> None:
        if self.reward_source is not None:
            rewards = self.reward_source()
            if rewards.shape != self.rewards.shape:
                raise RuntimeError(f"scored {rewards.shape} rewards for a rollout of shape {self.rewards.shape}")
            self.rewards += rewards
        super().compute_returns_and_advantage(last_values, dones)
