"""SLIL: Stabilized Likelihood-based Imitation Learning, stage 2 (paper §4.1, Eq. 4).

Paper: "SLIL: Stabilized Likelihood-based Imitation Learning" (ICLR 2022 submission on OpenReview).

Each iteration i trains the policy on

    E_(s,a)~D_E [log π(a|s)]  +  1_λ(i) · E_s~π [log P_E(s)]                         (Eq. 4)

The first term is behaviour cloning on the expert pairs, every iteration.  The second is PPO on the density
reward of a pretrained flow (:mod:`sb3_slil.rewards`: calibrated, with a soft floor and termination treated as
an absorbing state by default), only in iterations with i mod λ == 0; an iteration whose gate is closed collects
no rollout, spends no environment steps and trains on BC alone.  Within an open iteration the two terms form one
objective: every PPO minibatch step also carries the BC term on as many expert pairs
(:meth:`SLIL._evaluate_minibatch`, a seam of the PPO loop in
:mod:`sb3_slil.common.imitation_ppo`), so one gradient step follows the sum of Eq. 4.

:data:`ABLATIONS` names the learners a results table compares: full SLIL, each term alone, and the paper's
literal reward.
"""

from __future__ import annotations

import numbers
import warnings
from pathlib import Path
from typing import Any, ClassVar, Dict, List, Optional, Sequence, Type, TypeVar, Union

import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy, BasePolicy
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_slil.common.checks import positive_int
from sb3_slil.common.env_ids import check_same_env, env_id_of
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.expert_data import bc_step, expert_batch, expert_pairs
from sb3_slil.common.imitation_ppo import ImitationPPO
from sb3_slil.common.safe_zip import SafeSaveLoad
from sb3_slil.common.spaces import check_state_space
from sb3_slil.common.vec_env import find_normalize, install_beneath_normalize
from sb3_slil.flows.fitted import check_flow_kwargs
from sb3_slil.rewards import DEFAULT_REWARD, check_reward_mode
from sb3_slil.slil.buffers import DeferredRewardRolloutBuffer
from sb3_slil.slil.policies import CnnPolicy, MixtureMlpPolicy, MlpPolicy, MultiInputPolicy
from sb3_slil.wrappers import VecDCNFRewardWrapper

SelfSLIL = TypeVar("SelfSLIL", bound="SLIL")

#: short name -> SLIL keyword arguments of the learners an ablation compares (results tables use the names)
ABLATIONS: Dict[str, Dict[str, Any]] = {
    "slil": {},                                   # both terms of Eq. 4, the default reward
    "bc_only": {"use_density_reward": False},     # the BC term alone: same network, optimizer and BC samples
    "density_only": {"bc_coef": 0.0},             # the density reward alone (PPO on it, no BC term)
    "slil_raw": {"reward": "raw"},                # both terms, the paper's literal reward log P_E(s)
}


def _evaluate_critic_on_first(policy: ActorCriticPolicy, obs: th.Tensor, actions: th.Tensor, n: int):
    """``ActorCriticPolicy.evaluate_actions`` on rows whose first ``n`` alone need a value: the actor sees all
    rows, the critic the first ``n`` (the expert rows of a fused minibatch would have their values discarded, and
    the critic is half of the network's work)."""
    features = policy.extract_features(obs)
    pi_features, vf_features = (features, features) if policy.share_features_extractor else features
    latent_pi = policy.mlp_extractor.forward_actor(pi_features)
    latent_vf = policy.mlp_extractor.forward_critic(vf_features[:n])
    distribution = policy._get_action_dist_from_latent(latent_pi)
    return policy.value_net(latent_vf), distribution.log_prob(actions), distribution.entropy()


