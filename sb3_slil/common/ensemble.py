"""K small policy networks trained as one network: every weight stacked along a leading member axis.

:class:`StackedPolicies` holds the policy side of K SB3 ``ActorCriticPolicy`` MLPs (``FlattenExtractor``, the
``pi`` layers of ``net_arch``, the action head and, for ``Box`` actions, the Gaussian's state-independent log-std)
as tensors of shape ``[K, in, out]``, ``[K, 1, out]`` and ``[K, action_dim]``.  Member k computes what an
``ActorCriticPolicy`` holding its weights computes for the same inputs (the same layers, activation,
initialization and log-probabilities); the value head is not kept, since behaviour cloning never reads it.

One forward pass, one backward pass and one optimizer step serve all K members: a layer is one
``torch.baddbmm``.  :meth:`StackedPolicies.fit_bootstrap` trains each member on its own bootstrap resample (a
``[K, batch]`` index tensor picks each member's pairs): the members' losses are summed, no weight is shared, so
each member's weights get exactly its own loss's gradient, and Adam acts element by element, so one Adam over the
stacked tensors steps every member as an Adam of its own would.
"""

from __future__ import annotations

import math
from typing import Any, Dict, Iterator, Optional, Sequence, Type

import numpy as np
import torch as th
from gymnasium import spaces

from sb3_slil.common.errors import SLILInputError

#: ``ActorCriticPolicy`` arguments a stacked member takes; the ones in :data:`IGNORED_POLICY_KWARGS` change nothing
#: a behaviour-cloned member computes (its optimizer is never used, gSDE is PPO's ``use_sde``, not a member's)
MEMBER_POLICY_KWARGS = ("net_arch", "activation_fn", "ortho_init", "log_std_init")
IGNORED_POLICY_KWARGS = ("optimizer_class", "optimizer_kwargs", "share_features_extractor", "squash_output",
                         "full_std", "use_expln", "normalize_images",
                         # the mixture policy's head (MixtureMlpPolicy): the members stay Gaussian
                         "n_components", "mean_init_spread")
#: ``ActorCriticPolicy``'s default ``pi`` layers for an MLP
DEFAULT_PI_LAYERS = (64, 64)
#: :meth:`StackedPolicies.fit_bootstrap` gathers at most about this many elements of expert pairs at once
GATHER_ELEMENTS = 1 << 22


def member_network(policy_kwargs: Optional[Dict[str, Any]], who: str = "the ensemble") -> Dict[str, Any]:
    """``StackedPolicies`` arguments from SB3 ``policy_kwargs`` (what the members would have been built with).

    :raises SLILInputError: a key that changes the network beyond an MLP (a features extractor, ...).
    """
    from stable_baselines3.common.torch_layers import FlattenExtractor

    kwargs = dict(policy_kwargs or {})
    extractor = kwargs.pop("features_extractor_class", FlattenExtractor)
    if extractor is not FlattenExtractor or kwargs.pop("features_extractor_kwargs", None):
        raise SLILInputError(f"{who}'s members are MLPs on flattened states: policy_kwargs "
                             f"features_extractor_class/_kwargs are not taken (got {extractor.__name__})")
    unknown = sorted(set(kwargs) - set(MEMBER_POLICY_KWARGS) - set(IGNORED_POLICY_KWARGS))
    if unknown:
        raise SLILInputError(f"{who}'s members do not take policy_kwargs {', '.join(map(repr, unknown))} (they "
                             f"take {', '.join(MEMBER_POLICY_KWARGS)})")
    net_arch = kwargs.get("net_arch")
    layers = DEFAULT_PI_LAYERS if net_arch is None else net_arch.get("pi", []) if isinstance(net_arch, dict) \
        else net_arch
    if not isinstance(layers, (list, tuple)) or not all(
            isinstance(w, (int, np.integer)) and not isinstance(w, bool) and w > 0 for w in layers):
        raise SLILInputError(f"policy_kwargs net_arch must list positive layer widths (or a dict with 'pi'), got "
                             f"{net_arch!r}")
    return dict(layers=[int(w) for w in layers], activation_fn=kwargs.get("activation_fn", th.nn.Tanh),
                ortho_init=bool(kwargs.get("ortho_init", True)),
                log_std_init=float(kwargs.get("log_std_init", 0.0)))


class StackedLinear(th.nn.Module):
    """K linear layers as one: ``weight`` ``[K, in, out]`` (member k's ``nn.Linear.weight`` is ``weight[k].T``),
    ``bias`` ``[K, 1, out]``; input ``[K, batch, in]``."""

    def __init__(self, n_members: int, in_features: int, out_features: int):
        super().__init__()
        self.weight = th.nn.Parameter(th.empty(n_members, in_features, out_features))
        self.bias = th.nn.Parameter(th.empty(n_members, 1, out_features))

    def reset_parameters(self, gain: Optional[float]) -> None:
        """Each member as SB3 initializes its ``nn.Linear``: orthogonal with ``gain`` and zero bias
        (``ortho_init``), or PyTorch's default (``gain=None``)."""
        n_members, in_features, out_features = self.weight.shape
        with th.no_grad():
            for k in range(n_members):
                if gain is None:  # nn.Linear's own: U(±1/sqrt(in)) for weight and bias
                    bound = 1 / math.sqrt(in_features) if in_features else 0.0
                    self.weight[k].uniform_(-bound, bound)
                    self.bias[k].uniform_(-bound, bound)
                else:
                    self.weight[k].copy_(th.nn.init.orthogonal_(th.empty(out_features, in_features), gain=gain).T)
                    self.bias[k].zero_()

    def forward(self, x: th.Tensor) -> th.Tensor:
        return th.baddbmm(self.bias, x, self.weight)


