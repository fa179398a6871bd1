"""The observation spaces sb3_slil's learners take: flat ``Box`` spaces, one vector of numbers per step.

The state density (a flow over R^d), the BC term's MLP policy and every baseline's reward read a state as one
vector, so Dict, Tuple, Discrete and image observations are refused up front, in one line that says what is
supported and how to get there, rather than deep inside a library.
"""

from __future__ import annotations

from gymnasium import spaces

from sb3_slil.common.errors import SLILInputError

SUPPORTED = "flat Box observations (one vector of numbers per step, e.g. Box(-inf, inf, (3,), float32))"


def check_state_space(space: spaces.Space, who: str) -> None:
    """Refuse observation spaces other than a one-dimensional ``Box``.

    :param space: the env's observation space.
    :param who: names the env or learner in the message, e.g. ``"Pendulum-v1"`` or ``"the env"``.
    :raises SLILInputError: one line naming the space, what is supported and the usual fix.
    """
    if isinstance(space, spaces.Box) and len(space.shape) == 1:
        return
    if isinstance(space, (spaces.Dict, spaces.Tuple)):
        raise SLILInputError(f"{who} has {type(space).__name__} observations, which sb3_slil does not support: it "
                             f"takes {SUPPORTED}; wrap the env in gymnasium.wrappers.FlattenObservation")
    if isinstance(space, spaces.Box):
        kind = "image" if len(space.shape) == 3 or space.dtype.name == "uint8" else f"{len(space.shape)}-d array"
        raise SLILInputError(f"{who} has {kind} observations (Box of shape {space.shape}), which sb3_slil does "
                             f"not support: it takes {SUPPORTED}")
    raise SLILInputError(f"{who} has {type(space).__name__} observations ({space}), which sb3_slil does not "
                         f"support: it takes {SUPPORTED}; gymnasium.wrappers.FlattenObservation one-hot encodes "
                         f"Discrete ones")
