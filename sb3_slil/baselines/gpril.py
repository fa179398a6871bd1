"""``gpril``: Generative Predecessor models for Imitation Learning.

Paper: Schroecker, Vecerik and Scholz, "Generative predecessor models for sample-efficient imitation learning"
(ICLR 2019).  No reference code is public; this is our implementation of the paper's Algorithm 1.

GPRIL ascends the log-likelihood of the expert's state-action pairs under the learner's own discounted
state-action distribution, log ρ^π(s̄, ā) = log π(ā | s̄) + log ρ^π(s̄).  The gradient of the second term is an
expectation over the *predecessors* of s̄ (the state-action pairs from which the learner reaches s̄ some steps
later), which a generative model B(s, a | s̄) learns from the learner's own trajectories.  Each round:

1. run the stochastic policy for ``n_steps`` steps in each env and keep the trajectories in a bounded replay
   buffer (``buffer_size`` transitions, oldest overwritten);
2. fit B by maximum likelihood on tuples (s_t, a_t, s_{t+j}) drawn from the buffer, j ~ Geometric(1 − γ) on
   {1, 2, ...}, for ``predecessor_steps`` gradient steps;
3. take ``policy_steps`` Adam steps on the policy, ascending
   β_π · log π(ā | s̄) + β_d · log π(a | s),  (s̄, ā) ~ expert pairs,  (s, a) ~ B(· | s̄).
   The second term is the predecessor estimate of ∇ log ρ^π(s̄) up to a positive factor, which β_d absorbs.

Choices of this implementation, and why:

- **Factorization** — as the paper: two conditional models, B_s(s | s̄) and B_a(a | s, s̄).  Both are zuko's
  conditional masked autoregressive flows (``zuko.flows.MAF``) for ``Box`` spaces.  For ``Discrete`` actions
  B_a is a categorical distribution over the actions given (s, s̄), a small MLP classifier (``predecessor_net_arch``
  hidden layers, ReLU), fitted by the same maximum likelihood (cross-entropy).  Keeping the action part separate
  is what makes the discrete case a swap of one component rather than a flow over a mixed space.
- **Truncation of j** — a draw that passes the end of the episode of s_t is clamped to the episode's last state
  (the terminal observation for an episode that ended, the latest state for one still running at the buffer's
  write head): the mass of the geometric distribution beyond the end goes to the last state, as an absorbing
  state would hold it.  Termination and time-limit truncation are treated alike here.
- **Input standardization** — every state (s and s̄) and, for ``Box``, every action the models see is
  standardized with the mean and standard deviation of the *expert's* states and actions (standard deviations
  floored at 1e-3).  The statistics are fixed at construction, so the flows' coordinates do not drift while the
  replay buffer fills, and the states the policy update conditions on (expert states) are exactly standardized.
  Reported log-likelihoods are densities of the raw coordinates (the standardization's Jacobian included).  The
  price: states of a learner far from the expert land many standard deviations out (CartPole's pole angle has an
  expert std of 0.008), which the MAFs' affine layers (bounded log-scales) have to reach; replay statistics would
  instead move under the flows every round.
- **Actions in the buffer** are the ones the env received: for ``Box``, the policy's samples clipped to the action
  bounds.  The predecessor term trains the policy towards B_a's samples, which imitate the buffer's actions; with
  the unclipped samples there (as SB3's PPO keeps them) this fed on itself — on Walker2d (seed 0) the policy's
  log σ rose to 4.8 and its means to ±7 in a ±1 box by 500k env steps, the NLL of the expert's actions from
  −3.4 to +30 and the score fell from 0.45 (100k) to 0.00: an action outside the bounds, which the env never
  sees, was still one the policy was taught to reproduce.  Clipped, B_a's samples stay within the bounds.
- **The policy** is SB3's ``ActorCriticPolicy`` with SLIL's network (``policy_kwargs`` default: SB3's defaults,
  which ``slil.yml`` leaves unchanged); only its action distribution is trained (the value head is unused), on
  raw states (no VecNormalize: :meth:`GPRIL.get_vec_normalize_env` is None, and a VecEnv with a VecNormalize is
  refused).  Its one Adam optimizer is the policy's own (``learning_rate``).  The predecessor samples of a round
  are drawn in one batch before its policy steps (the models do not change during them, so this is the same
  distribution as drawing per step, and much faster).
- **Predecessor samples are held to the replay's range** — each coordinate of a sampled state (and, for ``Box``,
  action) is clamped to the least and greatest value of that coordinate in the replay buffer, and a sample with a
  non-finite coordinate is left out of the step.  Why: sampling inverts the MAFs, whose affine layers may each
  stretch by up to 1e3 and whose shifts grow without bound on the out-of-range coordinates fed back
  autoregressively; on Walker2d (seed 0, 4 demonstrations) a sample 1e17 standard deviations out appeared after
  ~18k env steps, log π(a | s) on it was −1e29, the policy's BC likelihood fell back to where it started and, a
  few rounds later, the predecessor models' weights were NaN and every policy step was skipped.  A predecessor
  of the learner's is a state it has visited, so the buffer's range is where B's support should be anyway.  The
  share of samples clamped is logged (``gpril/predecessor_clamped``).
- **Non-finite steps are skipped** — a predecessor or policy step whose loss or gradient norm is not finite is
  not taken (counted: ``gpril/skipped_predecessor_steps``, ``gpril/skipped_policy_steps``), and the predecessor
  models' gradients are clipped to norm ``predecessor_max_grad_norm``, so one bad batch cannot make the weights
  NaN for good.

Defaults.  From the paper (to our knowledge): the structure above (Alg. 1: alternate predecessor fitting and
policy steps, j ~ Geometric(1 − γ), conditional MAFs for B_s and B_a, the two weights β_π and β_d).  Every
number is our choice, since we cannot vouch for the paper's values: ``gamma=0.9`` (predecessors within ~10
steps of s̄: close enough to model well, far enough to carry the policy's effect on where it goes);
``buffer_size=10_000`` (a small buffer keeps the tuples close to the current policy's, which the predecessor
gradient assumes); ``beta_pi=1``, ``beta_d=0.1`` (measured, see below); ``n_steps=256``,
``predecessor_steps=50``, ``policy_steps=50``; ``batch_size=64`` and ``learning_rate=1e-3`` (our BC baseline's);
``predecessor_batch_size=256``, ``predecessor_lr=1e-3``; ``flow_transforms=3`` and
``predecessor_net_arch=(64, 64)`` (zuko's MAF defaults).  ``max_grad_norm=None``: no clipping of the policy's
gradient (as our BC baseline); ``predecessor_max_grad_norm=10``: on Walker2d the predecessor models' gradient
norms ran at a median of 15-180 over the first 28k env steps (seed 0), so this clips most steps — under Adam,
whose moments normalize a step's size, that mostly keeps one outlier batch from dominating the moments; the
run with it (and the clamping) trained on without a skipped step, its BC likelihood still rising at 28k steps
where the run without them had collapsed at 18k.  The share of predecessor samples with a coordinate clamped
ran at 0.4-0.8 there (23 coordinates, any one outside counts).

``beta_d=0.1`` rather than 1 (the two terms weighted alike, our first choice): on Walker2d (seed 0,
4 demonstrations, 200k env steps; ``python benchmarks/sweep.py gpril_check``) the mean scaled return of the last
three evaluations was 0.09 at β_d = 1, 0.48 at 0.3, 0.66 at 0.1 and 0.54 at 0 (behaviour cloning inside this
loop).  The final policies on held-out expert pairs: NLL -3.1 and log σ -1.6 at β_d = 1, -5.7 and -2.9 at 0.1,
+1.3 and -3.3 at 0.  Weighted like the expert pairs, the learner's own predecessor samples keep the policy broad
and pull it towards what it already does; without them it overfits the 4 demonstrations.  On seeds 1 and 2
(``python benchmarks/sweep.py gpril_check --only seed=1,2``) 0.1 against 0 gave 0.80 against 0.49 and 0.63
against 0.59: over the three seeds the predecessor term leads by 0.16 ± 0.11 scaled return (positive on all
three, clearly on one), and held-out NLL stays at -5.6 to -5.7 at 0.1 where 0 ends at +1.3 to +2.1.  The choice
was made on Walker2d's seed 0, which the comparison's Walker2d seed-0 cell shares; seeds 1-2 did not choose it.

Saving: ``save`` writes SB3's zip format (policy, state flow, action model and both Adam optimizers as state
dicts; settings and ``num_timesteps`` in ``data``).  The replay buffer is not in it: as with SB3's off-policy
algorithms, ``save_replay_buffer`` / ``load_replay_buffer`` keep it (plain arrays).  After ``load`` alone the next
``learn`` starts from fresh episodes and an empty buffer, the weights and the step count carry on.
"""

