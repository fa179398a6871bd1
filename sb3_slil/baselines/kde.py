"""``kde``: SLIL with its DCNF replaced by a kernel density estimate of the expert's states (the density-model
ablation of "SLIL: Stabilized Likelihood-based Imitation Learning", ICLR 2022 submission on OpenReview).

The density is ``imitation``'s (``imitation.algorithms.density.DensityAlgorithm`` with
``DensityType.STATE_DENSITY``, a stationary Gaussian kernel on standardized states), the rest is SLIL's: the same
reward transform (:mod:`sb3_slil.rewards`, calibrated on the expert's own states), the same BC term and λ gate.
A gain of SLIL over this learner is then the DCNF's.  The KDE is fitted on the demonstrations at set-up (a
KDE has no randomness), so it stays out of saved models and is refitted on load; the fit and its calibration take
seconds (Walker2d-v4's 23k bundled states: about 10 s on a busy 2-core machine, mostly scoring the 5,000
calibration states).

``bandwidth=0.5`` in standardized units is ``imitation``'s default (its docs suggest 0.1-1 for standardized
inputs); it is not tuned here.  The calibration's expert log-densities are in-sample (each expert state lies on
its own kernel), as the DCNF's calibration on its training states is.  The KDE is scikit-learn's and scores on
the CPU whatever ``device`` the policy uses.
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np

from sb3_slil.baselines.common import make_env, positive_float, ppo_settings
from sb3_slil.common.env_ids import env_id_of
from sb3_slil.common.errors import SLILInputError
from sb3_slil.slil import SLIL


class KDEStateDensity:
    """``imitation``'s KDE state density, with the interface SLIL's reward reads from a flow
    (:class:`sb3_slil.rewards.StateDensity`): ``dim``, ``log_prob(states)`` (batched, nats, in raw state
    coordinates), ``calibration`` and ``env_id``.  It is not a flow: no ``fit``, ``sample``, ``encode`` or
    ``save``.

    :param states: expert states, shape (n, dim).
    :param observation_space: the env's observation space (``imitation`` flattens states through it).
    :param action_space: the env's action space (``imitation`` checks the demonstrations against it).
    :param env_id: the task the states come from (checked against the env's like a flow's).
    :param bandwidth: the Gaussian kernel's bandwidth in standardized units.
    :param seed: seeds ``imitation``'s generator (unused by a stationary state density, required by its API).
    """

    def __init__(self, states: np.ndarray, observation_space, action_space, env_id: Optional[str] = None,
                 bandwidth: float = 0.5, seed: int = 0):
        from imitation.algorithms.density import DensityAlgorithm, DensityType
        from imitation.data import types
        from stable_baselines3.common.vec_env import DummyVecEnv

        states = np.asarray(states, dtype=np.float32)
        if states.ndim != 2 or len(states) < 2:
            raise SLILInputError(f"KDE states have shape {states.shape}, expected (n >= 2, dim)")
        self.dim, self.env_id = int(states.shape[1]), env_id
        self.bandwidth = positive_float(bandwidth, "bandwidth")
        self.variant = "kde"
        # DensityAlgorithm wants a VecEnv for its spaces only (it trains no policy here): a stand-in with them
        venv = DummyVecEnv([lambda: _SpacesOnly(observation_space, action_space)])
        # a state density reads no action; imitation's demonstration check wants some of the space's shape
        dummy_acts = np.zeros((len(states), *(action_space.shape or ())), dtype=action_space.dtype)
        demonstrations = types.TransitionsMinimal(obs=states, acts=dummy_acts,
                                                  infos=np.array([{}] * len(states)))
        self.density = DensityAlgorithm(demonstrations=demonstrations, venv=venv, rng=np.random.default_rng(seed),
                                        density_type=DensityType.STATE_DENSITY, kernel="gaussian",
                                        kernel_bandwidth=self.bandwidth, is_stationary=True,
                                        standardise_inputs=True, allow_variable_horizon=True)
        self.density.train()
        venv.close()
        self.calibrate(states)

    def log_prob(self, states, batch_size: int = 8192):
        """log P_E(s) in nats: the KDE's log-density of the standardized states minus log|standardization|, so
        the numbers are comparable with a flow's.  Batched through the fitted scaler and ``KernelDensity`` that
        ``imitation`` built (its own ``__call__`` scores one state at a time)."""
        states = np.asarray(states, dtype=np.float32)
        if states.ndim == 1:
            states = states[None]
        if states.ndim != 2 or states.shape[1] != self.dim:
            raise SLILInputError(f"states have shape {states.shape}, this density expects (n, {self.dim})")
        scaler, model = self.density._scaler, self.density._density_models[None]
        log_det = float(np.log(scaler.scale_).sum())
        out = [model.score_samples(scaler.transform(chunk)) - log_det
               for chunk in np.array_split(states, max(1, -(-len(states) // batch_size)))] if len(states) else []
        result = np.concatenate(out) if out else np.zeros(0)
        return np.where(np.isfinite(result), result, -np.inf)

    def calibrate(self, expert_states, low_quantile: float = 0.05, max_states: int = 5_000) -> dict:
        """As ``DCNF.calibrate``: the ``low_quantile`` and median of the expert states' log-density (on at most
        ``max_states`` of them: a KDE's cost grows with the states it holds times the states it scores)."""
        states = np.asarray(expert_states, dtype=np.float32)
        if len(states) > max_states:
            states = states[np.random.default_rng(0).permutation(len(states))[:max_states]]
        scores = self.log_prob(states)
        scores = scores[np.isfinite(scores)]
        if len(scores) == 0:
            raise SLILInputError("calibration states all have non-finite log-density")
        self.calibration = {"low_quantile": low_quantile, "log_prob_low": float(np.quantile(scores, low_quantile)),
                            "log_prob_median": float(np.quantile(scores, 0.5)), "n_states": int(len(scores))}
        return self.calibration

    def __repr__(self) -> str:
        return f"KDEStateDensity(dim={self.dim}, bandwidth={self.bandwidth}, env_id={self.env_id!r})"


