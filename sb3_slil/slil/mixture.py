"""A policy whose action distribution can have several modes: a mixture of K diagonal Gaussians.

SB3's ``MlpPolicy`` acts with one diagonal Gaussian per state, so at a state from which the expert went to one of
several goals that the state does not show (Reacher's targets, drawn per episode and not observed) it has one
mode: it can only split the states between goals, never keep them all at one state.  :class:`MixtureMlpPolicy` is
``ActorCriticPolicy`` with the Gaussian head replaced by a mixture::

    π(a|s) = Σ_k w_k(s) · N(a; μ_k(s), diag σ_k²),   w(s) = softmax(logits(s))

(``torch.distributions.MixtureSameFamily`` of ``Independent(Normal)``), through SB3's ``Distribution``
interface, so PPO's ratio, SLIL's behaviour-cloning term −log π(a_E|s_E), ``imitation``'s BC loss and
``predict`` all read the mixture.  The weights and means depend on the state; the log-stds are a state-independent
``[K, action_dim]`` parameter (``log_std``), one per component, as SB3's Gaussian keeps its own.

Not in the SLIL paper ("SLIL: Stabilized Likelihood-based Imitation Learning", ICLR 2022 submission on
OpenReview), whose policies are Gaussian.
"""

from __future__ import annotations

from functools import partial
from typing import Any, Dict, Optional, Tuple

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import Distribution
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.preprocessing import get_action_dim
from torch import nn
from torch.distributions import Categorical, Independent, MixtureSameFamily, Normal

from sb3_slil.common.errors import SLILInputError

DEFAULT_N_COMPONENTS = 4
#: the component means' biases start spread uniformly over [-s, s] per action coordinate (see MixtureMlpPolicy)
DEFAULT_MEAN_INIT_SPREAD = 0.5


class MixtureHead(nn.Module):
    """latent → (mixing logits ``[batch, K]``, component means ``[batch, K, action_dim]``)."""

    def __init__(self, latent_dim: int, action_dim: int, n_components: int):
        super().__init__()
        self.action_dim, self.n_components = action_dim, n_components
        self.logits = nn.Linear(latent_dim, n_components)
        self.means = nn.Linear(latent_dim, n_components * action_dim)

    def forward(self, latent: th.Tensor) -> Tuple[th.Tensor, th.Tensor]:
        means = self.means(latent).reshape(*latent.shape[:-1], self.n_components, self.action_dim)
        return self.logits(latent), means


class MixtureGaussianDistribution(Distribution):
    """A mixture of ``n_components`` diagonal Gaussians over ``action_dim`` continuous action coordinates.

    - ``log_prob``: log Σ_k w_k N(a; μ_k, σ_k²), computed as a logsumexp over the components (torch's
      ``MixtureSameFamily``), so it stays finite where every single density underflows.
    - ``entropy``: ``None``.  A Gaussian mixture's entropy has no closed form, and a Monte-Carlo estimate from
      the mixture's own samples carries no useful gradient (the component draw cannot be reparameterized, so
      −mean log π(a_i) at detached samples a_i has zero expected gradient), so it would cost samples and buy
      nothing.  SB3's PPO then uses −log π of the rollout's actions as the entropy estimate, as it does for its
      squashed Gaussian (an estimate of the value, not of the entropy's gradient); with ``ent_coef=0`` (SB3's
      default and ``slil.yml``'s) the entropy term does not act at all.
    - ``sample``: a component drawn by its weight, then a Gaussian draw from it.
    - ``mode``: the mean of the most probable component (largest w_k(s)), not the density's highest point
      (which needs an optimization and, for separated components, lies next to that mean anyway).  One action per
      state: deterministic actions cannot cover the modes.
    """

    distribution: MixtureSameFamily

    def __init__(self, action_dim: int, n_components: int = DEFAULT_N_COMPONENTS):
        super().__init__()
        self.action_dim = int(action_dim)
        self.n_components = _positive_int(n_components, "n_components")

    def proba_distribution_net(self, latent_dim: int, log_std_init: float = 0.0) -> Tuple[MixtureHead,
                                                                                          nn.Parameter]:
        """The head (weights and means from the latent) and the components' log-stds ``[K, action_dim]``."""
        head = MixtureHead(latent_dim, self.action_dim, self.n_components)
        log_std = nn.Parameter(th.full((self.n_components, self.action_dim), float(log_std_init)),
                               requires_grad=True)
        return head, log_std

    def proba_distribution(self, logits: th.Tensor, means: th.Tensor,
                           log_std: th.Tensor) -> "MixtureGaussianDistribution":
        """:param logits: ``[batch, K]``; :param means: ``[batch, K, action_dim]``; :param log_std: ``[K,
        action_dim]`` (or broadcastable to ``means``)."""
        std = log_std.exp().expand_as(means)
        components = Independent(Normal(means, std, validate_args=False), 1, validate_args=False)
        self.distribution = MixtureSameFamily(Categorical(logits=logits, validate_args=False), components,
                                              validate_args=False)
        return self

    def _flat(self, actions: th.Tensor) -> th.Tensor:
        return actions.reshape(*self.distribution.batch_shape, self.action_dim)

    def log_prob(self, actions: th.Tensor) -> th.Tensor:
        return self.distribution.log_prob(self._flat(actions))

    def entropy(self) -> Optional[th.Tensor]:
        return None  # no closed form; see the class docstring

    def sample(self) -> th.Tensor:
        return self.distribution.sample()

    def mode(self) -> th.Tensor:
        weights = self.distribution.mixture_distribution.logits  # normalized log-weights, [batch, K]
        means = self.distribution.component_distribution.base_dist.loc  # [batch, K, action_dim]
        best = weights.argmax(dim=-1)
        return th.take_along_dim(means, best[..., None, None], dim=-2).squeeze(-2)

    def actions_from_params(self, logits: th.Tensor, means: th.Tensor, log_std: th.Tensor,
                            deterministic: bool = False) -> th.Tensor:
        self.proba_distribution(logits, means, log_std)
        return self.get_actions(deterministic=deterministic)

    def log_prob_from_params(self, logits: th.Tensor, means: th.Tensor,
                             log_std: th.Tensor) -> Tuple[th.Tensor, th.Tensor]:
        actions = self.actions_from_params(logits, means, log_std)
        return actions, self.log_prob(actions)


