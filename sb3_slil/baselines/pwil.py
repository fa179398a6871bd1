"""``pwil`` / ``pwil_ppo``: Primal Wasserstein Imitation Learning.

Paper: Dadashi, Hussenot, Geist and Pietquin, "Primal Wasserstein Imitation Learning" (ICLR 2021; arXiv
2006.04678).  PWIL pays each step for how cheaply the agent's visit can be coupled, greedily and online, to the
expert's empirical distribution (paper Alg. 1):

- the expert's D atoms (standardized states, or state-action pairs) each weigh 1/D, and every one of the
  episode's T agent steps brings a mass of 1/T;
- step t moves its mass to the nearest expert atoms that still have weight, consuming their weight, at cost
  c_t = Σ_j (mass moved to atom j) · ||x_t − e_j||;
- the reward is r_t = α · exp(−β · T / √d · c_t) with α = β = 5 (the paper's), d the atoms' dimension;
- the atoms' weights are restored at the start of every episode (one rewarder per env of a VecEnv).

Atoms are standardized with the expert's mean and standard deviation (the paper's), ``Discrete`` actions one-hot
encoded in the state-action variant.  ``use_actions=False`` gives the paper's state-only variant.  T is the env's
time limit (``spec.max_episode_steps``) unless ``horizon=`` says otherwise.  The reward of step t is that of
(s_t, a_t), the state the action is taken in (as the paper's reference code does; for the state-only variant too).

Learners: :class:`PWILSAC` (``pwil``) — SB3 SAC, the faithful stand-in for the paper's off-policy D4PG learner,
with RL-Zoo's SAC settings for the task's entry (Box actions only) and, as the paper's reference code, a replay
buffer prefilled with 50,000 expert transitions at reward α; :class:`PWILPPO` (``pwil_ppo``) — PPO with
SLIL's PPO settings for the task: our comparison setting, not the paper's.  The paper also subsamples each
demonstration (one transition in 20); ``subsample=1`` (the default) keeps every transition, as the other
methods here see them.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, ClassVar, Dict, List, Optional, Sequence, Union

import numpy as np
from gymnasium import spaces
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper

from sb3_slil.baselines.common import (
    StateActionRewardVecWrapper,
    expert_pairs,
    install_beneath_normalize,
    load_demonstrations,
    make_env,
    non_negative_int,
    positive_float,
    positive_int,
    ppo_settings,
)
from sb3_slil.common.env_ids import env_id_of
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.safe_zip import SafeSaveLoad
from sb3_slil.slil.policies import MixtureMlpPolicy


def _features(obs: np.ndarray, acts: Optional[np.ndarray], action_space) -> np.ndarray:
    """Flat (state) or (state, action) rows; Discrete actions one-hot."""
    x = np.asarray(obs, dtype=np.float64).reshape(len(obs), -1)
    if acts is None:
        return x
    if isinstance(action_space, spaces.Discrete):
        a = np.eye(action_space.n)[np.asarray(acts, dtype=np.int64).reshape(-1) - action_space.start]
    else:
        a = np.asarray(acts, dtype=np.float64).reshape(len(obs), -1)
    return np.concatenate([x, a], axis=1)


class PWILRewarder:
    """The greedy coupling of one agent's episode to the expert atoms, and the reward it pays (paper Alg. 1).

    :param atoms: expert atoms, shape (D, d), already standardized.
    :param horizon: T, the episode length whose steps each bring a mass of 1/T.
    :param alpha: α of the reward.
    :param beta: β of the reward.
    """

    def __init__(self, atoms: np.ndarray, horizon: int, alpha: float = 5.0, beta: float = 5.0):
        self.atoms = np.asarray(atoms, dtype=np.float64)
        self.horizon, self.alpha, self.beta = positive_int(horizon, "horizon"), float(alpha), float(beta)
        self.reward_scale = self.beta * self.horizon / math.sqrt(self.atoms.shape[1])
        self._squared_norms = np.einsum("ij,ij->i", self.atoms, self.atoms)
        self.reset()

    def reset(self) -> None:
        """A new episode: every expert atom weighs 1/D again."""
        self.weights = np.full(len(self.atoms), 1.0 / len(self.atoms))

    def cost(self, x: np.ndarray) -> float:
        """Move the step's mass 1/T to the nearest atoms with weight left, consuming their weight; return the
        transport cost (inf once the expert's weight is used up: a step beyond T)."""
        mass = 1.0 / self.horizon
        x = np.asarray(x, dtype=np.float64)
        active = self.weights > 1e-15
        n_active = int(active.sum())
        if n_active == 0:
            return float("inf")
        # ||e − x||² = ||e||² − 2 e·x + ||x||² for all atoms at once (one matrix-vector product: the bulk of a
        # step's cost); used-up atoms are out of reach
        distances = np.sqrt(np.maximum(self._squared_norms - 2.0 * (self.atoms @ x) + x @ x, 0.0))
        distances[~active] = np.inf
        # usually about D/T of the nearest atoms carry the mass: a partial sort of a few more is enough
        k = min(n_active, 2 * math.ceil(len(self.atoms) / self.horizon) + 2)
        while True:
            nearest = np.argpartition(distances, k - 1)[:k]
            nearest = nearest[np.argsort(distances[nearest], kind="stable")]
            weights = self.weights[nearest]
            covered = np.cumsum(weights)
            # atoms before n_full are used up by this step (a tolerance, or rounding would leave the last step
            # of an episode uncovered by a weight of 1e-17)
            n_full = int(np.searchsorted(covered, mass - 1e-12))
            if n_full < k:
                rest = min(mass - (covered[n_full - 1] if n_full else 0.0), weights[n_full])
                cost = float(weights[:n_full] @ distances[nearest[:n_full]]) + rest * distances[nearest[n_full]]
                self.weights[nearest[:n_full]] = 0.0
                self.weights[nearest[n_full]] = max(0.0, weights[n_full] - rest)
                return cost
            if k == n_active:  # the whole remaining weight is less than the step's mass
                self.weights[:] = 0.0
                return float("inf")
            k = min(n_active, 2 * k)

    def reward(self, x: np.ndarray) -> float:
        """α · exp(−β · T/√d · c): 0 once the expert's weight is used up."""
        return float(self.alpha * math.exp(-self.reward_scale * self.cost(x)))


class VecPWILReward(StateActionRewardVecWrapper):
    """PWIL's reward for every env of a VecEnv, each with its own rewarder, restored when its episode ends.

    The env's own reward stays in ``info["original_env_rew"]``.

    :param venv: the raw envs (beneath VecNormalize).
    :param atoms: standardized expert atoms.
    :param mean: the standardization's mean.
    :param std: the standardization's standard deviation.
    :param horizon: T.
    :param use_actions: state-action atoms (else states only).
    :param alpha: α.
    :param beta: β.
    """

    def __init__(self, venv: VecEnv, atoms: np.ndarray, mean: np.ndarray, std: np.ndarray, horizon: int,
                 use_actions: bool = True, alpha: float = 5.0, beta: float = 5.0):
        super().__init__(venv)
        self.mean, self.std, self.use_actions = mean, std, use_actions
        self.rewarders = [PWILRewarder(atoms, horizon, alpha, beta) for _ in range(venv.num_envs)]

    def on_reset(self) -> None:
        for rewarder in self.rewarders:
            rewarder.reset()

    def score(self, obs: np.ndarray, actions: np.ndarray, dones: np.ndarray) -> np.ndarray:
        x = (_features(obs, actions if self.use_actions else None, self.action_space) - self.mean) / self.std
        scored = np.array([r.reward(row) for r, row in zip(self.rewarders, x, strict=True)], dtype=np.float32)
        for i in np.flatnonzero(dones):
            self.rewarders[i].reset()  # the next episode couples to the full expert distribution again
        return scored

    def episode_rewards(self, trajectory) -> np.ndarray:
        """The reward each step of one whole episode (a ``Trajectory``: states, actions) gets from a fresh
        coupling, as an agent's episode would in training: for judging what the reward says of any behaviour."""
        rewarder = PWILRewarder(self.rewarders[0].atoms, self.rewarders[0].horizon, self.rewarders[0].alpha,
                                self.rewarders[0].beta)
        acts = trajectory.acts if self.use_actions else None
        x = (_features(trajectory.obs[:len(trajectory.acts)], acts, self.action_space) - self.mean) / self.std
        return np.array([rewarder.reward(row) for row in x])


class _PWILSetup:
    """What both PWIL learners add to their SB3 algorithm: demonstrations, atoms and the reward wrapper.

    :param demonstrations: expert trajectories, a demonstration ``.npz`` or an env id; default: the env's.
    :param n_demonstrations: use only the first N trajectories.
    :param use_actions: state-action atoms (the paper's default) or states only.
    :param alpha: α (the paper's 5).
    :param beta: β (the paper's 5).
    :param horizon: T; default the env's ``max_episode_steps``.
    :param subsample: keep one expert transition in ``subsample`` (the paper: 20; default 1, all).
    :param allow_other_env: accept demonstrations recorded on another env id.
    """

    _PWIL_ARGS: ClassVar[Sequence[str]] = ("demonstrations", "n_demonstrations", "use_actions", "alpha", "beta",
                                           "horizon", "subsample", "allow_other_env")

    def __init__(self, policy, env, demonstrations: Union[None, str, Path, Sequence] = None,
                 n_demonstrations: Optional[int] = None, use_actions: bool = True, alpha: float = 5.0,
                 beta: float = 5.0, horizon: Optional[int] = None, subsample: int = 1,
                 allow_other_env: bool = False, _init_setup_model: bool = True, **algo_kwargs):
        super().__init__(policy, env, _init_setup_model=False, **algo_kwargs)
        self.demonstrations = demonstrations
        self.n_demonstrations, self.use_actions, self.alpha, self.beta = n_demonstrations, use_actions, alpha, beta
        self.horizon, self.subsample, self.allow_other_env = horizon, subsample, allow_other_env
        self._check_settings()
        if _init_setup_model:
            self._setup_model()

    def _check_settings(self) -> None:
        """Check (and normalize) PWIL's own settings: at construction, and again for a loaded model."""
        self.n_demonstrations = None if self.n_demonstrations is None else positive_int(self.n_demonstrations,
                                                                                          "n_demonstrations")
        self.use_actions = bool(self.use_actions)
        self.alpha, self.beta = positive_float(self.alpha, "alpha"), positive_float(self.beta, "beta")
        self.horizon = None if self.horizon is None else positive_int(self.horizon, "horizon")
        self.subsample = positive_int(self.subsample, "subsample")
        self.allow_other_env = bool(self.allow_other_env)

    def _setup_model(self) -> None:
        super()._setup_model()
        self.reward_wrapper = None
        if self.env is not None:
            self._after_setup(self._setup_imitation(self.env))

    def _after_setup(self, trajectories: List) -> None:
        """What a learner does with the demonstrations once its reward is installed (SAC: its replay buffer)."""

    def _env_horizon(self, env: VecEnv) -> int:
        if self.horizon is not None:
            return self.horizon
        try:
            spec = env.get_attr("spec", indices=[0])[0]
        except (AttributeError, IndexError):
            spec = None
        steps = getattr(spec, "max_episode_steps", None)
        if not steps:
            raise SLILInputError("PWIL needs the episode length T: the env has no time limit, pass horizon=")
        return int(steps)

    def _setup_imitation(self, env: VecEnv) -> List:
        """Install the reward beneath VecNormalize (once); return the demonstrations it was built from."""
        trajectories = load_demonstrations(self.demonstrations, env_id_of(env), self.observation_space,
                                           self.action_space, self.n_demonstrations, self.allow_other_env)
        obs, acts = expert_pairs([t for t in trajectories])
        obs, acts = obs[::self.subsample], acts[::self.subsample]
        atoms = _features(obs, acts if self.use_actions else None, self.action_space)
        mean, std = atoms.mean(0), atoms.std(0)
        std = np.where(std > 1e-8, std, 1.0)  # a constant coordinate: nothing to scale
        horizon = self._env_horizon(env)
        inner = env
        while isinstance(inner, VecEnvWrapper):
            if isinstance(inner, VecPWILReward):
                self.reward_wrapper = inner
                return trajectories
            inner = inner.venv
        top, self.reward_wrapper = install_beneath_normalize(env, lambda raw: VecPWILReward(
            raw, (atoms - mean) / std, mean, std, horizon, self.use_actions, self.alpha, self.beta))
        self.env = top
        return trajectories

    def set_env(self, env, force_reset: bool = True) -> None:
        super().set_env(env, force_reset)
        self._setup_imitation(self.env)

    def _excluded_save_params(self) -> List[str]:
        return [*super()._excluded_save_params(), "demonstrations", "reward_wrapper"]


class PWILPPO(SafeSaveLoad, _PWILSetup, PPO):
    """PPO on PWIL's reward (``pwil_ppo``: our comparison setting, SLIL's PPO settings; not the paper's learner).
    Arguments: those of :class:`_PWILSetup`, then PPO's (``policy``: PPO's names and ``"MixtureMlpPolicy"``)."""

    policy_aliases: ClassVar[Dict[str, type]] = {**PPO.policy_aliases, "MixtureMlpPolicy": MixtureMlpPolicy}


class PWILSAC(SafeSaveLoad, _PWILSetup, SAC):
    """SAC on PWIL's reward (``pwil``: the stand-in for the paper's D4PG; Box actions only).

    As the paper's reference code does for D4PG, the replay buffer starts with ``expert_transitions`` expert
    transitions (its 50,000) at the reward's maximum α, so that the critic learns where the reward is before the
    agent ever visits it: PWIL's reward is near 0 away from the expert (α·exp(−β·T/√d·c) with the coupling cost c
    of a step), which an agent exploring from scratch rarely leaves.  The prefill cycles through the
    demonstrations' transitions in order; the reference code prefills from the subsampled demonstrations (whose
    "next state" is then 20 steps on), ours uses each transition's true next state.  A demonstration shorter
    than T ended by termination, so its last transition is stored as terminal; a full-length one was cut by the
    time limit and bootstraps.  The buffer is filled when the model is set up (and so again after ``load``; keep
    a run's own buffer with SB3's ``save_replay_buffer`` / ``load_replay_buffer``).

    :param expert_transitions: expert transitions put into the replay buffer at set-up (0: none).
    Other arguments: those of :class:`_PWILSetup`, then SAC's.
    """

    def __init__(self, policy, env, expert_transitions: int = 50_000, **kwargs):
        self.expert_transitions = expert_transitions
        super().__init__(policy, env, **kwargs)

    def _check_settings(self) -> None:
        super()._check_settings()
        self.expert_transitions = non_negative_int(self.expert_transitions, "expert_transitions")

    def _after_setup(self, trajectories: List) -> None:
        if self.expert_transitions == 0:
            return
        if self.expert_transitions > self.buffer_size:
            raise SLILInputError(f"expert_transitions={self.expert_transitions} does not fit the replay buffer "
                                 f"(buffer_size={self.buffer_size})")
        horizon = self._env_horizon(self.env)
        obs, next_obs, acts, dones = [], [], [], []
        for t in trajectories:
            obs.append(t.obs[:-1])
            next_obs.append(t.obs[1:])
            acts.append(t.acts)
            done = np.zeros(len(t.acts), dtype=bool)
            done[-1] = len(t.acts) < horizon
            dones.append(done)
        order = np.resize(np.arange(sum(len(a) for a in acts)), self.expert_transitions)  # cycles, in order
        obs, next_obs = np.concatenate(obs)[order], np.concatenate(next_obs)[order]
        acts, dones = self.policy.scale_action(np.concatenate(acts)[order]), np.concatenate(dones)[order]
        n = self.n_envs  # SB3's buffer takes one row per env at a time (a remainder below n_envs is left out)
        for start in range(0, len(order) - n + 1, n):
            rows = slice(start, start + n)
            self.replay_buffer.add(obs[rows], next_obs[rows], acts[rows], np.full(n, self.alpha, np.float32),
                                   dones[rows], [{} for _ in range(n)])


def sac_settings(env_id: Optional[str], hyperparams: Dict[str, Any]):
    """SAC kwargs from RL-Zoo's own sac.yml entry for the task's tuned key (as the experts take trpo.yml's),
    SB3's defaults where it has none; ``hyperparams`` on top."""
    from sb3_slil.common.zoo_config import zoo_config, zoo_hyperparams_file
    from sb3_slil.tasks import TASKS

    kwargs: Dict[str, Any] = {}
    n_envs, normalize = 1, None
    key = TASKS[env_id].zoo_hyperparams if env_id in TASKS else env_id
    if key is not None:
        try:
            config = zoo_config(zoo_hyperparams_file("sac"), key)
            kwargs, n_envs, normalize = dict(config.algo_kwargs), config.n_envs, config.normalize_kwargs
        except SLILInputError:
            pass
    kwargs.update(hyperparams)
    return kwargs, int(kwargs.pop("n_envs", n_envs)), normalize


def build_ppo(env, demonstrations=None, n_demonstrations=None, seed: int = 0, device="auto",
              **hyperparams) -> PWILPPO:
    """:class:`PWILPPO` with the task's slil.yml PPO settings, then ``hyperparams``."""
    kwargs, n_envs, normalize = ppo_settings(env_id_of(env), hyperparams)
    policy = kwargs.pop("policy", "MlpPolicy")
    return PWILPPO(policy, make_env(env, n_envs, normalize, seed), demonstrations=demonstrations,
                   n_demonstrations=n_demonstrations, seed=seed, device=device, **kwargs)


def build(env, demonstrations=None, n_demonstrations=None, seed: int = 0, device="auto", **hyperparams) -> PWILSAC:
    """:class:`PWILSAC` with RL-Zoo's SAC settings for the task, then ``hyperparams`` (Box actions only)."""
    kwargs, n_envs, normalize = sac_settings(env_id_of(env), hyperparams)
    policy = kwargs.pop("policy", "MlpPolicy")
    venv = make_env(env, n_envs, normalize, seed)
    if not isinstance(venv.action_space, spaces.Box):
        raise SLILInputError(f"pwil's SAC learner needs Box actions, the env has {venv.action_space}; "
                             f"use pwil_ppo")
    return PWILSAC(policy, venv, demonstrations=demonstrations, n_demonstrations=n_demonstrations, seed=seed,
                   device=device, **kwargs)