class _SpacesOnly(gym.Env):
    """The smallest gymnasium env with given spaces (never stepped)."""

    def __init__(self, observation_space, action_space):
        self.observation_space, self.action_space = observation_space, action_space

    def reset(self, *, seed=None, options=None):
        return self.observation_space.sample(), {}

    def step(self, action):
        raise RuntimeError("not an env to step")


class KDESLIL(SLIL):
    """SLIL whose density reward comes from :class:`KDEStateDensity` fitted on its demonstrations.

    :param kde_bandwidth: the KDE's bandwidth in standardized units (``imitation``'s default 0.5).
    :param slil_kwargs: SLIL's arguments (``flow`` excepted: the density is always the KDE of the demonstrations).
    """

    def __init__(self, policy, env, kde_bandwidth: float = 0.5, _init_setup_model: bool = True, **slil_kwargs):
        if slil_kwargs.get("flow") is not None:
            raise SLILInputError("kde fits its own density on the demonstrations: flow= is not taken")
        self.kde_bandwidth = kde_bandwidth
        super().__init__(policy, env, _init_setup_model=_init_setup_model, **slil_kwargs)

    def _check_settings(self) -> None:
        super()._check_settings()
        self.kde_bandwidth = positive_float(self.kde_bandwidth, "kde_bandwidth")

    def _install_reward(self, env, flow: Any) -> None:
        # SLIL calls this after loading and checking the demonstrations (self._expert_obs), with flow = the env id
        if not isinstance(flow, KDEStateDensity) and not _has_reward_wrapper(env):  # (set_env keeps the one there)
            flow = KDEStateDensity(self._expert_obs, self.observation_space, self.action_space, env_id_of(env),
                                   self.kde_bandwidth, seed=0)
        super()._install_reward(env, flow)


def _has_reward_wrapper(env) -> bool:
    from stable_baselines3.common.vec_env import VecEnvWrapper

    from sb3_slil.wrappers import VecDCNFRewardWrapper

    while isinstance(env, VecEnvWrapper):
        if isinstance(env, VecDCNFRewardWrapper):
            return True
        env = env.venv
    return False



def build(env, demonstrations=None, n_demonstrations=None, seed: int = 0, device="auto", **hyperparams) -> KDESLIL:
    """A :class:`KDESLIL` with the task's ``slil.yml`` entry, then ``hyperparams`` (SLIL's, PPO's,
    ``kde_bandwidth``, ``n_envs``, ``normalize``)."""
    kwargs, n_envs, normalize = ppo_settings(env_id_of(env), hyperparams, keep_slil_keys=True)
    policy = kwargs.pop("policy", "MlpPolicy")
    return KDESLIL(policy, make_env(env, n_envs, normalize, seed), demonstrations=demonstrations,
                   n_demonstrations=n_demonstrations, seed=seed, device=device, **kwargs)