class MixtureMlpPolicy(ActorCriticPolicy):
    """SB3's ``ActorCriticPolicy`` (``"MlpPolicy"``) with a mixture-of-Gaussians action head (Box actions only).

    ``SLIL("MixtureMlpPolicy", env, policy_kwargs=dict(n_components=4))``, ``policy: MixtureMlpPolicy`` in an
    RL-Zoo hyperparams file, or ``make_learner("bc", env, policy="MixtureMlpPolicy")``.  Everything but the head
    is ``ActorCriticPolicy``'s (``net_arch``, ``activation_fn``, ``ortho_init``, the critic, the optimizer), and
    so are ``forward``, ``evaluate_actions`` and ``predict``: they reach the mixture through
    :meth:`_get_action_dist_from_latent`.  As SB3 does for its Gaussian, ``predict`` clips the actions to the
    Box's bounds (the distribution itself is unbounded) and rollouts store the unclipped ones.

    ``predict(obs, deterministic=True)`` returns, at each state, the mean of the component with the largest
    weight w_k(s): one action per state, so deterministic actions cannot cover several modes at one state (a
    Reacher4 start state then always heads for one target).  Mode coverage needs stochastic actions
    (``deterministic=False``: a component drawn by its weight, then a Gaussian draw from it).

    :param n_components: K, the number of Gaussians.
    :param mean_init_spread: s: the means' output biases start drawn uniformly from [-s, s] per coordinate and
        component (from torch's generator, so the model's seed fixes them), the rest of the head as SB3
        initializes its action head (orthogonal, gain 0.01, so the means start near those biases and the weights
        near uniform).  Components that start at one point get the same gradient and stay together; spread apart,
        each is pulled towards the actions nearest it.  0 starts them all at 0, as SB3's Gaussian starts.
    :param log_std_init: every component's initial log-std (SB3's meaning).
    Other arguments: ``ActorCriticPolicy``'s; ``use_sde`` is refused (gSDE is a Gaussian's exploration).
    """

    def __init__(self, observation_space: spaces.Space, action_space: spaces.Space, lr_schedule,
                 *args, n_components: int = DEFAULT_N_COMPONENTS,
                 mean_init_spread: float = DEFAULT_MEAN_INIT_SPREAD, **kwargs):
        if not isinstance(action_space, spaces.Box):
            raise SLILInputError(f"MixtureMlpPolicy needs Box (continuous) actions, got {action_space}")
        if kwargs.get("use_sde"):
            raise SLILInputError("MixtureMlpPolicy does not take use_sde=True (gSDE perturbs one Gaussian)")
        self.n_components = _positive_int(n_components, "n_components")
        if isinstance(mean_init_spread, bool) or not isinstance(mean_init_spread, (int, float, np.number)) \
                or not 0 <= mean_init_spread < float("inf"):
            raise SLILInputError(f"mean_init_spread must be a finite number >= 0, got {mean_init_spread!r}")
        self.mean_init_spread = float(mean_init_spread)
        super().__init__(observation_space, action_space, lr_schedule, *args, **kwargs)

    def _build(self, lr_schedule) -> None:
        """``ActorCriticPolicy._build`` with the mixture head in place of the Gaussian's."""
        self.action_dist = MixtureGaussianDistribution(get_action_dim(self.action_space), self.n_components)
        self._build_mlp_extractor()
        self.action_net, self.log_std = self.action_dist.proba_distribution_net(
            latent_dim=self.mlp_extractor.latent_dim_pi, log_std_init=self.log_std_init)
        self.value_net = nn.Linear(self.mlp_extractor.latent_dim_vf, 1)
        if self.ortho_init:  # SB3's gains (openai/baselines'), as ActorCriticPolicy._build sets them
            module_gains = {self.features_extractor: np.sqrt(2), self.mlp_extractor: np.sqrt(2),
                            self.action_net: 0.01, self.value_net: 1}
            if not self.share_features_extractor:
                del module_gains[self.features_extractor]
                module_gains[self.pi_features_extractor] = np.sqrt(2)
                module_gains[self.vf_features_extractor] = np.sqrt(2)
            for module, gain in module_gains.items():
                module.apply(partial(self.init_weights, gain=gain))
        with th.no_grad():  # spread the components apart (see the class docstring)
            bias = self.action_net.means.bias
            bias.copy_(th.empty_like(bias).uniform_(-self.mean_init_spread, self.mean_init_spread))
        self.optimizer = self.optimizer_class(self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs)

    def _get_action_dist_from_latent(self, latent_pi: th.Tensor) -> MixtureGaussianDistribution:
        logits, means = self.action_net(latent_pi)
        return self.action_dist.proba_distribution(logits, means, self.log_std)

    def _get_constructor_parameters(self) -> Dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(n_components=self.n_components, mean_init_spread=self.mean_init_spread)
        return data


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise SLILInputError(f"{name} must be a positive integer, got {value!r}")
    return int(value)
