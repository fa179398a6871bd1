"""What every baseline needs before its own algorithm starts: the env, the demonstrations and the task's PPO
settings, read and checked the same way for every method, so a comparison differs only in the method.
"""

from __future__ import annotations

import inspect
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize

from sb3_slil.common.env_ids import env_id_of
from sb3_slil.common.errors import SLILInputError

DemonstrationsLike = Union[None, str, Path, Sequence]


def positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise SLILInputError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def non_negative_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise SLILInputError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


#: seeds reach ``np.random.seed`` (SB3's ``set_random_seed``), which takes integers in [0, 2**32)
MAX_SEED = 2 ** 32


def check_seed(value: Any, name: str = "seed") -> Optional[int]:
    """A seed as SB3 takes it: an integer in [0, 2**32), or None (unseeded)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value < MAX_SEED:
        raise SLILInputError(f"{name} must be an integer in [0, 2**32) or None, got {value!r}")
    return int(value)


def positive_float(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not 0 < value < float("inf"):
        raise SLILInputError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def slil_only_keys() -> List[str]:
    """SLIL's constructor arguments that PPO does not take (a PPO-based baseline drops them from slil.yml)."""
    from stable_baselines3 import PPO

    from sb3_slil.slil import SLIL

    ppo = set(inspect.signature(PPO.__init__).parameters)
    return sorted(set(inspect.signature(SLIL.__init__).parameters) - ppo - {"ppo_kwargs"})


def task_config(env_id: Optional[str]):
    """The task's entry in slil.yml (the PPO settings every PPO-based method shares); for an env without one (any
    env but the paper's tasks, or one without an id) slil.yml's ``default`` entry."""
    from sb3_slil.common.zoo_config import slil_config

    return slil_config(env_id)


def ppo_settings(env_id: Optional[str], hyperparams: Dict[str, Any],
                 keep_slil_keys: bool = False) -> Tuple[Dict[str, Any], int, Any]:
    """(algorithm kwargs, n_envs, VecNormalize kwargs or None) for a PPO-based method on ``env_id``: the task's
    slil.yml entry (without SLIL's own keys unless ``keep_slil_keys``), then ``hyperparams`` (``n_envs`` and
    ``normalize`` among them) on top.  A ``policy_kwargs`` string is read as RL-Zoo reads its files'
    (``"dict(net_arch=[64, 64], activation_fn=nn.ReLU)"``, without ``eval``), so a sweep's JSON overrides can
    name an activation."""
    from sb3_slil.common.zoo_config import parse_policy_kwargs, vecnormalize_kwargs

    config = task_config(env_id)
    dropped = set() if keep_slil_keys else set(slil_only_keys())
    kwargs = {k: v for k, v in (config.algo_kwargs if config else {}).items() if k not in dropped}
    kwargs.update(hyperparams)
    if isinstance(kwargs.get("policy_kwargs"), str):
        kwargs["policy_kwargs"] = parse_policy_kwargs(kwargs["policy_kwargs"], "policy_kwargs")
    n_envs = positive_int(kwargs.pop("n_envs", config.n_envs if config else 1), "n_envs")
    normalize = config.normalize_kwargs if config else None
    if "normalize" in kwargs:
        normalize = vecnormalize_kwargs(kwargs.pop("normalize"), "normalize")
    if normalize is not None and "gamma" in kwargs:
        normalize = {**normalize, "gamma": kwargs["gamma"]}  # as RL-Zoo: VecNormalize discounts like the algorithm
    return kwargs, n_envs, normalize


def make_env(env: Union[str, VecEnv], n_envs: int, normalize: Optional[Dict[str, Any]], seed: int) -> VecEnv:
    """A VecEnv from an env id (``n_envs`` copies seeded from ``seed``, VecNormalize on top as RL-Zoo puts it), or
    the caller's own VecEnv unchanged."""
    from sb3_slil.common.spaces import check_state_space

    if isinstance(env, VecEnv):
        check_state_space(env.observation_space, env_id_of(env) or "the env")
        return env
    if not isinstance(env, str):
        raise SLILInputError(f"env must be an env id or a VecEnv, got {type(env).__name__}")
    from stable_baselines3.common.env_util import make_vec_env

    venv = make_vec_env(env, n_envs=n_envs, seed=seed)
    check_state_space(venv.observation_space, env)
    return VecNormalize(venv, **normalize) if normalize is not None else venv


def find_normalize(venv: VecEnv) -> Tuple[Optional[VecNormalize], VecEnv]:
    """(the innermost VecNormalize of the stack or None, what it wraps or the whole stack): a wrapper that must see
    raw states goes beneath it."""
    holder: Optional[VecNormalize] = None
    inner: VecEnv = venv
    while isinstance(inner, VecEnvWrapper):
        if isinstance(inner, VecNormalize):
            holder = inner
        inner = inner.venv
    return holder, (holder.venv if holder is not None else venv)


