"""The VecEnv a learner trains on and where its VecNormalize sits: shared by SLIL and every baseline, whose reward
wrappers must see raw states beneath the VecNormalize that RL-Zoo puts on top."""

from __future__ import annotations

from typing import Any, Callable, Dict, Optional, Tuple, Union

from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper, VecNormalize

from sb3_slil.common.env_ids import env_id_of
from sb3_slil.common.errors import SLILInputError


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


__all__ = ["find_normalize", "install_beneath_normalize", "make_env"]
