"""``dril``: Disagreement-Regularized Imitation Learning.

Paper: Brantley, Sun and Henaff, "Disagreement-Regularized Imitation Learning" (ICLR 2020, OpenReview
rkgbYyHtwB).  An ensemble of E policies, each trained by behaviour cloning on a bootstrap resample of the expert
pairs, estimates the posterior over expert policies; where its members disagree, the learner has left the
expert's support.  The learner is trained on two terms (paper Alg. 1):

- the uncertainty cost C_U(s, a), clipped against its q-quantile on the expert pairs:
  C_U^clip(s, a) = −1 if C_U(s, a) ≤ q_0.98 else +1, optimized by PPO with reward −C_U^clip (so +1 / −1);
- the behaviour-cloning loss on the expert pairs, one BC gradient step after every PPO minibatch step.

C_U(s, a) (paper §3, "Var_{π∼Π_E}(π(a|s))"):

- ``Discrete``: the variance over the members of their probabilities π_i(a|s) (the paper's; the reference code
  takes the members' logits instead);
- ``Box``: ``continuous_cost="projected"`` (the default) — aᵀ Cov_i[μ_i(s)] a, the variance of the members'
  mean actions projected on a (the reference code's form for continuous actions, actions and means clipped to the
  action bounds); ``"trace"`` — Σ_j Var_i[μ_i(s)_j], the same disagreement without the action, for comparison.

Defaults from the paper's reference code: E = 5 members on resamples drawn with replacement, quantile 0.98,
ensemble learning rate 2.5e-4 and batch 100, the BC term's batch 100.  Ours, and why: ``ensemble_epochs=50``
(the reference trains 2001 epochs on a few trajectories; 50 epochs over 25 trajectories is as many gradient steps
as our BC baseline takes; the E members train together as one stacked network, 14 s of one CPU thread on
Walker2d-v4's 25, ``benchmarks/bench_dril_ensemble.py``); members share the policy's network (``policy_kwargs``'s
MLP) and read states standardized with the expert's mean and standard deviation (raw MuJoCo states are badly
scaled); one quantile over all expert pairs for every action (the paper's).  Three defects of the reference code
are not reproduced: its per-action quantile bounds were closures binding the loop variable late (every action got
the last action's bound), its no-clipping branch names an undefined variable, and its quantile came from
demonstrations the ensemble was not trained on.  Here the quantile is taken over the expert pairs the ensemble
was fitted to (the union of its resamples), so "+1 on the expert's own pairs" holds by construction for 98% of
them.

The reward wrapper sits beneath any VecNormalize (as RL-Zoo stacks them): the ensemble reads raw states, the
policy normalized ones, and the BC term feeds expert states through the same normalization as the policy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar, Dict, List, Optional, Sequence, Type, TypeVar, Union

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_slil.baselines.common import (
    StateActionRewardVecWrapper,
    expert_pairs,
    install_beneath_normalize,
    load_demonstrations,
    make_env,
    positive_float,
    positive_int,
    ppo_settings,
)
from sb3_slil.common.ensemble import StackedPolicies, member_network
from sb3_slil.common.env_ids import env_id_of
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.expert_data import bc_step, expert_batch
from sb3_slil.common.imitation_ppo import ImitationPPO
from sb3_slil.common.safe_zip import SafeSaveLoad
from sb3_slil.slil.policies import CnnPolicy, MixtureMlpPolicy, MlpPolicy, MultiInputPolicy

SelfDRIL = TypeVar("SelfDRIL", bound="DRIL")
CONTINUOUS_COSTS = ("projected", "trace")


class DisagreementEnsemble(th.nn.Module):
    """E behaviour-cloned policies on standardized raw states, and their disagreement C_U(s, a).

    The members are one :class:`~sb3_slil.common.ensemble.StackedPolicies` network (``members``: each weight
    stacked along a leading member axis, trained in one pass for all E); member k computes what an
    ``ActorCriticPolicy`` with its weights computes.  Zips saved when the members were E separate
    ``ActorCriticPolicy`` modules (``members.{k}.…``) load into it.

    :param observation_space: the env's (raw) observation space.
    :param action_space: the env's action space (``Discrete`` or ``Box``).
    :param n_members: E.
    :param policy_kwargs: each member's network (SB3 ``ActorCriticPolicy`` arguments: ``net_arch``'s ``pi``
        layers, ``activation_fn``, ``ortho_init``, ``log_std_init``).
    :param continuous_cost: ``"projected"`` or ``"trace"`` (see the module docstring); ignored for ``Discrete``.
    """

    def __init__(self, observation_space, action_space, n_members: int = 5,
                 policy_kwargs: Optional[Dict[str, Any]] = None, continuous_cost: str = "projected"):
        super().__init__()
        if not isinstance(action_space, (spaces.Discrete, spaces.Box)):
            raise SLILInputError(f"DRIL takes Discrete or Box actions, got {action_space}")
        if continuous_cost not in CONTINUOUS_COSTS:
            raise SLILInputError(f"continuous_cost must be one of {', '.join(CONTINUOUS_COSTS)}, got "
                                 f"{continuous_cost!r}")
        if positive_int(n_members, "n_ensemble") < 2:
            raise SLILInputError("n_ensemble must be at least 2 (a variance over the members)")
        self.action_space, self.continuous_cost = action_space, continuous_cost
        dim = int(np.prod(observation_space.shape))
        self.members = StackedPolicies(n_members, dim, action_space, **member_network(policy_kwargs, "DRIL"))
        self.register_buffer("obs_mean", th.zeros(dim))
        self.register_buffer("obs_std", th.ones(dim))
        self.register_load_state_dict_pre_hook(_stack_member_state_dicts)

    def _standardize(self, obs: th.Tensor) -> th.Tensor:
        return (obs.reshape(len(obs), -1) - self.obs_mean) / self.obs_std

    def log_prob(self, k: int, obs: th.Tensor, acts: th.Tensor) -> th.Tensor:
        """log π_k(a | s) of member k (what its BC loss maximizes)."""
        return self.members.log_prob(self._standardize(obs), acts.expand(self.members.n_members, *acts.shape))[k]

    def fit(self, obs: np.ndarray, acts: np.ndarray, epochs: int, batch_size: int, lr: float,
            rng: np.random.Generator) -> np.ndarray:
        """Standardize with the pairs' mean and std, then fit every member by BC on its own bootstrap resample of
        them, all members in one network (:meth:`StackedPolicies.fit_bootstrap`); returns each member's mean
        negative log-likelihood over its last epoch."""
        n = len(obs)
        flat = obs.reshape(n, -1)
        self.obs_mean.copy_(th.as_tensor(flat.mean(0)))
        self.obs_std.copy_(th.as_tensor(np.maximum(flat.std(0), 1e-6)))
        device = self.obs_mean.device
        x = self._standardize(th.as_tensor(obs, dtype=th.float32, device=device))
        acts_t = th.as_tensor(acts, device=device,
                              dtype=th.long if isinstance(self.action_space, spaces.Discrete) else th.float32)
        self.train()
        try:
            return self.members.fit_bootstrap(x, acts_t, epochs, batch_size, lr, rng)
        finally:
            self.eval()

    @th.no_grad()
    def cost(self, obs: np.ndarray, acts: np.ndarray, batch_size: int = 4096) -> np.ndarray:
        """C_U(s, a) for a batch of raw states and actions, shape (n,)."""
        device = self.obs_mean.device
        n_members = self.members.n_members
        out = []
        for start in range(0, len(obs), batch_size):
            o = th.as_tensor(np.asarray(obs[start:start + batch_size], dtype=np.float32), device=device)
            heads = self.members(self._standardize(o))  # (E, n, ·): every member's logits or mean actions
            if isinstance(self.action_space, spaces.Discrete):
                a = th.as_tensor(np.asarray(acts[start:start + batch_size]), device=device).long().reshape(-1)
                probs = th.softmax(heads, -1).gather(-1, a.expand(n_members, -1)[..., None]).squeeze(-1)
                out.append(probs.var(0, unbiased=True))  # probs (E, n): π_i(a|s)
            else:
                low = th.as_tensor(self.action_space.low, dtype=th.float32, device=device).reshape(-1)
                high = th.as_tensor(self.action_space.high, dtype=th.float32, device=device).reshape(-1)
                means = th.clamp(heads, low, high)  # (E, n, d): μ_i(s)
                if self.continuous_cost == "trace":
                    out.append(means.var(0, unbiased=True).sum(-1))
                else:
                    a = th.as_tensor(np.asarray(acts[start:start + batch_size], dtype=np.float32), device=device)
                    a = th.clamp(a.reshape(means.shape[1:]), low, high)
                    projected = ((means - means.mean(0)) * a).sum(-1)  # (E, n): (μ_i − μ̄)ᵀ a
                    out.append((projected ** 2).sum(0) / (n_members - 1))  # aᵀ Cov_i[μ_i] a
        return th.cat(out).cpu().numpy() if out else np.zeros(0, dtype=np.float32)


def _stack_member_state_dicts(module: DisagreementEnsemble, state_dict, prefix: str, *_) -> None:
    """Load-state-dict pre-hook: a state dict saved when the members were E ``ActorCriticPolicy`` modules
    (``members.{k}.mlp_extractor.policy_net.{2j}``, ``members.{k}.action_net``, ``members.{k}.log_std``; their
    value side was never trained) is rewritten in place into the stacked layout.  Any other mismatch is left to
    ``load_state_dict``'s own strict check."""
    old = f"{prefix}members."
    if not any(key[len(old):].split(".")[0].isdigit() for key in state_dict if key.startswith(old)):
        return
    members = module.members
    names = {f"hidden.{j}": f"mlp_extractor.policy_net.{2 * j}" for j in range(len(members.hidden))}
    names["head"] = "action_net"
    wanted = [f"{old}{k}.{name}.{p}" for k in range(members.n_members) for name in names.values()
              for p in ("weight", "bias")]
    if not members.discrete:
        wanted += [f"{old}{k}.log_std" for k in range(members.n_members)]
    if not all(key in state_dict for key in wanted):
        return
    stacked = {}
    for new, name in names.items():
        stacked[f"{old}{new}.weight"] = th.stack([state_dict[f"{old}{k}.{name}.weight"].T
                                                  for k in range(members.n_members)])
        stacked[f"{old}{new}.bias"] = th.stack([state_dict[f"{old}{k}.{name}.bias"][None]
                                                for k in range(members.n_members)])
    if not members.discrete:
        stacked[f"{old}log_std"] = th.stack([state_dict[f"{old}{k}.log_std"] for k in range(members.n_members)])
    for key in [key for key in state_dict if key.startswith(old)]:
        del state_dict[key]
    state_dict.update(stacked)


