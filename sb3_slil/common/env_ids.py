"""Which task a piece of data was made for, and the one check that it is the task in use.

Demonstration files carry an ``env_id`` field and flow zips an ``env_id`` metadata key; two tasks can share
observation and action spaces (Walker2d-v4 and HalfCheetah-v4 both observe 17 numbers and act with 6), so
matching spaces do not show that data fits a task — the ids must be compared.
"""

from __future__ import annotations

import warnings
from typing import Any, Optional

from sb3_slil.common.errors import SLILInputError


def check_same_env(found: Optional[str], expected: Optional[str], what: str, allow_other_env: bool = False, *,
                   override: str = "allow_other_env=True") -> None:
    """Refuse data made for another task.

    :param found: the env id the data records (``None``: it records none, e.g. an in-memory trajectory list or
        a flow saved before env ids were recorded; nothing to compare, so it passes).
    :param expected: the env id in use (``None``: unknown, e.g. a custom env without a spec; it passes).
    :param what: names the data in the message, e.g. ``"demonstrations demos.npz"`` or ``"flow hopper.zip"``.
    :param allow_other_env: deliberate transfer: a mismatch only warns.
    :param override: how the caller's user allows it, named in the message (a CLI passes its flag).
    :raises SLILInputError: one line naming both ids, when they differ and ``allow_other_env`` is false.
    """
    if found is None or expected is None or found == expected:
        return
    message = f"{what} was made for {found}, not {expected}"
    if allow_other_env:
        warnings.warn(f"{message} (allowed by {override})", stacklevel=2)
        return
    raise SLILInputError(f"{message} ({override} uses it anyway)")


def env_id_of(env: Any) -> Optional[str]:
    """The env id of an env id string, a gymnasium ``Env`` (wrappers included) or an SB3 ``VecEnv`` (its first
    env); ``None`` when the env was not made by ``gym.make`` from a registered id."""
    import gymnasium as gym

    if isinstance(env, str):
        return env
    if isinstance(env, gym.Env):
        spec = env.unwrapped.spec or env.spec
    elif hasattr(env, "get_attr") and hasattr(env, "num_envs"):  # an SB3 VecEnv: ask its first env
        try:
            spec = env.get_attr("spec", indices=[0])[0]
        except (AttributeError, IndexError):
            spec = None
    else:
        spec = None
    return getattr(spec, "id", None)
