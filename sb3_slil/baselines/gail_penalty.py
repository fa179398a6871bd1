"""GAIL whose discriminator loss carries a gradient penalty: ``imitation``'s GAIL with its discriminator update
rewritten to add one term.

The comparison's GAIL discriminator saturates on Walker2d (accuracy on the generator 0.98-1.00, the reward a step
collapsing toward 0; ``benchmarks/gail_discriminator.py``), at a learning rate 10x lower too.  A gradient penalty
is the usual remedy: it bounds how steeply the discriminator's logit may change between expert and generator
samples, so the generator keeps a reward that points somewhere.  The form is WGAN-GP's (Gulrajani et al., 2017)
as Kostrikov et al. use it for adversarial imitation (DAC, ICLR 2019): ``coef * (|grad_x logit(x)| - 1)^2`` at
points ``x`` drawn uniformly on the segments between paired expert and generator inputs.

``x`` is the discriminator's input *after* its ``RunningNorm`` (what its MLP sees), so the penalty is in
standardized units and the same coefficient means the same thing on every task.  The normalization is held
fixed (evaluation mode) for the penalty's forward pass: its statistics are updated once per batch, by the loss's
own forward pass, from real samples only.
"""

from __future__ import annotations

from typing import Mapping, Optional

import torch as th
import torch.nn.functional as F
from imitation.algorithms.adversarial.common import compute_train_stats
from imitation.algorithms.adversarial.gail import GAIL
from imitation.rewards.reward_nets import BasicRewardNet
from imitation.util import networks

from sb3_slil.common.errors import SLILInputError


def check_penalized_net(reward_net) -> None:
    """The penalty rebuilds the MLP's input as BasicRewardNet does (state and action, flattened, concatenated)
    and needs its first layer to be the input normalization."""
    if not isinstance(reward_net, BasicRewardNet) or not reward_net.use_state or not reward_net.use_action \
            or reward_net.use_next_state or reward_net.use_done \
            or not isinstance(reward_net.mlp[0], networks.BaseNorm):
        raise SLILInputError("disc_grad_penalty needs a BasicRewardNet on (state, action) with an input "
                             f"normalization layer first, got {reward_net!r:.200}")


def gradient_penalty(reward_net: BasicRewardNet, state: th.Tensor, action: th.Tensor, expert: th.Tensor,
                     coef: float) -> th.Tensor:
    """``coef * mean((|grad logit| - 1)^2)`` at uniform interpolates of the expert rows (``expert`` True) and the
    generator rows, paired in order, in the normalized input space."""
    norm, rest = reward_net.mlp[0], reward_net.mlp[1:]
    inputs = th.cat([th.flatten(state, 1), th.flatten(action, 1)], dim=1)
    with networks.evaluating(norm):
        normalized = norm(inputs)
    from_expert, from_generator = normalized[expert], normalized[~expert]
    if len(from_expert) != len(from_generator):
        raise ValueError(f"a discriminator batch needs as many expert rows as generator rows, got "
                         f"{len(from_expert)} and {len(from_generator)}")
    alpha = th.rand(len(from_expert), 1, device=normalized.device, dtype=normalized.dtype)
    points = (alpha * from_expert + (1 - alpha) * from_generator).detach().requires_grad_(True)
    (grad,) = th.autograd.grad(rest(points).sum(), points, create_graph=True)
    return coef * ((grad.norm(dim=1) - 1) ** 2).mean()


class PenalizedGAIL(GAIL):
    """``imitation``'s GAIL; each discriminator minibatch's loss is its binary cross-entropy plus
    :func:`gradient_penalty` (logged as ``disc/grad_penalty``, beside ``imitation``'s own statistics).

    :param disc_grad_penalty: the penalty's coefficient (> 0; without a penalty, use ``GAIL`` itself).
    """

    def __init__(self, *, disc_grad_penalty: float, **kwargs):
        super().__init__(**kwargs)
        check_penalized_net(self._reward_net)
        self.disc_grad_penalty = float(disc_grad_penalty)

    def train_disc(self, *, expert_samples: Optional[Mapping] = None,
                   gen_samples: Optional[Mapping] = None) -> Mapping[str, float]:
        """One discriminator step over ``demo_batch_size`` expert and as many generator samples, in minibatches
        whose gradients accumulate (as ``imitation``'s update: each minibatch's loss weighted by its share)."""
        with self.logger.accumulate_means("disc"):
            self._disc_opt.zero_grad()
            share = self.demo_minibatch_size / self.demo_batch_size
            for batch in self._make_disc_train_batches(gen_samples=gen_samples, expert_samples=expert_samples):
                labels = batch["labels_expert_is_one"]
                logits = self.logits_expert_is_high(batch["state"], batch["action"], batch["next_state"],
                                                    batch["done"], batch["log_policy_act_prob"])
                cross_entropy = F.binary_cross_entropy_with_logits(logits, labels.float())
                penalty = gradient_penalty(self._reward_net, batch["state"], batch["action"], labels == 1,
                                           self.disc_grad_penalty)
                ((cross_entropy + penalty) * share).backward()
            self._disc_opt.step()
            self._disc_step += 1
            with th.no_grad():
                # the statistics of the last minibatch, as imitation's own update reports them
                stats = dict(compute_train_stats(logits, labels, cross_entropy * share))
            stats["grad_penalty"] = float(penalty.detach())
            self.logger.record("global_step", self._global_step)
            for key, value in stats.items():
                self.logger.record(key, value)
            self.logger.dump(self._disc_step)
        return stats


__all__ = ["PenalizedGAIL", "check_penalized_net", "gradient_penalty"]