from __future__ import annotations

import inspect
import math
import time
from collections import deque
from pathlib import Path
from typing import Any, Dict, Optional, Sequence, Tuple, Union

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, ConvertCallback, ProgressBarCallback
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.utils import get_device, obs_as_tensor, set_random_seed
from stable_baselines3.common.vec_env import VecEnv

from sb3_slil.baselines.common import (
    expert_pairs,
    find_normalize,
    imitation_logger,
    load_demonstrations,
    make_env,
    non_negative_float,
    non_negative_int,
    positive_float,
    positive_int,
    read_learner_of,
)
from sb3_slil.common.env_ids import env_id_of
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.learner_zip import save_learner

#: floor of the standard deviations that standardize the models' inputs
STD_FLOOR = 1e-3


class PredecessorReplay:
    """The learner's recent transitions, time-major per env (``capacity`` transitions over all envs, the oldest
    overwritten), and the sampling of predecessor tuples (s_t, a_t, s_{t+j}) from them.

    ``next_obs[t]`` is s_{t+1} (the terminal observation where the episode ended at t), so s_{t+j} is
    ``next_obs[t + j − 1]`` within one episode.
    """

    def __init__(self, capacity: int, n_envs: int, obs_dim: int, action_shape: Tuple[int, ...],
                 action_dtype):
        self.rows = max(1, math.ceil(capacity / n_envs))
        self.n_envs = n_envs
        self.obs = np.zeros((self.rows, n_envs, obs_dim), dtype=np.float32)
        self.next_obs = np.zeros_like(self.obs)
        self.actions = np.zeros((self.rows, n_envs, *action_shape), dtype=action_dtype)
        self.dones = np.zeros((self.rows, n_envs), dtype=bool)
        self.pos, self.full = 0, False
        self._index: Optional[Tuple[np.ndarray, np.ndarray]] = None

    def __len__(self) -> int:
        return (self.rows if self.full else self.pos) * self.n_envs

    def add(self, obs: np.ndarray, actions: np.ndarray, next_obs: np.ndarray, dones: np.ndarray) -> None:
        self.obs[self.pos] = obs.reshape(self.n_envs, -1)
        self.actions[self.pos] = actions.reshape(self.actions.shape[1:])
        self.next_obs[self.pos] = next_obs.reshape(self.n_envs, -1)
        self.dones[self.pos] = dones
        self.pos = (self.pos + 1) % self.rows
        self.full = self.full or self.pos == 0
        self._index = None

    def _time_index(self) -> Tuple[np.ndarray, np.ndarray]:
        """(buffer rows in time order, steps from each (row, env) to the last transition of its episode)."""
        if self._index is None:
            order = np.r_[self.pos:self.rows, 0:self.pos] if self.full else np.arange(self.pos)
            n = len(order)
            ends = self.dones[order].copy()
            ends[-1] = True  # the write head: the latest state ends the data of an episode still running
            at = np.where(ends, np.arange(n)[:, None], n)
            next_end = np.minimum.accumulate(at[::-1], axis=0)[::-1]  # first end at or after each row
            self._index = (order, next_end - np.arange(n)[:, None])
        return self._index

    _ARRAYS = ("obs", "next_obs", "actions", "dones")

    def save(self, path: Union[str, Path]) -> None:
        """The buffer as plain arrays (``np.savez``, loaded without pickle), written to exactly ``path``."""
        with open(path, "wb") as f:
            np.savez(f, pos=self.pos, full=self.full, **{k: getattr(self, k) for k in self._ARRAYS})

    def load(self, path: Union[str, Path]) -> None:
        """Restore what :meth:`save` wrote into a buffer of the same shape.  The latest transition is marked as
        its episode's end: the env is reset before the next one, so no tuple may reach across."""
        with np.load(path, allow_pickle=False) as saved:
            for key in self._ARRAYS:
                if saved[key].shape != getattr(self, key).shape:
                    raise SLILInputError(f"replay buffer {path}: {key} has shape {saved[key].shape}, this "
                                         f"learner's buffer {getattr(self, key).shape}")
                getattr(self, key)[...] = saved[key]
            self.pos, self.full = int(saved["pos"]), bool(saved["full"])
        if len(self):
            self.dones[(self.pos - 1) % self.rows] = True
        self._index = None

    def bounds(self) -> Tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Per coordinate, the least and greatest finite state (s_t or s_{t+1}) and action the buffer holds:
        (state low, state high, action low, action high), actions flattened."""
        if len(self) == 0:
            raise RuntimeError("the replay buffer is empty: collect env steps first")
        n = self.rows if self.full else self.pos
        states = np.concatenate([self.obs[:n], self.next_obs[:n]]).reshape(-1, self.obs.shape[-1])
        acts = self.actions[:n].reshape(n * self.n_envs, -1).astype(np.float64)

        def finite_range(x):
            x = np.where(np.isfinite(x), x, np.nan)
            with np.errstate(all="ignore"):
                return np.nan_to_num(np.nanmin(x, axis=0)), np.nan_to_num(np.nanmax(x, axis=0))

        return (*finite_range(states), *finite_range(acts))

    def sample(self, n: int, gamma: float, rng: np.random.Generator):
        """n tuples (s_t, a_t, s_{t+j}), (t, env) uniform over the buffer, j ~ Geometric(1 − γ) on {1, 2, ...}
        clamped to the episode's last state."""
        if len(self) == 0:
            raise RuntimeError("the replay buffer is empty: collect env steps first")
        order, to_end = self._time_index()
        t = rng.integers(0, len(order), size=n)
        env = rng.integers(0, self.n_envs, size=n)
        j = rng.geometric(1.0 - gamma, size=n)
        k = np.minimum(j - 1, to_end[t, env])  # s_{t+j} = next_obs[t + j − 1], clamped to the episode's end
        return (self.obs[order[t], env], self.actions[order[t], env], self.next_obs[order[t + k], env])