class SLIL(SafeSaveLoad, ImitationPPO):
    """PPO with a behaviour-cloning term every iteration and the density reward every ``lambda_gate``-th.

    :param policy: as PPO (``"MlpPolicy"``, ...).
    :param env: as PPO.  Its VecEnv gets a :class:`~sb3_slil.wrappers.VecDCNFRewardWrapper` installed beneath any
        ``VecNormalize``, so the flow scores raw states and the policy sees normalized ones.
    :param demonstrations: expert trajectories (``imitation`` ``Trajectory`` list), a demonstration ``.npz``, a
        folder written by ``imitation.data.serialize.save``, or one of the paper's tasks (its bundled training
        demonstrations); default: the env's bundled ones (paper tasks only; any other env needs them passed).
    :param flow: a ``DCNF``, a flow zip, or an env id (its pretrained flow).  Default: a paper task's bundled
        flow; for any other env (or with ``flow_kwargs``) a DCNF fitted on the demonstrations' states, once, and
        cached by a fingerprint of states and settings (:func:`sb3_slil.flows.fitted.fit_for_demonstrations`).
    :param lambda_gate: λ of Eq. 4: the density reward (and an env rollout) in iterations i with i mod λ == 0.
    :param bc_coef: weight of the BC term.
    :param bc_batch_size: expert pairs per BC gradient step in an iteration whose gate is closed (BC alone).  With
        the gate open, each PPO minibatch carries the BC term on ``batch_size`` expert pairs instead.
    :param bc_steps: BC gradient steps in an iteration whose gate is closed; default: enough for BC to see as many
        expert pairs as PPO's epochs draw from a rollout (``n_epochs × n_steps × n_envs / bc_batch_size``).
    :param n_demonstrations: use only the first N trajectories; a flow named by env id (the default) is then the
        one trained on those N trajectories only (``load_pretrained(env_id, n_trajectories=N)``).
    :param reward: the density reward's mode, one of :data:`sb3_slil.rewards.REWARD_MODES`: ``"soft"`` (the
        default: soft floor, termination worth the floor forever), ``"calibrated"``, or ``"raw"`` (log P_E(s)).
    :param reward_min: the reward's floor (``None``: the mode's default).
    :param reward_max: the reward's cap (``None``: the mode's default).
    :param absorbing: termination as an absorbing state at the floor (``None``: the mode's default).
    :param use_density_reward: ``False`` trains the BC term alone (the ``"bc_only"`` ablation): iterations whose
        gate is open still collect a rollout (so env steps count alike) but train BC on as many expert pairs as
        PPO's minibatches would have carried, and no flow is loaded.
    :param bc_in_ppo_update: ``True`` (Eq. 4, the default): with the gate open the BC term joins each PPO
        minibatch's loss.  ``False``: PPO's epochs run on the density reward alone, then as many BC steps on as
        many expert pairs as the minibatches would have carried, so the policy PPO's ratios compare with is not
        moved by the BC term during PPO's epochs (the ``bc_clipping`` experiment's question).
    :param allow_other_env: accept demonstrations or a flow recorded on another env id than ``env``'s
        (deliberate transfer between tasks with the same spaces; a warning instead of an error).
    :param flow_kwargs: without ``flow=``, fit the flow on the demonstrations with these changes to the default
        fit (keys of :data:`sb3_slil.flows.fitted.DEFAULT_SETTINGS`, e.g. ``{"n_iterations": 500}``, and
        ``progress_bar``), on a paper task too (``{}``: the default fit).  Plain JSON, saved with the model.
    :param ppo_kwargs: everything else is PPO's.
    """

    policy_aliases: ClassVar[Dict[str, Type[BasePolicy]]] = {
        "MlpPolicy": MlpPolicy, "CnnPolicy": CnnPolicy, "MultiInputPolicy": MultiInputPolicy,
        "MixtureMlpPolicy": MixtureMlpPolicy,
    }

    def __init__(self, policy, env, demonstrations: Union[None, str, Path, Sequence] = None,
                 flow: Any = None, lambda_gate: int = 2, bc_coef: float = 1.0, bc_batch_size: int = 256,
                 bc_steps: Optional[int] = None, n_demonstrations: Optional[int] = None,
                 reward: str = DEFAULT_REWARD, reward_min: Optional[float] = None,
                 reward_max: Optional[float] = None, absorbing: Optional[bool] = None,
                 use_density_reward: bool = True, bc_in_ppo_update: bool = True, allow_other_env: bool = False,
                 flow_kwargs: Optional[Dict[str, Any]] = None, _init_setup_model: bool = True, **ppo_kwargs):
        ppo_kwargs.setdefault("rollout_buffer_class", DeferredRewardRolloutBuffer)
        super().__init__(policy, env, _init_setup_model=False, **ppo_kwargs)
        self.lambda_gate, self.bc_coef, self.bc_batch_size, self.bc_steps = lambda_gate, bc_coef, bc_batch_size, \
            bc_steps
        self.n_demonstrations, self.reward = n_demonstrations, reward
        self.reward_min, self.reward_max, self.absorbing = reward_min, reward_max, absorbing
        self.use_density_reward, self.allow_other_env = use_density_reward, allow_other_env
        self.bc_in_ppo_update = bc_in_ppo_update
        self.flow_kwargs = flow_kwargs
        self._check_settings()
        self.demonstrations, self.flow = demonstrations, flow
        self.slil_iteration = 0
        self._gate_open = False
        self._fused_bc = None  # this train() call's expert minibatches while the gate is open
        if _init_setup_model:
            self._setup_model()

    def _check_settings(self) -> None:
        """Check (and normalize) SLIL's own settings: at construction, and again for a loaded model, whose
        settings come from a file (:func:`sb3_slil.common.safe_zip.check_settings`)."""
        self.lambda_gate = positive_int(self.lambda_gate, "lambda_gate")
        self.bc_batch_size = positive_int(self.bc_batch_size, "bc_batch_size")
        self.bc_steps = None if self.bc_steps is None else positive_int(self.bc_steps, "bc_steps")
        self.n_demonstrations = None if self.n_demonstrations is None else positive_int(self.n_demonstrations,
                                                                                           "n_demonstrations")
        bc_coef = self.bc_coef
        if isinstance(bc_coef, bool) or not isinstance(bc_coef, numbers.Real) or not 0 <= bc_coef < float("inf"):
            raise SLILInputError(f"bc_coef must be a finite number >= 0, got {bc_coef!r}")
        self.bc_coef = float(bc_coef)
        self.reward = check_reward_mode(self.reward)
        self.use_density_reward = bool(self.use_density_reward)
        self.bc_in_ppo_update = bool(self.bc_in_ppo_update)  # a zip saved before it existed loads as True
        self.allow_other_env = bool(self.allow_other_env)
        self.flow_kwargs = check_flow_kwargs(self.flow_kwargs)

    # ------------------------------------------------------------------------------------------------- set-up
    @staticmethod
    def _wrap_env(env, verbose: int = 0, monitor_wrapper: bool = True) -> VecEnv:
        """SB3's (env id or env to VecEnv), then the one check of the observation space: flat Box only, refused
        in one line before SB3 or the flow meet anything else (construction, ``load(env=)``, ``set_env``)."""
        # the env's own space: SB3's wrapping would already have transposed an image one
        check_state_space(env.observation_space, env_id_of(env) or "the env")
        return ImitationPPO._wrap_env(env, verbose, monitor_wrapper)

    def _setup_model(self) -> None:
        super()._setup_model()
        if self.env is not None:
            self._setup_imitation(self.env)

    def _setup_imitation(self, env: VecEnv) -> None:
        """Load and check the demonstrations and the flow, and install the reward wrapper on ``env``."""
        env_id = env_id_of(env)
        flow = self.flow
        if flow is not None and self.flow_kwargs is not None and self.use_density_reward:
            warnings.warn("SLIL: flow= is given, so flow_kwargs (how SLIL fits a flow without one) is not used",
                          stacklevel=2)
        self._expert_obs, self._expert_acts = self._load_demonstrations(self.demonstrations, env_id)
        self.reward_wrapper = None
        if self.use_density_reward:
            self._install_reward(env, flow)  # flow None: the default flow (see _default_flow)
            flow_env = self.reward_wrapper.reward_fn.flow.env_id
            check_same_env(flow_env, env_id, f"flow {flow!r}" if isinstance(flow, (str, Path)) else "the flow",
                           self.allow_other_env)
        if isinstance(self.rollout_buffer, DeferredRewardRolloutBuffer):
            # wired wherever the wrapper is (re)installed: after load() or set_env() too, never a stale source
            self.rollout_buffer.reward_source = None if self.reward_wrapper is None else \
                self.reward_wrapper.score_pending

    def _load_demonstrations(self, demonstrations, env_id: Optional[str]):
        """Expert (obs, acts) arrays, checked the same way however they arrive (list, file, folder or env id;
        :func:`sb3_slil.experts.demonstrations.resolve_demonstrations`).  The trajectories are kept (never saved)
        for a flow that is fitted on them."""
        from sb3_slil.experts.demonstrations import resolve_demonstrations

        trajectories = resolve_demonstrations(demonstrations, env_id, self.observation_space, self.action_space,
                                              self.n_demonstrations, self.allow_other_env)
        self._demonstration_trajectories = trajectories
        return expert_pairs(trajectories)

    def _default_flow(self, env_id: Optional[str]):
        """The flow when none is given: a paper task's bundled one (its id; with ``n_demonstrations``, the one of
        those first N bundled trajectories), else — any other env, or ``flow_kwargs`` given — a DCNF fitted on
        the demonstrations, cached by fingerprint (fitted once; prints one line either way)."""
        from sb3_slil.tasks import TASKS

        if env_id in TASKS and self.flow_kwargs is None:
            return env_id
        from sb3_slil.flows.fitted import fit_for_demonstrations

        why = (f"flow_kwargs={self.flow_kwargs} given" if env_id in TASKS else
               f"no flow= given and {env_id or 'the env'} has no bundled flow")
        return fit_for_demonstrations(self._demonstration_trajectories, env_id, self.flow_kwargs, self.device,
                                      why=why)

    def _install_reward(self, env: VecEnv, flow) -> None:
        """Put the density reward beneath VecNormalize (RL-Zoo adds it above the env wrappers).

        VecNormalize's reward normalization is switched off: it would see the env's reward (or the deferred
        zeros), not the density reward PPO trains on, which is already calibrated.
        """
        inner: VecEnv = env
        while isinstance(inner, VecEnvWrapper):
            if isinstance(inner, VecDCNFRewardWrapper):  # set_env() on an env that has it already
                self.reward_wrapper = inner
                return
            inner = inner.venv
        holder, _ = find_normalize(env)
        if flow is None:
            flow = self._default_flow(env_id_of(env))
        deferred = issubclass(self.rollout_buffer_class, DeferredRewardRolloutBuffer)
        wrapper_args = dict(flow=flow, reward=self.reward, reward_min=self.reward_min, reward_max=self.reward_max,
                            absorbing=self.absorbing, device=self.device, deferred=deferred,
                            n_trajectories=self.n_demonstrations)
        if holder is not None and holder.norm_reward:
            warnings.warn("SLIL switches off VecNormalize's reward normalization (it would normalize the env's "
                          "reward, not the density reward)", stacklevel=3)
            holder.norm_reward = False
        self.env, self.reward_wrapper = install_beneath_normalize(
            env, lambda raw: VecDCNFRewardWrapper(raw, **wrapper_args))

    def set_env(self, env, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self._setup_imitation(self.env)

    def _excluded_save_params(self) -> List[str]:
        # expert data and the flow stay out of the zip; SLIL.load(path, env, demonstrations=..., flow=...)
        return [*super()._excluded_save_params(), "demonstrations", "flow", "reward_wrapper", "_expert_obs",
                "_expert_acts", "_demonstration_trajectories", "_fused_bc", "_fused_bc_losses"]

    # ------------------------------------------------------------------------------------------------- loop
    def collect_rollouts(self, env, callback, rollout_buffer, n_rollout_steps: int) -> bool:
        """Eq. 4's gate: iteration i collects a rollout (and trains PPO on it) only when i mod λ == 0."""
        self.slil_iteration += 1
        self._gate_open = self.slil_iteration % self.lambda_gate == 0
        if not self._gate_open:
            return True
        if self.reward_wrapper is None:  # bc_only: the rollout only counts env steps and the env's own return
            return super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        self.reward_wrapper.clear_pending()
        continue_training = super().collect_rollouts(env, callback, rollout_buffer, n_rollout_steps)
        wrapped = self.reward_wrapper.episode_returns
        if wrapped:
            self.logger.record("rollout/ep_rew_wrapped_mean", float(np.mean(wrapped)))
        return continue_training

    def train(self) -> None:
        self.logger.record("train/gate_open", int(self._gate_open))
        if self._gate_open and self.use_density_reward:
            if self.bc_coef > 0 and self.bc_in_ppo_update:
                self._prepare_fused_bc()
                try:
                    super().train()  # PPO on the density reward (second term of Eq. 4) plus the BC term
                finally:
                    self._fused_bc = None
                losses = self._fused_bc_losses
                self.logger.record("train/bc_loss", float(np.mean(losses)) if losses else float("nan"))
            else:
                super().train()  # density_only: PPO alone; or PPO's epochs first, then the BC term
                if self.bc_coef > 0:
                    self._train_bc(steps=self._n_ppo_minibatches(), batch_size=self.batch_size)
        elif self.bc_coef > 0:
            # a closed gate, or bc_only: BC alone; bc_only's open iterations take the expert pairs PPO's
            # minibatches would have carried (same steps and batch), so only the density term differs
            self._update_learning_rate(self.policy.optimizer)
            if self._gate_open:
                self._train_bc(steps=self._n_ppo_minibatches(), batch_size=self.batch_size)
            else:
                self._train_bc()
        # (bc_coef == 0 with the gate closed: nothing to train; no optimizer step, so Adam's momentum stays put)
        self.logger.record("train/slil_iteration", self.slil_iteration)

    def _n_ppo_minibatches(self) -> int:
        return self.n_epochs * -(-self.n_steps * self.n_envs // self.batch_size)

    def _prepare_fused_bc(self) -> None:
        """Draw, gather and normalize the expert pairs of every PPO minibatch of this ``train()`` call up front
        (per-call work is what costs on a CPU; VecNormalize's statistics do not change during ``train()``)."""
        n_minibatches = self._n_ppo_minibatches()
        index = np.random.randint(0, len(self._expert_obs), size=n_minibatches * self.batch_size)
        expert_obs, expert_acts = self._expert_batch(index)
        self._fused_bc = (expert_obs.reshape(n_minibatches, self.batch_size, *expert_obs.shape[1:]),
                          expert_acts.reshape(n_minibatches, self.batch_size, *expert_acts.shape[1:]))
        self._fused_bc_losses: List[float] = []

    def _evaluate_minibatch(self, index: int, obs: th.Tensor, actions: th.Tensor):
        """With the gate open, PPO's minibatch and ``batch_size`` expert pairs in one forward pass; the BC term
        −bc_coef · mean log π(a_E|s_E) (Eq. 4's first term) joins PPO's loss, so both terms share one backward
        pass, one gradient clip and one optimizer step."""
        if self._fused_bc is None:
            return super()._evaluate_minibatch(index, obs, actions)
        batches_obs, batches_acts = self._fused_bc
        n, k = len(obs), index % len(batches_obs)
        joint_obs = th.cat([obs, batches_obs[k]])
        joint_acts = th.cat([actions.to(batches_acts.dtype), batches_acts[k]])
        if type(self.policy).evaluate_actions is ActorCriticPolicy.evaluate_actions:
            # SB3's own evaluation, less the critic on the expert rows (their values would be discarded)
            values, log_prob, entropy = _evaluate_critic_on_first(self.policy, joint_obs, joint_acts, n)
        else:  # a policy's own evaluate_actions, used as it is
            values, log_prob, entropy = self.policy.evaluate_actions(joint_obs, joint_acts)
            values = values[:n]
        bc_loss = -self.bc_coef * log_prob[n:].mean()
        self._fused_bc_losses.append(float(bc_loss.detach()))
        return values, log_prob[:n], None if entropy is None else entropy[:n], bc_loss

    def _expert_batch(self, index: np.ndarray):
        return expert_batch(self, self._expert_obs, self._expert_acts, index)

    def _train_bc(self, steps: Optional[int] = None, batch_size: Optional[int] = None) -> None:
        """The first term of Eq. 4: gradient steps on −bc_coef · log π(a_E | s_E) over expert minibatches.

        By default ``bc_steps`` steps of ``bc_batch_size`` pairs: large BC batches and fewer steps, because on a
        CPU a step's cost is mostly per-call overhead; that keeps the BC term's share of an iteration small
        while it sees as many samples as PPO's epochs do.
        """
        self.policy.set_training_mode(True)
        batch_size = batch_size or self.bc_batch_size
        if steps is None:
            samples = self.n_epochs * self.n_steps * self.n_envs
            steps = self.bc_steps if self.bc_steps is not None else max(1, -(-samples // batch_size))
        losses = []
        for _ in range(steps):
            index = np.random.randint(0, len(self._expert_obs), size=batch_size)
            losses.append(bc_step(self, *self._expert_batch(index), self.bc_coef))
        self.logger.record("train/bc_loss", float(np.mean(losses)) if losses else float("nan"))
        self.logger.record("train/bc_steps", steps)

    def expert_nll(self) -> float:
        """Mean −log π(a_E | s_E) over all expert pairs (how well the policy clones the expert)."""
        self.policy.set_training_mode(False)
        with th.no_grad():
            obs, acts = self._expert_batch(np.arange(len(self._expert_obs)))
            _, log_prob, _ = self.policy.evaluate_actions(obs, acts)
        return float(-log_prob.mean())

    def learn(self: SelfSLIL, total_timesteps: int, callback=None, log_interval: int = 1,
              tb_log_name: str = "SLIL", reset_num_timesteps: bool = True, progress_bar: bool = False) -> SelfSLIL:
        return super().learn(total_timesteps=total_timesteps, callback=callback, log_interval=log_interval,
                             tb_log_name=tb_log_name, reset_num_timesteps=reset_num_timesteps,
                             progress_bar=progress_bar)