class VecDRILReward(StateActionRewardVecWrapper):
    """Pays DRIL's clipped reward for each step: +1 where the ensemble's disagreement at (s_t, a_t) is within its
    expert quantile, −1 elsewhere; the env's reward stays in ``info["original_env_rew"]``.

    :param venv: the raw envs (put it beneath VecNormalize).
    :param reward_fn: maps (raw states, actions) to rewards (:meth:`DRIL.dril_reward`).
    """

    def __init__(self, venv: VecEnv, reward_fn):
        super().__init__(venv)
        self.reward_fn = reward_fn

    def score(self, obs: np.ndarray, actions: np.ndarray, dones: np.ndarray) -> np.ndarray:
        return self.reward_fn(obs, actions)  # C_U at (s_t, a_t)


class DRIL(SafeSaveLoad, ImitationPPO):
    """PPO on DRIL's clipped disagreement reward, with a BC step after every PPO minibatch step.

    :param policy: as PPO (``"MlpPolicy"``, ...).
    :param env: as PPO; a :class:`VecDRILReward` is installed beneath its VecNormalize.
    :param demonstrations: expert trajectories, a demonstration ``.npz`` or an env id; default: the env's id
        (its bundled demonstrations).  Kept out of the saved zip.
    :param n_demonstrations: use only the first N trajectories.
    :param n_ensemble: E, members of the ensemble (the paper's 5).
    :param ensemble_epochs: epochs over its resample each member is trained.
    :param ensemble_lr: the members' Adam learning rate (reference: 2.5e-4).
    :param ensemble_batch_size: expert pairs per member step (reference: 100).
    :param quantile: q of the clipping (the paper's 0.98).
    :param continuous_cost: ``"projected"`` (aᵀ Cov a) or ``"trace"`` for ``Box`` actions.
    :param bc_coef: weight of the BC term.
    :param bc_batch_size: expert pairs per BC step (reference: 100).
    :param allow_other_env: accept demonstrations recorded on another env id.
    :param ppo_kwargs: everything else is PPO's.
    """

    policy_aliases: ClassVar[Dict[str, Type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy, "CnnPolicy": CnnPolicy, "MultiInputPolicy": MultiInputPolicy,
        "MixtureMlpPolicy": MixtureMlpPolicy,
    }

    def __init__(self, policy, env, demonstrations: Union[None, str, Path, Sequence] = None,
                 n_demonstrations: Optional[int] = None, n_ensemble: int = 5, ensemble_epochs: int = 50,
                 ensemble_lr: float = 2.5e-4, ensemble_batch_size: int = 100, quantile: float = 0.98,
                 continuous_cost: str = "projected", bc_coef: float = 1.0, bc_batch_size: int = 100,
                 allow_other_env: bool = False, _init_setup_model: bool = True, **ppo_kwargs):
        super().__init__(policy, env, _init_setup_model=False, **ppo_kwargs)
        self.demonstrations = demonstrations
        self.n_demonstrations, self.n_ensemble = n_demonstrations, n_ensemble
        self.ensemble_epochs = ensemble_epochs
        self.ensemble_lr, self.ensemble_batch_size, self.quantile = ensemble_lr, ensemble_batch_size, quantile
        self.continuous_cost, self.bc_coef, self.bc_batch_size = continuous_cost, bc_coef, bc_batch_size
        self.allow_other_env = allow_other_env
        #: C_U's clipping bound (its `quantile` on the expert pairs), set once the ensemble is trained
        self.cost_threshold: Optional[float] = None
        self._check_settings()
        if _init_setup_model:
            self._setup_model()

    def _check_settings(self) -> None:
        """Check (and normalize) DRIL's own settings: at construction, and again for a loaded model."""
        self.n_demonstrations = None if self.n_demonstrations is None else positive_int(self.n_demonstrations,
                                                                                          "n_demonstrations")
        self.n_ensemble = positive_int(self.n_ensemble, "n_ensemble")
        self.ensemble_epochs = positive_int(self.ensemble_epochs, "ensemble_epochs")
        self.ensemble_lr = positive_float(self.ensemble_lr, "ensemble_lr")
        self.ensemble_batch_size = positive_int(self.ensemble_batch_size, "ensemble_batch_size")
        quantile, bc_coef = self.quantile, self.bc_coef
        if isinstance(quantile, bool) or not isinstance(quantile, (int, float)) or not 0 < quantile < 1:
            raise SLILInputError(f"quantile must be a number strictly between 0 and 1, got {quantile!r}")
        self.quantile = float(quantile)
        if isinstance(bc_coef, bool) or not isinstance(bc_coef, (int, float)) or not 0 <= bc_coef < float("inf"):
            raise SLILInputError(f"bc_coef must be a finite number >= 0, got {bc_coef!r}")
        self.bc_coef = float(bc_coef)
        self.bc_batch_size = positive_int(self.bc_batch_size, "bc_batch_size")
        if self.cost_threshold is not None and (isinstance(self.cost_threshold, bool) or not isinstance(
                self.cost_threshold, (int, float)) or not np.isfinite(self.cost_threshold)):
            raise SLILInputError(f"cost_threshold must be a finite number or None, got {self.cost_threshold!r}")
        self.allow_other_env = bool(self.allow_other_env)

    # ------------------------------------------------------------------------------------------------- set-up
    def _setup_model(self) -> None:
        super()._setup_model()
        self.ensemble = DisagreementEnsemble(self.observation_space, self.action_space, self.n_ensemble,
                                             self.policy_kwargs, self.continuous_cost).to(self.device)
        self.reward_wrapper = None
        if self.env is not None:
            self._setup_imitation(self.env)

    def _setup_imitation(self, env: VecEnv) -> None:
        """Load and check the demonstrations and install the reward wrapper beneath VecNormalize."""
        env_id = env_id_of(env)
        trajectories = load_demonstrations(self.demonstrations, env_id, self.observation_space,
                                           self.action_space, self.n_demonstrations, self.allow_other_env)
        self._expert_obs, self._expert_acts = expert_pairs(trajectories)
        inner = env
        while isinstance(inner, VecEnvWrapper):
            if isinstance(inner, VecDRILReward):
                inner.reward_fn = self.dril_reward
                self.reward_wrapper = inner
                return
            inner = inner.venv
        top, self.reward_wrapper = install_beneath_normalize(env, lambda raw: VecDRILReward(raw, self.dril_reward))
        self.env = top

    def set_env(self, env, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self._setup_imitation(self.env)

    def _get_torch_save_params(self):
        state_dicts, tensors = super()._get_torch_save_params()
        return [*state_dicts, "ensemble"], tensors  # the ensemble is the reward: it travels with the model

    def _excluded_save_params(self) -> List[str]:
        return [*super()._excluded_save_params(), "demonstrations", "reward_wrapper", "ensemble", "_expert_obs",
                "_expert_acts", "_bc_losses"]

    # ------------------------------------------------------------------------------------------------- ensemble
    def train_ensemble(self) -> None:
        """Fit each member by BC on its own bootstrap resample of the expert pairs (all members at once, in one
        stacked network), then set the clipping bound to the ``quantile`` of C_U over those pairs (those the
        ensemble was fitted to)."""
        obs, acts = self._expert_obs, self._expert_acts
        nll = self.ensemble.fit(obs, acts, self.ensemble_epochs, self.ensemble_batch_size, self.ensemble_lr,
                                np.random.default_rng(self.seed))
        for k, value in enumerate(nll):
            self.logger.record(f"dril/ensemble_{k}_nll", float(value))
        self.cost_threshold = float(np.quantile(self.ensemble.cost(obs, acts), self.quantile))
        self.logger.record("dril/cost_threshold", self.cost_threshold)

    def dril_reward(self, obs: np.ndarray, acts: np.ndarray) -> np.ndarray:
        """−C_U^clip(s, a): +1 where C_U(s, a) is within its expert quantile, −1 elsewhere."""
        if self.cost_threshold is None:
            raise RuntimeError("DRIL's ensemble is not trained yet: call learn() or train_ensemble() first")
        return np.where(self.ensemble.cost(obs, acts) <= self.cost_threshold, 1.0, -1.0).astype(np.float32)

    # ------------------------------------------------------------------------------------------------- loop
    def _expert_batch(self, size: int):
        index = np.random.randint(0, len(self._expert_obs), size=size)
        return expert_batch(self, self._expert_obs, self._expert_acts, index)

    def _after_minibatch_step(self, index: int) -> None:
        """Follow every PPO optimizer step by one BC step on ``bc_batch_size`` expert pairs (paper Alg. 1: the BC
        loss is minimized alongside the RL cost)."""
        if self.bc_coef == 0:
            return
        self._bc_losses.append(bc_step(self, *self._expert_batch(self.bc_batch_size), self.bc_coef))

    def train(self) -> None:
        self._bc_losses: List[float] = []
        super().train()
        if self.bc_coef > 0:
            self.logger.record("train/bc_loss", float(np.mean(self._bc_losses)) if self._bc_losses else
                               float("nan"))
            self.logger.record("train/bc_steps", len(self._bc_losses))

    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        continue_training = super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        # the share of steps within the expert's disagreement bound (+1 rewards) in this rollout
        self.logger.record("rollout/dril_in_support", float((rollout_buffer.rewards > 0).mean()))
        return continue_training

    def _setup_learn(self, *args, **kwargs):
        """PPO's set-up (logger included); the first ``learn`` then trains the ensemble (no env steps)."""
        result = super()._setup_learn(*args, **kwargs)
        if self.cost_threshold is None:
            if self.reward_wrapper is None:
                raise SLILInputError("DRIL needs an env and its demonstrations to learn: pass env= to DRIL.load")
            self.train_ensemble()
        return result

    def learn(self: SelfDRIL, total_timesteps: int, callback=None, log_interval: int = 1,
              tb_log_name: str = "DRIL", reset_num_timesteps: bool = True, progress_bar: bool = False) -> SelfDRIL:
        return super().learn(total_timesteps=total_timesteps, callback=callback, log_interval=log_interval,
                             tb_log_name=tb_log_name, reset_num_timesteps=reset_num_timesteps,
                             progress_bar=progress_bar)



def build(env, demonstrations=None, n_demonstrations=None, seed: int = 0, device="auto", **hyperparams) -> DRIL:
    """DRIL with the task's ``slil.yml`` PPO settings (SLIL's own keys dropped), then ``hyperparams`` (DRIL's,
    PPO's, ``n_envs``, ``normalize``)."""
    kwargs, n_envs, normalize = ppo_settings(env_id_of(env), hyperparams)
    policy = kwargs.pop("policy", "MlpPolicy")
    return DRIL(policy, make_env(env, n_envs, normalize, seed), demonstrations=demonstrations,
                n_demonstrations=n_demonstrations, seed=seed, device=device, **kwargs)
