"""Expert (state, action) pairs, the minibatches of them and the BC step a BC term trains with, shared by SLIL and
DRIL."""

from __future__ import annotations

from typing import Sequence, Tuple

import numpy as np
import torch as th
from gymnasium import spaces


def expert_pairs(trajectories: Sequence) -> Tuple[np.ndarray, np.ndarray]:
    """All (state, action) pairs of the trajectories: obs (float32) and acts."""
    obs = np.concatenate([t.obs[:-1] for t in trajectories]).astype(np.float32)
    acts = np.concatenate([t.acts for t in trajectories])
    return obs, acts


def expert_batch(model, obs: np.ndarray, acts: np.ndarray, index: np.ndarray) -> Tuple[th.Tensor, th.Tensor]:
    """Rows ``index`` of the expert pairs as tensors on ``model``'s device, the states normalized as the policy
    sees them (by the model's VecNormalize, if any: RL-Zoo normalizes the policy's observations, while the
    demonstrations hold raw states) and Discrete actions as integers."""
    batch_obs = obs[index]
    normalizer = model.get_vec_normalize_env()
    if normalizer is not None:
        batch_obs = normalizer.normalize_obs(batch_obs)
    acts_dtype = th.long if isinstance(model.action_space, spaces.Discrete) else th.float32
    return (th.as_tensor(batch_obs, dtype=th.float32, device=model.device),
            th.as_tensor(acts[index], dtype=acts_dtype, device=model.device))


def bc_step(model, obs: th.Tensor, acts: th.Tensor, bc_coef: float) -> float:
    """One gradient step of ``model``'s policy on the BC loss −bc_coef · mean log π(a_E|s_E) of one expert batch,
    with PPO's gradient clipping and optimizer; returns the loss."""
    _, log_prob, _ = model.policy.evaluate_actions(obs, acts)
    loss = -bc_coef * log_prob.mean()
    model.policy.optimizer.zero_grad()
    loss.backward()
    th.nn.utils.clip_grad_norm_(model.policy.parameters(), model.max_grad_norm)
    model.policy.optimizer.step()
    return loss.item()


__all__ = ["bc_step", "expert_batch", "expert_pairs"]