def _mlp(inputs: int, hidden: Sequence[int], outputs: int) -> th.nn.Sequential:
    layers, width = [], inputs
    for h in hidden:
        layers += [th.nn.Linear(width, h), th.nn.ReLU()]
        width = h
    return th.nn.Sequential(*layers, th.nn.Linear(width, outputs))


class PredecessorModel(th.nn.Module):
    """B(s, a | s̄) = B_s(s | s̄) · B_a(a | s, s̄) in raw coordinates; internally on standardized inputs.

    :param obs_dim: state dimension (flattened).
    :param action_space: ``Box`` (B_a a conditional MAF) or ``Discrete`` (B_a a categorical MLP classifier).
    :param transforms: autoregressive transforms of each MAF.
    :param hidden: hidden layers of the MAFs' MADE networks and of the classifier.
    """

    def __init__(self, obs_dim: int, action_space: spaces.Space, transforms: int, hidden: Sequence[int]):
        import zuko

        super().__init__()
        self.discrete = isinstance(action_space, spaces.Discrete)
        hidden = tuple(int(h) for h in hidden)
        self.state_flow = zuko.flows.MAF(obs_dim, obs_dim, transforms=transforms, hidden_features=hidden)
        if self.discrete:
            self.action_model: th.nn.Module = _mlp(2 * obs_dim, hidden, int(action_space.n))
            act_dim = 1
        else:
            act_dim = int(np.prod(action_space.shape))
            self.action_model = zuko.flows.MAF(act_dim, 2 * obs_dim, transforms=transforms,
                                               hidden_features=hidden)
        self.register_buffer("obs_mean", th.zeros(obs_dim))
        self.register_buffer("obs_std", th.ones(obs_dim))
        self.register_buffer("act_mean", th.zeros(act_dim))
        self.register_buffer("act_std", th.ones(act_dim))

    def set_statistics(self, obs: np.ndarray, acts: np.ndarray) -> None:
        """Standardize with these (the expert's) states and actions."""
        obs = obs.reshape(len(obs), -1)
        self.obs_mean.copy_(th.as_tensor(obs.mean(0)))
        self.obs_std.copy_(th.as_tensor(np.maximum(obs.std(0), STD_FLOOR)))
        if not self.discrete:
            acts = acts.reshape(len(acts), -1)
            self.act_mean.copy_(th.as_tensor(acts.mean(0)))
            self.act_std.copy_(th.as_tensor(np.maximum(acts.std(0), STD_FLOOR)))

    def _z(self, obs: th.Tensor) -> th.Tensor:
        return (obs.reshape(len(obs), -1) - self.obs_mean) / self.obs_std

    def log_prob(self, obs: th.Tensor, acts: th.Tensor, target: th.Tensor) -> Tuple[th.Tensor, th.Tensor]:
        """(log B_s(s | s̄), log B_a(a | s, s̄)) per tuple, densities of the raw coordinates."""
        z, z_target = self._z(obs), self._z(target)
        log_s = self.state_flow(z_target).log_prob(z) - self.obs_std.log().sum()
        context = th.cat([z, z_target], dim=1)
        if self.discrete:
            logits = self.action_model(context)
            log_a = th.distributions.Categorical(logits=logits).log_prob(acts.long().reshape(-1))
        else:
            za = (acts.reshape(len(acts), -1) - self.act_mean) / self.act_std
            log_a = self.action_model(context).log_prob(za) - self.act_std.log().sum()
        return log_s, log_a

    @th.no_grad()
    def sample(self, target: th.Tensor) -> Tuple[th.Tensor, th.Tensor]:
        """One predecessor (s, a) ~ B(· | s̄) per row of ``target`` (raw coordinates)."""
        z_target = self._z(target)
        z = self.state_flow(z_target).sample()
        context = th.cat([z, z_target], dim=1)
        obs = z * self.obs_std + self.obs_mean
        if self.discrete:
            return obs, th.distributions.Categorical(logits=self.action_model(context)).sample()
        return obs, self.action_model(context).sample() * self.act_std + self.act_mean