def install_beneath_normalize(venv: VecEnv, make_wrapper: Callable[[VecEnv], VecEnv]) -> Tuple[VecEnv, VecEnv]:
    """Put ``make_wrapper(raw)`` beneath the stack's VecNormalize (on top when there is none), as RL-Zoo applies
    VecNormalize after the env wrappers; returns (the stack's top, the new wrapper)."""
    holder, inner = find_normalize(venv)
    wrapper = make_wrapper(inner)
    if holder is None:
        return wrapper, wrapper
    holder.venv = wrapper
    return venv, wrapper


def load_demonstrations(demonstrations: DemonstrationsLike, env_id: Optional[str], observation_space,
                        action_space, n_demonstrations: Optional[int] = None,
                        allow_other_env: bool = False) -> List:
    """Expert trajectories from a list, a demonstration ``.npz``, a folder written by
    ``imitation.data.serialize.save`` or a paper task's id (default: ``env_id``'s bundled ones), checked against
    the env's spaces (flat Box observations only) and, where they record one, its id
    (:func:`sb3_slil.experts.demonstrations.resolve_demonstrations`).

    :raises SLILInputError: one line naming the source and the shape or env id at fault.
    """
    from sb3_slil.common.spaces import check_state_space
    from sb3_slil.experts.demonstrations import resolve_demonstrations

    if observation_space is not None:
        check_state_space(observation_space, env_id or "the env")
    return resolve_demonstrations(demonstrations, env_id, observation_space, action_space, n_demonstrations,
                                  allow_other_env)


def imitation_logger(tensorboard_log: Optional[Union[str, Path]], verbose: int, name: str):
    """``imitation``'s logger (an SB3 ``Logger`` that also averages over sub-steps): TensorBoard under
    ``tensorboard_log/name`` when given, stdout when ``verbose``; a temporary folder otherwise, because GAIL's
    per-round averaging writes beneath the logger's folder."""
    from imitation.util import logger as imit_logger

    formats = (["stdout"] if verbose else []) + (["tensorboard"] if tensorboard_log is not None else [])
    folder = None if tensorboard_log is None else Path(tensorboard_log) / name
    return imit_logger.configure(folder, formats)


def read_learner_of(method: str, path: Union[str, Path], device, env=None, safe: bool = True):
    """(data, params, env) of a ``method`` learner's zip (:mod:`sb3_slil.common.learner_zip`, unpickling nothing
    unless ``safe=False``): refuses another method's zip, and ``env`` defaults to the env id the learner
    recorded."""
    from sb3_slil.common.learner_zip import read_learner

    data, params = read_learner(path, device, safe=safe)
    if data["method"] != method:
        raise SLILInputError(f"{path}: a {data['method']!r} learner, not {method!r}")
    env = env if env is not None else data["env_id"]
    if env is None:
        raise SLILInputError(f"{path}: the learner was made on an env without an id; pass env=")
    return data, params, env


class StateActionRewardVecWrapper(VecEnvWrapper):
    """Base of the rewards of (s_t, a_t): remembers each step's state and action, replaces the reward by
    :meth:`score` of them and keeps the env's own in ``info["original_env_rew"]``.

    The reward of step t is scored at the state the action was taken in, not the next one; after an episode's
    end that state is the next episode's first (auto-reset), as SB3's VecEnvs return it.
    """

    def __init__(self, venv: VecEnv):
        super().__init__(venv)
        self._obs: Optional[np.ndarray] = None
        self._actions: Optional[np.ndarray] = None

    def score(self, obs: np.ndarray, actions: np.ndarray, dones: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def on_reset(self) -> None:
        """Called when all envs reset."""

    def reset(self):
        self.on_reset()
        self._obs = self.venv.reset()
        return self._obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)
        self.venv.step_async(actions)

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        scored = np.asarray(self.score(self._obs, self._actions, dones), dtype=np.float32)
        for info, reward in zip(infos, rewards, strict=True):
            info["original_env_rew"] = reward
        self._obs = obs
        return obs, scored, dones, infos


def expert_pairs(trajectories: Sequence) -> Tuple[np.ndarray, np.ndarray]:
    """All (state, action) pairs of the trajectories: obs (float32) and acts."""
    obs = np.concatenate([t.obs[:-1] for t in trajectories]).astype(np.float32)
    acts = np.concatenate([t.acts for t in trajectories])
    return obs, acts


__all__ = ["check_seed", "env_id_of", "expert_pairs", "find_normalize", "imitation_logger",
           "install_beneath_normalize", "load_demonstrations", "make_env", "non_negative_int", "positive_float",
           "positive_int", "ppo_settings",
           "read_learner_of", "slil_only_keys", "StateActionRewardVecWrapper",
           "task_config"]
