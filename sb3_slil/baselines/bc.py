"""``bc``: behaviour cloning, ``imitation``'s BC with the protocol of the SLIL paper's comparison.

Paper: "SLIL: Stabilized Likelihood-based Imitation Learning" (ICLR 2022 submission on OpenReview), §5: BC is
trained on 70% of the expert pairs and the epoch with the lowest loss on the other 30% is kept.  BC itself:
Pomerleau, "ALVINN: An Autonomous Land Vehicle in a Neural Network" (NeurIPS 1988); the trainer is
``imitation.algorithms.bc.BC``.

Defaults.  The paper gives the split and the best-epoch rule, not the optimizer's numbers, so ``n_epochs=50``,
``batch_size=64`` and ``learning_rate=1e-3`` (Adam, ``imitation``'s optimizer) are ours, kept from this project's
first SLIL-against-BC result: the best validation epoch is kept, so epochs beyond the best cost time, not
overfitting; the policy network is SLIL's (``policy_kwargs``), so the two differ only in how they are trained.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Dict, Optional, Union

import numpy as np
import torch as th
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.utils import get_device
from stable_baselines3.common.vec_env import VecEnv

from sb3_slil.baselines.common import (
    imitation_logger,
    load_demonstrations,
    positive_float,
    positive_int,
    read_learner_of,
)
from sb3_slil.common.env_ids import env_id_of
from sb3_slil.common.errors import SLILInputError
from sb3_slil.common.learner_zip import save_learner
from sb3_slil.common.zoo_config import parse_policy_kwargs
from sb3_slil.slil.policies import MixtureMlpPolicy

#: the policies BC trains, by the name its zip records (SLIL's names for them)
POLICIES = {"MlpPolicy": ActorCriticPolicy, "MixtureMlpPolicy": MixtureMlpPolicy}


def _policy_name(policy) -> str:
    """The :data:`POLICIES` name of ``policy`` (a name or one of the classes)."""
    if isinstance(policy, str) and policy in POLICIES:
        return policy
    for name, cls in POLICIES.items():
        if policy is cls:
            return name
    raise SLILInputError(f"BC's policy must be one of {', '.join(POLICIES)} (or its class), got {policy!r:.80}")


def _env_spaces(env):
    if isinstance(env, VecEnv):
        return env.observation_space, env.action_space
    if isinstance(env, str):
        import gymnasium as gym

        made = gym.make(env)
        spaces = made.observation_space, made.action_space
        made.close()
        return spaces
    raise SLILInputError(f"env must be an env id or a VecEnv, got {type(env).__name__}")


class BCLearner:
    """``imitation`` BC on a 70/30 train/validation split of the expert pairs, keeping the best validation epoch.

    BC spends no env steps.  ``learn(total_timesteps)`` trains ``n_epochs`` epochs whatever ``total_timesteps``
    is (the rule chosen so that one budget can be handed to every method of a sweep: BC's budget is epochs, not
    env steps), and ``num_timesteps`` stays 0.  Each ``learn`` call trains ``n_epochs`` more epochs; the policy
    then holds the weights of the best validation epoch seen so far.

    :param env: an env id or a VecEnv (only its spaces and id are used; BC observes raw states, so
        :meth:`get_vec_normalize_env` is None).
    :param demonstrations: as :func:`sb3_slil.baselines.make_learner`; default the env's bundled ones.
    :param n_demonstrations: use only the first N trajectories.
    :param seed: seeds the split, the weights and the batches.
    :param device: SB3's device argument.
    :param n_epochs: epochs per ``learn`` call.
    :param batch_size: expert pairs per gradient step.
    :param learning_rate: Adam's learning rate (``imitation``'s default, 1e-3).
    :param train_fraction: share of the pairs trained on; the rest validate (the paper's 0.7).
    :param policy_kwargs: the policy network's arguments, a dict or RL-Zoo's string form
        (``"dict(net_arch=[64], activation_fn=nn.ReLU)"``, read without ``eval``); default SLIL's default network
        (SB3's ``ActorCriticPolicy`` defaults, which ``slil.yml`` leaves unchanged).
    :param policy: the policy class or its name: ``"MlpPolicy"`` (SB3's ``ActorCriticPolicy``, one Gaussian) or
        ``"MixtureMlpPolicy"`` (:class:`~sb3_slil.slil.mixture.MixtureMlpPolicy`, a mixture of Gaussians, e.g.
        with ``policy_kwargs=dict(n_components=4)``); its zip records the name.
    :param tensorboard_log: a folder for TensorBoard logs (``bc/`` beneath it), or None.
    :param verbose: 1 logs to stdout too.
    :param allow_other_env: accept demonstrations recorded on another env id.
    """

    method = "bc"

    def __init__(self, env: Union[str, VecEnv], demonstrations=None, n_demonstrations: Optional[int] = None,
                 seed: int = 0, device="auto", n_epochs: int = 50, batch_size: int = 64,
                 learning_rate: float = 1e-3, train_fraction: float = 0.7,
                 policy_kwargs: Optional[Dict[str, Any]] = None, tensorboard_log: Optional[str] = None,
                 verbose: int = 0, allow_other_env: bool = False, policy: Any = "MlpPolicy"):
        from imitation.algorithms import bc
        from imitation.data import rollout

        self.env_id = env_id_of(env)
        self.observation_space, self.action_space = _env_spaces(env)
        self.seed, self.device = int(seed), get_device(device)
        self.n_epochs, self.batch_size = positive_int(n_epochs, "n_epochs"), positive_int(batch_size, "batch_size")
        self.learning_rate = positive_float(learning_rate, "learning_rate")
        if isinstance(train_fraction, bool) or not isinstance(train_fraction, (int, float)) \
                or not 0 < train_fraction < 1:
            raise SLILInputError(f"train_fraction must be a number strictly between 0 and 1, got "
                                 f"{train_fraction!r}")
        self.train_fraction = float(train_fraction)
        if isinstance(policy_kwargs, str):  # as RL-Zoo files write it, and a hyperparameters entry hands it on
            policy_kwargs = parse_policy_kwargs(policy_kwargs, "policy_kwargs")
        self.policy_kwargs = dict(policy_kwargs or {})
        self.policy_name = _policy_name(policy)
        self.n_demonstrations, self.allow_other_env = n_demonstrations, bool(allow_other_env)
        self.tensorboard_log, self.verbose = tensorboard_log, int(verbose)
        trajectories = load_demonstrations(demonstrations, self.env_id, self.observation_space, self.action_space,
                                           n_demonstrations, allow_other_env)
        # The split, the weights and the batches all follow from the seed (this order of draws is the one
        # benchmarks/runner's first_result made its BC rows with).
        rng = np.random.default_rng(self.seed)
        transitions = rollout.flatten_trajectories(trajectories)
        order = rng.permutation(len(transitions))
        cut = int(self.train_fraction * len(order))
        if cut < 1 or cut == len(order):
            raise SLILInputError(f"demonstrations: {len(order)} expert pairs leave no pair to train or validate "
                                 f"on with train_fraction={self.train_fraction}")
        train, val = _subset(transitions, order[:cut]), _subset(transitions, order[cut:])
        # torch's global generator, not a forked one: imitation's data loader shuffles the batches with it
        th.manual_seed(self.seed)
        # the policy's learning-rate schedule is unused: imitation's BC builds its own Adam optimizer
        policy_class = POLICIES[self.policy_name]
        self.policy = policy_class(self.observation_space, self.action_space, lambda _: self.learning_rate,
                                   **self.policy_kwargs).to(self.device)
        self.logger = imitation_logger(tensorboard_log, verbose, "bc")
        self.trainer = bc.BC(observation_space=self.observation_space, action_space=self.action_space, rng=rng,
                             policy=self.policy, demonstrations=train, batch_size=self.batch_size,
                             optimizer_kwargs={"lr": self.learning_rate}, device=self.device,
                             custom_logger=self.logger)
        self._val_obs = th.as_tensor(np.array(val.obs, dtype=np.float32), device=self.device)
        self._val_acts = th.as_tensor(np.array(val.acts), device=self.device)
        self.n_train_pairs, self.n_val_pairs = len(train), len(val)
        self.best_val_loss, self.best_epoch, self.epochs_trained = float("inf"), -1, 0
        self._best_state: Optional[Dict[str, th.Tensor]] = None
        self.num_timesteps = 0

    def validation_loss(self) -> float:
        """``imitation``'s BC loss (NLL, entropy and L2 terms) on the held-out 30%."""
        self.policy.set_training_mode(False)
        with th.no_grad():
            return float(self.trainer.loss_calculator(self.policy, self._val_obs, self._val_acts).loss)

    def learn(self, total_timesteps: int = 0, callback: Optional[Callable[[], Any]] = None,
              progress_bar: bool = False) -> "BCLearner":
        """Train ``n_epochs`` epochs (``total_timesteps`` is ignored: see the class docstring), then keep the
        weights of the best validation epoch.

        :param callback: called with no argument after every epoch (``imitation``'s ``on_epoch_end``).
        """
        if callback is not None and not callable(callback):
            raise SLILInputError(f"BC's callback must be a function of no argument, got {type(callback).__name__}")

        def on_epoch_end():
            self.epochs_trained += 1
            loss = self.validation_loss()
            self.policy.set_training_mode(True)
            if loss < self.best_val_loss:
                self.best_val_loss, self.best_epoch = loss, self.epochs_trained
                self._best_state = {k: v.detach().clone() for k, v in self.policy.state_dict().items()}
            self.logger.record("bc/val_loss", loss)
            self.logger.record("bc/best_val_loss", self.best_val_loss)
            self.logger.record("bc/best_epoch", self.best_epoch)
            self.logger.dump(self.epochs_trained)
            if callback is not None:
                callback()

        self.trainer.train(n_epochs=self.n_epochs, on_epoch_end=on_epoch_end, progress_bar=progress_bar,
                           log_interval=500)
        if self._best_state is not None:
            self.policy.load_state_dict(self._best_state)
        return self

    def predict(self, observation, state=None, episode_start=None, deterministic: bool = False):
        return self.policy.predict(observation, state, episode_start, deterministic)

    def get_vec_normalize_env(self):
        return None  # BC's policy reads raw states

    def _data(self) -> Dict[str, Any]:
        return {"method": self.method, "env_id": self.env_id, "seed": self.seed, "n_epochs": self.n_epochs,
                "batch_size": self.batch_size, "learning_rate": self.learning_rate,
                "train_fraction": self.train_fraction, "policy_kwargs": self.policy_kwargs,
                "policy": self.policy_name,
                "n_demonstrations": self.n_demonstrations, "best_val_loss": self.best_val_loss,
                "best_epoch": self.best_epoch, "epochs_trained": self.epochs_trained,
                "observation_space": self.observation_space, "action_space": self.action_space}

    def save(self, path: Union[str, Path]) -> None:
        """A learner zip (:mod:`sb3_slil.common.learner_zip`, atomically): the settings as JSON, the policy and
        BC's optimizer as tensors."""
        save_learner(path, self.method, self._data(), {"policy": self.policy.state_dict(),
                                          "optimizer": self.trainer.optimizer.state_dict()})

    @classmethod
    def load(cls, path: Union[str, Path], env=None, device="auto", demonstrations=None, safe: bool = True,
             **kwargs) -> "BCLearner":
        """Rebuild from ``save``'s zip: the env (default the recorded id) and demonstrations (default its bundled
        ones, the same split from the same seed) as at construction, then the saved weights.

        :param safe: unpickle nothing (the default).  WARNING: ``False`` also reads zips of the pickled format
            older sb3_slil versions wrote, which runs whatever code a tampered file carries."""
        data, params, env = read_learner_of(cls.method, path, device, env, safe)
        settings = {k: data[k] for k in ("seed", "n_epochs", "batch_size", "learning_rate", "train_fraction",
                                          "policy_kwargs", "n_demonstrations")}
        settings["policy"] = data.get("policy", "MlpPolicy")  # absent from zips saved before it
        learner = cls(env, demonstrations=demonstrations, device=device, **{**settings, **kwargs})
        learner.policy.load_state_dict(params["policy"])
        learner.trainer.optimizer.load_state_dict(params["optimizer"])
        learner.best_val_loss, learner.best_epoch = data["best_val_loss"], data["best_epoch"]
        learner.epochs_trained = data["epochs_trained"]
        return learner


def _subset(transitions, index: np.ndarray):
    """Rows ``index`` of imitation ``Transitions`` (which index by int or slice only)."""
    from imitation.data import types

    return types.Transitions(obs=transitions.obs[index], acts=transitions.acts[index],
                             infos=transitions.infos[index], next_obs=transitions.next_obs[index],
                             dones=transitions.dones[index])



def build(env, demonstrations=None, n_demonstrations=None, seed: int = 0, device="auto", **hyperparams):
    """A :class:`BCLearner` (``hyperparams``: its keyword arguments)."""
    return BCLearner(env, demonstrations=demonstrations, n_demonstrations=n_demonstrations, seed=seed,
                     device=device, **hyperparams)