class GPRIL:
    """GPRIL (Schroecker et al., ICLR 2019): a policy trained on the expert pairs' likelihood and on the actions of
    its own predecessors of the expert states, from generative predecessor models of its replayed trajectories.

    :param env: an env id (``n_envs`` copies built by :func:`sb3_slil.baselines.common.make_env`, without
        VecNormalize) or a VecEnv (without VecNormalize: the policy reads raw states).
    :param demonstrations: as :func:`sb3_slil.baselines.make_learner`; default the env's bundled ones.
    :param n_demonstrations: use only the first N trajectories.
    :param seed: seeds the weights, the env it builds, the policy's and the models' samples, the batches.
    :param device: SB3's device argument.
    :param n_envs: envs built from an env id.
    :param n_steps: env steps per env collected each round.
    :param buffer_size: transitions the replay buffer keeps (over all envs; the oldest are overwritten).
    :param gamma: γ of j ~ Geometric(1 − γ).
    :param predecessor_steps: gradient steps on the predecessor models each round.
    :param predecessor_batch_size: tuples per predecessor step.
    :param predecessor_lr: the predecessor models' Adam learning rate.
    :param flow_transforms: autoregressive transforms of each MAF.
    :param predecessor_net_arch: hidden layers of the MAFs' networks (and of the discrete action classifier).
    :param predecessor_max_grad_norm: clip the predecessor models' gradient norm to this.
    :param policy_steps: policy steps each round.
    :param batch_size: expert pairs (and as many predecessor samples) per policy step.
    :param learning_rate: the policy's Adam learning rate.
    :param beta_pi: β_π, weight of log π(ā | s̄) on the expert pairs.
    :param beta_d: β_d, weight of log π(a | s) on the predecessor samples (0: pure behaviour cloning).
    :param max_grad_norm: clip the policy's gradient norm to this, or None (no clipping).
    :param policy_kwargs: the policy network's arguments (default: SLIL's network).
    :param tensorboard_log: a folder for TensorBoard logs (``gpril/`` beneath it), or None.
    :param verbose: 1 logs to stdout too.
    :param allow_other_env: accept demonstrations recorded on another env id.
    """

    method = "gpril"

    def __init__(self, env: Union[str, VecEnv], demonstrations=None, n_demonstrations: Optional[int] = None,
                 seed: int = 0, device="auto", n_envs: int = 1, n_steps: int = 256, buffer_size: int = 10_000,
                 gamma: float = 0.9, predecessor_steps: int = 50, predecessor_batch_size: int = 256,
                 predecessor_lr: float = 1e-3, flow_transforms: int = 3,
                 predecessor_net_arch: Sequence[int] = (64, 64), predecessor_max_grad_norm: float = 10.0,
                 policy_steps: int = 50, batch_size: int = 64,
                 learning_rate: float = 1e-3, beta_pi: float = 1.0, beta_d: float = 0.1,
                 max_grad_norm: Optional[float] = None, policy_kwargs: Optional[Dict[str, Any]] = None,
                 tensorboard_log: Optional[str] = None, verbose: int = 0, allow_other_env: bool = False):
        # ---------------------------------------------------------------------------------------- arguments
        self.seed = int(seed)
        self.n_demonstrations = None if n_demonstrations is None else positive_int(n_demonstrations,
                                                                                     "n_demonstrations")
        self.n_envs, self.n_steps = positive_int(n_envs, "n_envs"), positive_int(n_steps, "n_steps")
        self.buffer_size = positive_int(buffer_size, "buffer_size")
        if isinstance(gamma, bool) or not isinstance(gamma, (int, float, np.floating)) or not 0 < gamma < 1:
            raise SLILInputError(f"gamma must be a number strictly between 0 and 1, got {gamma!r}")
        self.gamma = float(gamma)
        self.predecessor_steps = positive_int(predecessor_steps, "predecessor_steps")
        self.predecessor_batch_size = positive_int(predecessor_batch_size, "predecessor_batch_size")
        self.predecessor_lr = positive_float(predecessor_lr, "predecessor_lr")
        self.flow_transforms = positive_int(flow_transforms, "flow_transforms")
        if isinstance(predecessor_net_arch, (str, bytes)) or not isinstance(predecessor_net_arch, Sequence) \
                or len(predecessor_net_arch) == 0:
            raise SLILInputError(f"predecessor_net_arch must be a non-empty list of layer widths, got "
                                 f"{predecessor_net_arch!r}")
        self.predecessor_net_arch = [positive_int(h, "predecessor_net_arch") for h in predecessor_net_arch]
        self.predecessor_max_grad_norm = positive_float(predecessor_max_grad_norm, "predecessor_max_grad_norm")
        self.policy_steps = positive_int(policy_steps, "policy_steps")
        self.batch_size = positive_int(batch_size, "batch_size")
        self.learning_rate = positive_float(learning_rate, "learning_rate")
        self.beta_pi, self.beta_d = non_negative_float(beta_pi, "beta_pi"), non_negative_float(beta_d, "beta_d")
        if self.beta_pi == 0 and self.beta_d == 0:
            raise SLILInputError("beta_pi and beta_d are both 0: the policy would not be trained")
        self.max_grad_norm = None if max_grad_norm is None else positive_float(max_grad_norm, "max_grad_norm")
        if policy_kwargs is not None and not isinstance(policy_kwargs, dict):
            raise SLILInputError(f"policy_kwargs must be a dict, got {type(policy_kwargs).__name__}")
        self.policy_kwargs = dict(policy_kwargs or {})
        self.tensorboard_log, self.verbose = tensorboard_log, int(verbose)
        self.allow_other_env = bool(allow_other_env)
        self.device = get_device(device)

        # ---------------------------------------------------------------------------------------- env, data
        self.env_id = env_id_of(env)
        self.env = make_env(env, self.n_envs, None, self.seed)
        if find_normalize(self.env)[0] is not None:
            raise SLILInputError("env: GPRIL's policy reads raw states; pass a VecEnv without VecNormalize")
        self.observation_space, self.action_space = self.env.observation_space, self.env.action_space
        if not isinstance(self.observation_space, spaces.Box):
            raise SLILInputError(f"env: GPRIL needs Box observations, got {type(self.observation_space).__name__}")
        if not isinstance(self.action_space, (spaces.Box, spaces.Discrete)):
            raise SLILInputError(f"env: GPRIL needs Box or Discrete actions, got "
                                 f"{type(self.action_space).__name__}")
        self.n_envs = self.env.num_envs
        trajectories = load_demonstrations(demonstrations, self.env_id, self.observation_space, self.action_space,
                                           self.n_demonstrations, self.allow_other_env)
        self._expert_obs, self._expert_acts = expert_pairs(trajectories)

        # ---------------------------------------------------------------------------------------- models
        set_random_seed(self.seed)  # weights and the policy's / models' samples (torch's global generator)
        self.action_space.seed(self.seed)
        self._rng = np.random.default_rng(self.seed)  # replay tuples and expert batches
        self.policy = ActorCriticPolicy(self.observation_space, self.action_space, lambda _: self.learning_rate,
                                        **self.policy_kwargs).to(self.device)
        obs_dim = int(np.prod(self.observation_space.shape))
        self.predecessor = PredecessorModel(obs_dim, self.action_space, self.flow_transforms,
                                            self.predecessor_net_arch).to(self.device)
        self.predecessor.set_statistics(self._expert_obs, self._expert_acts)
        self.predecessor_optimizer = th.optim.Adam(self.predecessor.parameters(), lr=self.predecessor_lr)
        discrete = isinstance(self.action_space, spaces.Discrete)
        self.replay = PredecessorReplay(self.buffer_size, self.n_envs, obs_dim,
                                        () if discrete else tuple(self.action_space.shape),
                                        np.int64 if discrete else np.float32)
        self.logger = imitation_logger(tensorboard_log, verbose, "gpril")
        self.num_timesteps, self.n_rounds, self.skipped_policy_steps, self.skipped_predecessor_steps = 0, 0, 0, 0
        self._last_obs: Optional[np.ndarray] = None
        self._ep_info_buffer: deque = deque(maxlen=100)

    # ------------------------------------------------------------------------------------------------- data
    def get_env(self) -> VecEnv:
        return self.env

    def get_vec_normalize_env(self):
        return None  # GPRIL's policy reads raw states

    def _tensor(self, array: np.ndarray, actions: bool = False) -> th.Tensor:
        if actions and isinstance(self.action_space, spaces.Discrete):
            return th.as_tensor(np.asarray(array), dtype=th.long, device=self.device)
        return th.as_tensor(np.asarray(array, dtype=np.float32), device=self.device)

    def sample_predecessor_tuples(self, n: int) -> Tuple[th.Tensor, th.Tensor, th.Tensor]:
        """n training tuples (s_t, a_t, s_{t+j}) from the replay buffer, as tensors on the device."""
        obs, acts, target = self.replay.sample(n, self.gamma, self._rng)
        return self._tensor(obs), self._tensor(acts, actions=True), self._tensor(target)

    def expert_batch(self, n: int) -> Tuple[th.Tensor, th.Tensor]:
        """n expert pairs (s̄, ā) drawn uniformly with replacement."""
        index = self._rng.integers(0, len(self._expert_obs), size=n)
        return self._tensor(self._expert_obs[index]), self._tensor(self._expert_acts[index], actions=True)

    # ------------------------------------------------------------------------------------------------- steps
    def collect(self, n_steps: int, callback: Optional[BaseCallback] = None) -> bool:
        """Run the stochastic policy ``n_steps`` steps in every env, into the replay buffer; False where the
        callback asked to stop."""
        if self._last_obs is None:
            self._last_obs = self.env.reset()
        self.policy.set_training_mode(False)
        for _ in range(n_steps):
            with th.no_grad():
                actions, _, _ = self.policy(obs_as_tensor(self._last_obs, self.device))
            actions = actions.cpu().numpy()
            clipped = actions
            if isinstance(self.action_space, spaces.Box):
                clipped = np.clip(actions, self.action_space.low, self.action_space.high)
            new_obs, rewards, dones, infos = self.env.step(clipped)
            next_obs = np.array(new_obs, dtype=np.float32, copy=True)
            for i, done in enumerate(dones):
                if done and infos[i].get("terminal_observation") is not None:
                    next_obs[i] = infos[i]["terminal_observation"]
                if "episode" in infos[i]:
                    self._ep_info_buffer.append(infos[i]["episode"])
            self.replay.add(np.asarray(self._last_obs, dtype=np.float32), clipped, next_obs, dones)
            self._last_obs = new_obs
            self.num_timesteps += self.n_envs
            if callback is not None:
                callback.update_locals(locals())
                if not callback.on_step():
                    return False
        return True

    def fit_predecessors(self, n_steps: int) -> Dict[str, float]:
        """``n_steps`` maximum-likelihood steps of B_s and B_a on replay tuples; mean NLLs (raw coordinates)."""
        self.predecessor.train()
        state_nll, action_nll = [], []
        for _ in range(n_steps):
            obs, acts, target = self.sample_predecessor_tuples(self.predecessor_batch_size)
            log_s, log_a = self.predecessor.log_prob(obs, acts, target)
            loss = -(log_s.mean() + log_a.mean())
            self.predecessor_optimizer.zero_grad()
            loss.backward()
            norm = th.nn.utils.clip_grad_norm_(self.predecessor.parameters(), self.predecessor_max_grad_norm)
            if not (th.isfinite(loss) and th.isfinite(norm)):
                self.skipped_predecessor_steps += 1
                continue
            self.predecessor_optimizer.step()
            state_nll.append(-log_s.mean().item())
            action_nll.append(-log_a.mean().item())
        self.predecessor.eval()
        return {"state_nll": float(np.mean(state_nll)), "action_nll": float(np.mean(action_nll)),
                "predecessor_nll": float(np.mean(state_nll) + np.mean(action_nll))}

    def policy_loss(self, expert_obs: th.Tensor, expert_acts: th.Tensor, pred_obs: Optional[th.Tensor] = None,
                    pred_acts: Optional[th.Tensor] = None) -> Tuple[th.Tensor, Dict[str, float]]:
        """−(β_π · mean log π(ā | s̄) + β_d · mean log π(a | s)): the loss of one policy step (the second term only
        where β_d > 0 and predecessor samples are given)."""
        _, log_bc, _ = self.policy.evaluate_actions(expert_obs, expert_acts)
        loss = -self.beta_pi * log_bc.mean()
        terms = {"bc_nll": -log_bc.mean().item()}
        if self.beta_d > 0 and pred_obs is not None:
            _, log_pred, _ = self.policy.evaluate_actions(pred_obs, pred_acts)
            loss = loss - self.beta_d * log_pred.mean()
            terms["predecessor_logprob"] = log_pred.mean().item()
        return loss, terms

    def update_policy(self, n_steps: int) -> Dict[str, float]:
        """``n_steps`` Adam steps on :meth:`policy_loss`, each on ``batch_size`` expert pairs and as many
        predecessor samples of their states (drawn for all steps at once: the models are fixed meanwhile)."""
        expert_obs, expert_acts = self.expert_batch(n_steps * self.batch_size)
        pred_obs = pred_acts = valid = None
        clamped = float("nan")
        if self.beta_d > 0:
            self.predecessor.eval()
            pred_obs, pred_acts, valid, clamped = self.bounded_predecessor_samples(expert_obs)
        self.policy.set_training_mode(True)
        optimizer = self.policy.optimizer
        losses: Dict[str, list] = {"policy_loss": [], "bc_nll": [], "predecessor_logprob": []}
        for k in range(n_steps):
            batch = slice(k * self.batch_size, (k + 1) * self.batch_size)
            pred = (None, None)
            if pred_obs is not None and valid[batch].any():
                pred = (pred_obs[batch][valid[batch]], pred_acts[batch][valid[batch]])
            loss, terms = self.policy_loss(expert_obs[batch], expert_acts[batch], *pred)
            optimizer.zero_grad()
            loss.backward()
            norm = th.nn.utils.clip_grad_norm_(self.policy.parameters(),
                                               float("inf") if self.max_grad_norm is None else self.max_grad_norm)
            if not (th.isfinite(loss) and th.isfinite(norm)):
                self.skipped_policy_steps += 1
                continue
            optimizer.step()
            losses["policy_loss"].append(loss.item())
            for key, value in terms.items():
                losses[key].append(value)
        self.policy.set_training_mode(False)
        out = {key: float(np.mean(values)) for key, values in losses.items() if values}
        if valid is not None:
            out["predecessor_clamped"] = clamped
            out["predecessor_invalid"] = float(1.0 - valid.float().mean().item())
        return out

    def bounded_predecessor_samples(self, expert_obs: th.Tensor):
        """One predecessor (s, a) ~ B(· | s̄) per expert state, each coordinate clamped to the replay buffer's
        range (see the module's docstring for why); returns (states, actions, a mask of the samples whose
        coordinates were all finite, the share of samples with a coordinate clamped)."""
        obs, acts = self.predecessor.sample(expert_obs)
        obs_low, obs_high, act_low, act_high = (self._tensor(b) for b in self.replay.bounds())
        valid = th.isfinite(obs).all(dim=1)
        outside = ((obs < obs_low) | (obs > obs_high)).any(dim=1)
        obs = th.clamp(obs, obs_low, obs_high)
        if isinstance(self.action_space, spaces.Box):
            flat = acts.reshape(len(acts), -1)
            valid &= th.isfinite(flat).all(dim=1)
            outside |= ((flat < act_low) | (flat > act_high)).any(dim=1)
            acts = th.clamp(flat, act_low, act_high).reshape(acts.shape)
        clamped = float((outside & valid).float().mean().item())
        return obs.reshape(len(obs), *self.observation_space.shape), acts, valid, clamped

    # ------------------------------------------------------------------------------------------------- loop
    def _init_callback(self, callback, progress_bar: bool) -> BaseCallback:
        """As SB3's algorithms: a list becomes a CallbackList, a function f(locals, globals) -> bool a
        ConvertCallback, None a no-op; SB3's progress bar added when asked."""
        if isinstance(callback, list):
            callback = CallbackList(callback)
        if callback is not None and not isinstance(callback, BaseCallback):
            if not callable(callback):
                raise SLILInputError(f"callback must be an SB3 callback, a list of them, a function "
                                     f"f(locals, globals) or None, got {type(callback).__name__}")
        callback = callback if isinstance(callback, BaseCallback) else ConvertCallback(callback)
        if progress_bar:
            callback = CallbackList([callback, ProgressBarCallback()])
        callback.init_callback(self)
        return callback

    def learn(self, total_timesteps: int, callback=None, progress_bar: bool = False) -> "GPRIL":
        """Rounds of collecting ``n_steps`` steps per env, fitting the predecessor models and updating the policy,
        until this call has taken ``total_timesteps`` env steps (the last round collects only what is left,
        rounded up to whole VecEnv steps).  ``num_timesteps`` counts on over calls and over save/load.

        :param callback: an SB3 callback (or a list of them, or a function ``f(locals, globals)``), as SB3's
            ``learn`` takes it: ``on_step`` after every VecEnv step (returning False stops at once, before that
            round's model and policy updates), ``on_rollout_start`` / ``on_rollout_end`` around each round's
            collection; it sees this learner as ``model`` (``get_env``, ``logger``, ``num_timesteps``, ``save``,
            ``predict``).
        :param progress_bar: SB3's progress bar over the env steps.
        """
        non_negative_int(total_timesteps, "total_timesteps")
        start, started = self.num_timesteps, time.time()
        goal = start + total_timesteps
        callback = self._init_callback(callback, progress_bar)
        callback.on_training_start({"total_timesteps": goal, "self": self}, globals())
        while self.num_timesteps < goal:
            steps = min(self.n_steps, math.ceil((goal - self.num_timesteps) / self.n_envs))
            callback.on_rollout_start()
            carry_on = self.collect(steps, callback)
            callback.on_rollout_end()
            if not carry_on:
                break
            fit = self.fit_predecessors(self.predecessor_steps)
            update = self.update_policy(self.policy_steps)
            self.n_rounds += 1
            for key, value in {**fit, **update}.items():
                self.logger.record(f"gpril/{key}", value)
            self.logger.record("gpril/rounds", self.n_rounds)
            self.logger.record("gpril/replay_size", len(self.replay))
            self.logger.record("gpril/skipped_policy_steps", self.skipped_policy_steps)
            self.logger.record("gpril/skipped_predecessor_steps", self.skipped_predecessor_steps)
            if self._ep_info_buffer:
                self.logger.record("rollout/ep_rew_mean", float(np.mean([e["r"] for e in self._ep_info_buffer])))
                self.logger.record("rollout/ep_len_mean", float(np.mean([e["l"] for e in self._ep_info_buffer])))
            elapsed = max(time.time() - started, 1e-9)
            self.logger.record("time/fps", int((self.num_timesteps - start) / elapsed))
            self.logger.record("time/total_timesteps", self.num_timesteps)
            self.logger.dump(self.num_timesteps)
        callback.on_training_end()
        return self

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        return self.policy.predict(observation, state, episode_start, deterministic)

    # ------------------------------------------------------------------------------------------------- save
    _SETTINGS = ("seed", "n_demonstrations", "n_envs", "n_steps", "buffer_size", "gamma", "predecessor_steps",
                 "predecessor_batch_size", "predecessor_lr", "flow_transforms", "predecessor_net_arch",
                 "predecessor_max_grad_norm", "policy_steps", "batch_size", "learning_rate", "beta_pi", "beta_d",
                 "max_grad_norm", "policy_kwargs", "allow_other_env")

    #: the file name a checkpoint keeps :meth:`save_replay_buffer`'s arrays under
    REPLAY_BUFFER_FILE = "replay_buffer.npz"

    def save_replay_buffer(self, path: Union[str, Path]) -> None:
        """The replay buffer to ``path`` (plain arrays), as SB3's off-policy algorithms offer theirs."""
        self.replay.save(path)

    def load_replay_buffer(self, path: Union[str, Path]) -> None:
        """The replay buffer from :meth:`save_replay_buffer`'s file; the next ``learn`` goes on from it."""
        self.replay.load(path)

    def save(self, path: Union[str, Path]) -> None:
        """A learner zip (:mod:`sb3_slil.common.learner_zip`, atomically): settings, ``num_timesteps`` and the
        round count as JSON; the policy,
        the state flow, the action model and both optimizers as state dicts.  The replay buffer is not in it
        (:meth:`save_replay_buffer`)."""
        data = {"method": self.method, "env_id": self.env_id, **{k: getattr(self, k) for k in self._SETTINGS},
                "num_timesteps": self.num_timesteps, "n_rounds": self.n_rounds,
                "skipped_policy_steps": self.skipped_policy_steps,
                "skipped_predecessor_steps": self.skipped_predecessor_steps,
                "observation_space": self.observation_space, "action_space": self.action_space}
        params = {"policy": self.policy.state_dict(), "policy.optimizer": self.policy.optimizer.state_dict(),
                  "state_flow": self.predecessor.state_flow.state_dict(),
                  "action_model": self.predecessor.action_model.state_dict(),
                  "predecessor_statistics": {k: getattr(self.predecessor, k)
                                             for k in ("obs_mean", "obs_std", "act_mean", "act_std")},
                  "predecessor.optimizer": self.predecessor_optimizer.state_dict()}
        save_learner(path, self.method, data, params)

    @classmethod
    def load(cls, path: Union[str, Path], env=None, device="auto", demonstrations=None, safe: bool = True,
             **kwargs) -> "GPRIL":
        """Rebuild from ``save``'s zip (env default: the recorded id; demonstrations default: its bundled ones),
        then restore the weights, the optimizers and ``num_timesteps``; ``kwargs`` override the saved settings.

        :param safe: unpickle nothing (the default).  WARNING: ``False`` also reads zips of the pickled format
            older sb3_slil versions wrote, which runs whatever code a tampered file carries."""
        data, params, env = read_learner_of(cls.method, path, device, env, safe)
        settings = {k: data[k] for k in cls._SETTINGS if k in data}
        learner = build(env, demonstrations=demonstrations, device=device, **{**settings, **kwargs})
        learner.policy.load_state_dict(params["policy"])
        learner.policy.optimizer.load_state_dict(params["policy.optimizer"])
        learner.predecessor.state_flow.load_state_dict(params["state_flow"])
        learner.predecessor.action_model.load_state_dict(params["action_model"])
        for key, value in params["predecessor_statistics"].items():
            getattr(learner.predecessor, key).copy_(value)
        learner.predecessor_optimizer.load_state_dict(params["predecessor.optimizer"])
        learner.num_timesteps, learner.n_rounds = int(data["num_timesteps"]), int(data["n_rounds"])
        learner.skipped_policy_steps = int(data.get("skipped_policy_steps", 0))
        learner.skipped_predecessor_steps = int(data.get("skipped_predecessor_steps", 0))
        return learner


def env_settings(env_id: Optional[str], hyperparams: Dict[str, Any]):
    """({}, n_envs, None): GPRIL's VecEnv from an env id is ``n_envs`` plain copies (raw states, no VecNormalize),
    in the shape of :func:`sb3_slil.baselines.common.ppo_settings`'s answer."""
    return {}, positive_int(hyperparams.get("n_envs", 1), "n_envs"), None


def build(env, demonstrations=None, n_demonstrations=None, seed: int = 0, device="auto", **hyperparams) -> GPRIL:
    """A :class:`GPRIL` (``hyperparams``: its keyword arguments; an unknown one is refused by name)."""
    known = set(inspect.signature(GPRIL.__init__).parameters) - {"self", "env", "demonstrations",
                                                                  "n_demonstrations", "seed", "device"}
    unknown = sorted(set(hyperparams) - known)
    if unknown:
        raise SLILInputError(f"gpril: unknown hyperparameter {unknown[0]!r}; known: {', '.join(sorted(known))}")
    return GPRIL(env, demonstrations=demonstrations, n_demonstrations=n_demonstrations, seed=seed, device=device,
                 **hyperparams)