class StackedPolicies(th.nn.Module):
    """The policy side of K ``ActorCriticPolicy`` MLPs, stacked (see the module docstring).

    :param n_members: K.
    :param in_dim: the (flattened) input size.
    :param action_space: ``Discrete`` (a categorical head over its n actions) or ``Box`` (a diagonal Gaussian).
    :param layers: the ``pi`` layer widths.
    :param activation_fn: the activation class between layers (SB3's default ``nn.Tanh``).
    :param ortho_init: SB3's orthogonal initialization (gain √2 for the layers, 0.01 for the head).
    :param log_std_init: the Gaussian's initial log-std (``Box``).
    """

    def __init__(self, n_members: int, in_dim: int, action_space: spaces.Space,
                 layers: Sequence[int] = DEFAULT_PI_LAYERS, activation_fn: Type[th.nn.Module] = th.nn.Tanh,
                 ortho_init: bool = True, log_std_init: float = 0.0):
        super().__init__()
        if not isinstance(action_space, (spaces.Discrete, spaces.Box)):
            raise SLILInputError(f"stacked policies take Discrete or Box actions, got {action_space}")
        self.n_members = int(n_members)
        self.discrete = isinstance(action_space, spaces.Discrete)
        widths = [int(in_dim), *map(int, layers)]
        self.hidden = th.nn.ModuleList(StackedLinear(n_members, a, b)
                                       for a, b in zip(widths[:-1], widths[1:], strict=True))
        self.activation = activation_fn()
        n_out = int(action_space.n) if self.discrete else int(np.prod(action_space.shape))
        self.head = StackedLinear(n_members, widths[-1], n_out)
        if not self.discrete:
            self.log_std = th.nn.Parameter(th.full((n_members, n_out), float(log_std_init)))
        for layer in self.hidden:
            layer.reset_parameters(math.sqrt(2) if ortho_init else None)
        self.head.reset_parameters(0.01 if ortho_init else None)

    def forward(self, x: th.Tensor) -> th.Tensor:
        """Every member's head output (logits, or Gaussian means), ``[K, batch, n_out]``, for inputs
        ``[batch, in]`` (the same for every member) or ``[K, batch, in]`` (each member its own)."""
        if x.dim() == 2:
            x = x.expand(self.n_members, *x.shape)
        for layer in self.hidden:
            x = self.activation(layer(x))
        return self.head(x)

    def log_prob(self, x: th.Tensor, acts: th.Tensor) -> th.Tensor:
        """log π_k(a | s) for inputs and actions ``[K, batch, ...]``, ``[K, batch]`` (SB3's log-probabilities)."""
        out = self(x)
        if self.discrete:
            return th.log_softmax(out, -1).gather(-1, acts.long().reshape(*out.shape[:2], 1)).squeeze(-1)
        acts = acts.reshape(out.shape)
        log_std = self.log_std[:, None, :]  # torch's Normal.log_prob, summed over the action's coordinates
        log_density = -((acts - out) ** 2) / (2 * th.exp(2 * log_std)) - log_std - math.log(math.sqrt(2 * math.pi))
        return log_density.sum(-1)

    def fit_bootstrap(self, x: th.Tensor, acts: th.Tensor, epochs: int, batch_size: int, lr: float,
                      rng: np.random.Generator) -> np.ndarray:
        """Behaviour cloning, each member on its own bootstrap resample of the ``n`` pairs (``x`` ``[n, in]``,
        ``acts`` ``[n, ...]``): ``epochs`` passes over it in minibatches of ``batch_size``, Adam with ``lr``, the
        loss each member's mean negative log-likelihood.  Returns each member's mean loss over the last epoch."""
        fused = True if x.device.type in ("cpu", "cuda") else None  # one kernel for all the stacked tensors
        optimizer = th.optim.Adam(self.parameters(), lr=lr, fused=fused)
        n = len(x)
        # the pairs are gathered a chunk of batches at a time (fewer, larger gathers; bounded memory)
        row = self.n_members * max(1, x[0].numel() + acts[0].numel())
        chunk = max(1, GATHER_ELEMENTS // (row * batch_size)) * batch_size
        last = th.zeros(self.n_members, device=x.device)
        steps = 0
        for orders in bootstrap_orders(rng, self.n_members, n, epochs):
            orders = th.as_tensor(orders, device=x.device)
            last.zero_()
            steps = 0
            for first in range(0, n, chunk):
                index = orders[:, first:first + chunk]  # [K, chunk]: member k's pairs
                xs, targets = x[index], acts[index]
                for start in range(0, index.shape[1], batch_size):
                    losses = -self.log_prob(xs[:, start:start + batch_size],
                                            targets[:, start:start + batch_size]).mean(1)
                    optimizer.zero_grad()
                    losses.sum().backward()
                    optimizer.step()
                    last += losses.detach()
                    steps += 1
        return (last / max(steps, 1)).cpu().numpy()


def bootstrap_orders(rng: np.random.Generator, n_members: int, n: int, epochs: int) -> Iterator[np.ndarray]:
    """Each epoch's visiting order of every member's pairs, ``[K, n]``: member k's bootstrap resample (``n`` pairs
    drawn with replacement, once) in a fresh random order each epoch."""
    resamples = rng.integers(0, n, size=(n_members, n))
    for _ in range(epochs):
        yield np.take_along_axis(resamples, rng.permuted(np.broadcast_to(np.arange(n), (n_members, n)), axis=1), 1)
