"""PPO's update loop with two seams for an imitation term, shared by SLIL and DRIL.

Both add a behaviour-cloning term to PPO's minibatch updates: SLIL folds it into each minibatch's loss (paper
Eq. 4, one forward and one backward pass for both terms), DRIL takes one BC step after each PPO step (Brantley
et al. 2020, Alg. 1).  As sb3-contrib's algorithms do, :class:`ImitationPPO` overrides ``train()`` with
Stable-Baselines3's own loop (PPO 2.9's, step for step) and calls

- :meth:`ImitationPPO._evaluate_minibatch` where PPO evaluates a minibatch: it may return an extra loss term
  that joins PPO's before the backward pass;
- :meth:`ImitationPPO._after_minibatch_step` after each optimizer step;

so neither algorithm replaces a method of its policy or optimizer while it trains.
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.utils import explained_variance
from torch.nn import functional as F


class ImitationPPO(PPO):
    """SB3's PPO whose ``train()`` offers the two seams of this module's docstring (no other change)."""

    def _evaluate_minibatch(self, index: int, obs: th.Tensor, actions: th.Tensor) \
            -> Tuple[th.Tensor, th.Tensor, Optional[th.Tensor], Optional[th.Tensor]]:
        """(values, log π(a|s), entropy or None, an extra loss or None) of PPO's ``index``-th minibatch of this
        ``train()`` call; PPO's own evaluation and no extra loss by default."""
        values, log_prob, entropy = self.policy.evaluate_actions(obs, actions)
        return values, log_prob, entropy, None

    def _after_minibatch_step(self, index: int) -> None:
        """Called after the optimizer step of PPO's ``index``-th minibatch; nothing by default."""

    def train(self) -> None:
        """PPO's update on the rollout buffer (SB3 2.9's loop), with the seams of :class:`ImitationPPO`."""
        self.policy.set_training_mode(True)
        self._update_learning_rate(self.policy.optimizer)
        clip_range = self.clip_range(self._current_progress_remaining)
        clip_range_vf = None
        if self.clip_range_vf is not None:
            clip_range_vf = self.clip_range_vf(self._current_progress_remaining)

        entropy_losses, pg_losses, value_losses, clip_fractions = [], [], [], []
        continue_training, index = True, 0
        for epoch in range(self.n_epochs):
            approx_kl_divs = []
            for rollout_data in self.rollout_buffer.get(self.batch_size):
                actions = rollout_data.actions
                if isinstance(self.action_space, spaces.Discrete):
                    actions = rollout_data.actions.long().flatten()
                values, log_prob, entropy, extra_loss = self._evaluate_minibatch(
                    index, rollout_data.observations, actions)
                values = values.flatten()
                advantages = rollout_data.advantages
                if self.normalize_advantage and len(advantages) > 1:  # (not for minibatches of one: SB3 #325)
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

                # the clipped surrogate objective
                ratio = th.exp(log_prob - rollout_data.old_log_prob)
                policy_loss = -th.min(advantages * ratio,
                                      advantages * th.clamp(ratio, 1 - clip_range, 1 + clip_range)).mean()
                pg_losses.append(policy_loss.item())
                clip_fractions.append(th.mean((th.abs(ratio - 1) > clip_range).float()).item())

                values_pred = values
                if clip_range_vf is not None:
                    values_pred = rollout_data.old_values + th.clamp(values - rollout_data.old_values,
                                                                     -clip_range_vf, clip_range_vf)
                value_loss = F.mse_loss(rollout_data.returns, values_pred)
                value_losses.append(value_loss.item())
                entropy_loss = -th.mean(-log_prob) if entropy is None else -th.mean(entropy)
                entropy_losses.append(entropy_loss.item())

                loss = policy_loss + self.ent_coef * entropy_loss + self.vf_coef * value_loss
                if extra_loss is not None:
                    loss = loss + extra_loss

                # approximate reverse KL for early stopping (SB3 #417, http://joschu.net/blog/kl-approx.html)
                with th.no_grad():
                    log_ratio = log_prob - rollout_data.old_log_prob
                    approx_kl_div = th.mean((th.exp(log_ratio) - 1) - log_ratio).cpu().numpy()
                    approx_kl_divs.append(approx_kl_div)
                if self.target_kl is not None and approx_kl_div > 1.5 * self.target_kl:
                    continue_training = False
                    if self.verbose >= 1:
                        print(f"Early stopping at step {epoch} due to reaching max kl: {approx_kl_div:.2f}")
                    break

                self.policy.optimizer.zero_grad()
                loss.backward()
                th.nn.utils.clip_grad_norm_(self.policy.parameters(), self.max_grad_norm)
                self.policy.optimizer.step()
                self._after_minibatch_step(index)
                index += 1

            self._n_updates += 1
            if not continue_training:
                break

        explained_var = explained_variance(self.rollout_buffer.values.flatten(),
                                           self.rollout_buffer.returns.flatten())
        self.logger.record("train/entropy_loss", np.mean(entropy_losses))
        self.logger.record("train/policy_gradient_loss", np.mean(pg_losses))
        self.logger.record("train/value_loss", np.mean(value_losses))
        self.logger.record("train/approx_kl", np.mean(approx_kl_divs))
        self.logger.record("train/clip_fraction", np.mean(clip_fractions))
        self.logger.record("train/loss", loss.item())
        self.logger.record("train/explained_variance", explained_var)
        if hasattr(self.policy, "log_std"):
            self.logger.record("train/std", th.exp(self.policy.log_std).mean().item())
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        self.logger.record("train/clip_range", clip_range)
        if clip_range_vf is not None:
            self.logger.record("train/clip_range_vf", clip_range_vf)
