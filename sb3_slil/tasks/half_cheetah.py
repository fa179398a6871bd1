"""HalfCheetah with two running directions (paper §5: HalfCheetah2).

The observation is HalfCheetah-v4's, which does not say which way the expert runs, so a 50/50 mixture of a
forward and a backward runner leaves two modes: the sign of the running velocity.
"""

from __future__ import annotations

from typing import Optional

from gymnasium.envs.mujoco.half_cheetah_v4 import HalfCheetahEnv

#: mode indices as reported in ``info["mode"]``
FORWARD, BACKWARD = 0, 1


class TwoDirectionHalfCheetahEnv(HalfCheetahEnv):
    """HalfCheetah-v4 whose reward pays speed in either direction.

    :param direction: ``None`` for the mode-agnostic reward ``w * |v_x| - ctrl_cost`` (what scaled return uses);
        ``+1`` or ``-1`` pays ``w * direction * v_x - ctrl_cost`` (how the per-mode experts are trained; ``+1``
        is exactly HalfCheetah-v4).

    ``info["mode"]`` is :data:`FORWARD` or :data:`BACKWARD`, the sign of the episode's mean velocity so far.
    """

    def __init__(self, direction: Optional[int] = None, **kwargs):
        if direction not in (None, 1, -1):
            raise ValueError(f"direction must be None, 1 or -1, got {direction!r}")
        super().__init__(**kwargs)
        self.direction = direction
        self._velocity_sum = 0.0

    def reset_model(self):
        self._velocity_sum = 0.0
        return super().reset_model()

    def step(self, action):
        observation, _, terminated, truncated, info = super().step(action)
        velocity = info["x_velocity"]
        self._velocity_sum += velocity
        speed = abs(velocity) if self.direction is None else self.direction * velocity
        reward = self._forward_reward_weight * speed + info["reward_ctrl"]
        info["mode"] = FORWARD if self._velocity_sum >= 0 else BACKWARD
        return observation, reward, terminated, truncated, info
