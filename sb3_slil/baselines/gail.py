"""``gail``: Generative Adversarial Imitation Learning, ``imitation``'s GAIL with an SB3 PPO generator.

Paper: Ho and Ermon, "Generative Adversarial Imitation Learning" (NeurIPS 2016).  The trainer is
``imitation.algorithms.adversarial.gail.GAIL``; the discriminator is ``BasicRewardNet`` with ``RunningNorm`` on its
inputs.  The generator is PPO with SLIL's PPO settings for the task (``slil.yml`` without SLIL's own keys,
VecNormalize included), so GAIL and SLIL differ in the imitation signal only.

The discriminator must compare like with like: the demonstrations hold raw states, so the reward wrapper (and the
buffer that feeds the discriminator the generator's transitions) sits *beneath* the generator's VecNormalize;
the policy sees normalized states, the discriminator raw ones.

Defaults, and where they come from: ``n_disc_updates_per_round=8`` (``imitation``'s GAIL example and its tuned
Hopper setting); ``demo_batch_size=512`` (``imitation``'s tuned Walker2d setting; with slil.yml's 512-step
rollouts on MuJoCo, one round's generator samples); ``gen_replay_buffer_capacity=None`` (``imitation``'s default:
one round of generator samples, as its tuned MuJoCo settings have it); ``gen_train_timesteps=None``
(``imitation``'s default: one generator rollout a round, here slil.yml's 512 steps; its tuned MuJoCo settings
have 4,096-16,384-step rollouts, so they update the discriminator 8-32 times less often per env step, which
``gen_train_timesteps`` reproduces without changing PPO's own rollout); ``disc_lr=1e-3`` (``imitation``'s default
Adam learning rate, which its tuned settings keep); ``disc_grad_penalty=0`` (none: ``imitation``'s GAIL
itself; a positive coefficient trains :class:`sb3_slil.baselines.gail_penalty.PenalizedGAIL`).
Variable-horizon tasks (Hopper, Walker2d, Ant, Humanoid) need ``allow_variable_horizon=True``, always set here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Dict, Optional, Union

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecEnv

from sb3_slil.baselines.common import (
    find_normalize,
    imitation_logger,
    load_demonstrations,
    make_env,
    non_negative_float,
    positive_float,
    positive_int,
    ppo_settings,
    read_learner_of,
)
from sb3_slil.common.env_ids import env_id_of
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.learner_zip import save_learner


class GAILLearner:
    """``imitation`` GAIL whose generator is SB3 PPO with the task's ``slil.yml`` PPO settings.

    :param env: an env id (VecEnv built as ``slil.yml`` says) or a VecEnv; a VecNormalize in it stays above the
        discriminator's view (it sees raw states).
    :param demonstrations: as :func:`sb3_slil.baselines.make_learner`; default the env's bundled ones.
    :param n_demonstrations: use only the first N trajectories.
    :param seed: seeds PPO, the discriminator's weights and the expert batches.
    :param device: SB3's device argument (generator and discriminator).
    :param demo_batch_size: expert (and as many generator) transitions per discriminator update.
    :param n_disc_updates_per_round: discriminator updates after each generator rollout.
    :param gen_replay_buffer_capacity: generator transitions kept for the discriminator (None: one round's).
    :param gen_train_timesteps: generator env steps a round (PPO iterations on a fixed discriminator) before
        the round's discriminator updates; None: one PPO rollout (``n_steps × n_envs``).
    :param disc_lr: the discriminator's Adam learning rate.
    :param disc_grad_penalty: the coefficient of a gradient penalty on the discriminator's logit
        (:mod:`sb3_slil.baselines.gail_penalty`; 10 is WGAN-GP's and DAC's); 0, the default, adds none.
    :param tensorboard_log: a folder for TensorBoard logs (``gail/`` beneath it), or None.
    :param verbose: 1 logs to stdout too.
    :param allow_other_env: accept demonstrations recorded on another env id.
    :param ppo_kwargs: the generator's PPO arguments (over ``slil.yml``'s), ``n_envs`` and ``normalize`` too;
        ``policy`` is one of PPO's names or ``"MixtureMlpPolicy"``.
    """

    method = "gail"

    def __init__(self, env: Union[str, VecEnv], demonstrations=None, n_demonstrations: Optional[int] = None,
                 seed: int = 0, device="auto", demo_batch_size: int = 512, n_disc_updates_per_round: int = 8,
                 gen_replay_buffer_capacity: Optional[int] = None, gen_train_timesteps: Optional[int] = None,
                 disc_lr: float = 1e-3, disc_grad_penalty: float = 0.0,
                 tensorboard_log: Optional[str] = None, verbose: int = 0, allow_other_env: bool = False,
                 **ppo_kwargs):
        from imitation.algorithms.adversarial.gail import GAIL
        from imitation.rewards.reward_nets import BasicRewardNet
        from imitation.util.networks import RunningNorm
        from stable_baselines3 import PPO

        self.env_id = env_id_of(env)
        self.seed, self.n_demonstrations = int(seed), n_demonstrations
        self.demo_batch_size = positive_int(demo_batch_size, "demo_batch_size")
        self.n_disc_updates_per_round = positive_int(n_disc_updates_per_round, "n_disc_updates_per_round")
        self.gen_replay_buffer_capacity = None if gen_replay_buffer_capacity is None else positive_int(
            gen_replay_buffer_capacity, "gen_replay_buffer_capacity")
        self.gen_train_timesteps = None if gen_train_timesteps is None else positive_int(
            gen_train_timesteps, "gen_train_timesteps")
        self.disc_lr = positive_float(disc_lr, "disc_lr")
        self.disc_grad_penalty = non_negative_float(disc_grad_penalty, "disc_grad_penalty")
        self.ppo_kwargs = dict(ppo_kwargs)
        self.tensorboard_log, self.verbose, self.allow_other_env = tensorboard_log, int(verbose), allow_other_env
        kwargs, n_envs, normalize = ppo_settings(self.env_id, self.ppo_kwargs)
        policy = kwargs.pop("policy", "MlpPolicy")
        venv = make_env(env, n_envs, normalize, self.seed)
        trajectories = load_demonstrations(demonstrations, self.env_id, venv.observation_space,
                                           venv.action_space, n_demonstrations, allow_other_env)
        n_pairs = sum(len(t.acts) for t in trajectories)
        if self.demo_batch_size > n_pairs:
            raise SLILInputError(f"demo_batch_size={self.demo_batch_size}, but the demonstrations hold only "
                                 f"{n_pairs} expert transitions")
        if policy == "MixtureMlpPolicy":  # ours, not one of SB3 PPO's policy names
            from sb3_slil.slil.policies import MixtureMlpPolicy

            policy = MixtureMlpPolicy
        self.gen_algo = PPO(policy, venv, seed=self.seed, device=device, verbose=0, **kwargs)
        self.normalizer, raw = find_normalize(venv)
        # seeded by PPO's set_random_seed just above, like the generator's weights
        self.reward_net = BasicRewardNet(raw.observation_space, raw.action_space,
                                         normalize_input_layer=RunningNorm)
        self.logger = imitation_logger(tensorboard_log, verbose, "gail")
        trainer_kwargs: Dict[str, Any] = {}
        if self.disc_grad_penalty > 0:  # without one, imitation's GAIL itself, so the default trains as it did
            from sb3_slil.baselines.gail_penalty import PenalizedGAIL as GAIL

            trainer_kwargs["disc_grad_penalty"] = self.disc_grad_penalty
        self.trainer = GAIL(demonstrations=trajectories, demo_batch_size=self.demo_batch_size, venv=raw,
                            gen_algo=self.gen_algo, reward_net=self.reward_net,
                            n_disc_updates_per_round=self.n_disc_updates_per_round,
                            gen_replay_buffer_capacity=self.gen_replay_buffer_capacity,
                            gen_train_timesteps=self.gen_train_timesteps,
                            disc_opt_kwargs={"lr": self.disc_lr}, allow_variable_horizon=True,
                            custom_logger=self.logger, **trainer_kwargs)
        if self.normalizer is not None:
            # GAIL wrapped the raw envs (buffer for the discriminator, then its reward); the policy's
            # normalization goes back on top of that, so the discriminator and the demonstrations stay raw
            self.normalizer.venv = self.trainer.venv_wrapped
            self.trainer.venv_train = venv
            self.gen_algo.set_env(venv)
        self.env = venv

    @property
    def policy(self):
        return self.gen_algo.policy

    @property
    def num_timesteps(self) -> int:
        return self.gen_algo.num_timesteps

    def learn(self, total_timesteps: int, callback: Union[None, BaseCallback, Callable[[int], Any]] = None,
              progress_bar: bool = False) -> "GAILLearner":
        """Rounds of ``gen_train_timesteps`` generator env steps (default one rollout, ``n_steps × n_envs``; PPO
        on the discriminator's reward) and ``n_disc_updates_per_round`` discriminator updates, until at least
        ``total_timesteps`` env steps have passed (as SB3's ``learn``: the last round completes, so it may
        overshoot by less than a round).

        :param callback: an SB3 callback (run inside the generator's PPO), or a function of the round number
            called after each round (``imitation``'s convention).
        :param progress_bar: a progress bar over the rounds.
        """
        from imitation.util import networks
        from tqdm.auto import tqdm

        per_round = self.trainer.gen_train_timesteps
        # SB3's rule: train until at least total_timesteps (the last rollout completes), so chunks of N steps
        # end at or just past N and never leave a one-round remainder behind
        n_rounds = max(1, -(-int(total_timesteps) // per_round))
        sb3_callback = callback if isinstance(callback, BaseCallback) else None
        if callback is not None and sb3_callback is None and not callable(callback):
            raise SLILInputError(f"callback must be an SB3 callback or a function of the round number, got "
                                 f"{type(callback).__name__}")
        original = self.trainer.gen_callback
        if sb3_callback is not None:
            self.trainer.gen_callback = CallbackList([c for c in (original, sb3_callback) if c is not None])
        try:
            # imitation's GAIL.train, with a progress bar only when asked and at least one round
            for r in tqdm(range(n_rounds), desc="GAIL rounds", disable=not progress_bar):
                self.trainer.train_gen(per_round)
                for _ in range(self.n_disc_updates_per_round):
                    with networks.training(self.trainer.reward_train):
                        self.trainer.train_disc()
                if callback is not None and sb3_callback is None:
                    callback(r)
                self.logger.dump(self.gen_algo.num_timesteps)
        finally:
            self.trainer.gen_callback = original
        return self

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        """SB3's ``predict`` of the generator (observations as the policy sees them: normalized by
        :meth:`get_vec_normalize_env` when there is one, as for any SB3 model)."""
        return self.gen_algo.predict(observation, state, episode_start, deterministic)

    def get_vec_normalize_env(self):
        return self.gen_algo.get_vec_normalize_env()

    def save(self, path: Union[str, Path]) -> None:
        """A learner zip (:mod:`sb3_slil.common.learner_zip`, atomically): settings and VecNormalize statistics
        (observations' and returns') as JSON; generator, its optimizer, discriminator (with its input
        statistics) and its optimizer as tensors."""
        data: Dict[str, Any] = {
            "method": self.method, "env_id": self.env_id, "seed": self.seed,
            "n_demonstrations": self.n_demonstrations, "demo_batch_size": self.demo_batch_size,
            "n_disc_updates_per_round": self.n_disc_updates_per_round,
            "gen_replay_buffer_capacity": self.gen_replay_buffer_capacity, "disc_lr": self.disc_lr,
            "gen_train_timesteps": self.gen_train_timesteps, "disc_grad_penalty": self.disc_grad_penalty,
            "ppo_kwargs": self.ppo_kwargs, "num_timesteps": self.gen_algo.num_timesteps,
            "observation_space": self.gen_algo.observation_space, "action_space": self.gen_algo.action_space,
        }
        if self.normalizer is not None:
            # both statistics: with norm_reward, ret_rms is what scales the reward the generator trains on
            for name in ("obs_rms", "ret_rms"):
                rms = getattr(self.normalizer, name)
                data[name] = {"mean": np.asarray(rms.mean).tolist(), "var": np.asarray(rms.var).tolist(),
                              "count": float(rms.count)}
        params = {"policy": self.gen_algo.policy.state_dict(),
                  "policy.optimizer": self.gen_algo.policy.optimizer.state_dict(),
                  "reward_net": self.reward_net.state_dict(),
                  "disc_optimizer": self.trainer._disc_opt.state_dict()}
        save_learner(path, self.method, data, params)

    @classmethod
    def load(cls, path: Union[str, Path], env=None, device="auto", demonstrations=None, safe: bool = True,
             **kwargs) -> "GAILLearner":
        """Rebuild from ``save``'s zip (env default: the recorded id; demonstrations default: its bundled ones),
        then restore the weights, optimizers and VecNormalize statistics.

        :param safe: unpickle nothing (the default).  WARNING: ``False`` also reads zips of the pickled format
            older sb3_slil versions wrote, which runs whatever code a tampered file carries."""
        data, params, env = read_learner_of(cls.method, path, device, env, safe)
        settings = {k: data[k] for k in ("seed", "n_demonstrations", "demo_batch_size", "n_disc_updates_per_round",
                                          "gen_replay_buffer_capacity", "disc_lr")}
        settings["gen_train_timesteps"] = data.get("gen_train_timesteps")  # absent from zips saved before it
        settings["disc_grad_penalty"] = data.get("disc_grad_penalty", 0.0)  # as gen_train_timesteps
        learner = cls(env, demonstrations=demonstrations, device=device, **{**settings, **data["ppo_kwargs"],
                                                                           **kwargs})
        learner.gen_algo.policy.load_state_dict(params["policy"])
        learner.gen_algo.policy.optimizer.load_state_dict(params["policy.optimizer"])
        learner.reward_net.load_state_dict(params["reward_net"])
        learner.trainer._disc_opt.load_state_dict(params["disc_optimizer"])
        learner.gen_algo.num_timesteps = data["num_timesteps"]
        for name in ("obs_rms", "ret_rms"):  # ret_rms: absent from zips saved before it was kept
            if learner.normalizer is not None and name in data:
                rms = getattr(learner.normalizer, name)
                rms.mean = np.asarray(data[name]["mean"], dtype=np.float64)
                rms.var = np.asarray(data[name]["var"], dtype=np.float64)
                rms.count = data[name]["count"]
        return learner



def build(env, demonstrations=None, n_demonstrations=None, seed: int = 0, device="auto", **hyperparams):
    """A :class:`GAILLearner` (``hyperparams``: its keyword arguments and the generator's PPO ones)."""
    return GAILLearner(env, demonstrations=demonstrations, n_demonstrations=n_demonstrations, seed=seed,
                       device=device, **hyperparams)


__all__ = ["GAILLearner", "build"]
