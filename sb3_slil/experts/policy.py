"""An expert as the rest of the project sees it: SB3's ``predict`` over one or several per-mode models.

A unimodal expert is one SB3 model; a multi-modal one (Reacher2/4, HalfCheetah2) is a mixture that draws a mode
per episode with the stated probabilities and then acts with that mode's model.  RL-Zoo trains most experts
under ``VecNormalize``, so each component carries the observation statistics its model was trained with and
applies them itself: callers pass raw observations.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np
from stable_baselines3.common.base_class import BaseAlgorithm


@dataclass(frozen=True)
class ObservationNormalizer:
    """The frozen observation part of a ``VecNormalize`` (mean, variance, clip, epsilon)."""

    mean: np.ndarray
    var: np.ndarray
    clip: float
    epsilon: float

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip((obs - self.mean) / np.sqrt(self.var + self.epsilon), -self.clip, self.clip).astype(
            np.float32
        )


@dataclass(frozen=True)
class ExpertComponent:
    model: BaseAlgorithm
    normalizer: Optional[ObservationNormalizer] = None

    def predict(self, obs: np.ndarray, deterministic: bool) -> np.ndarray:
        if self.normalizer is not None:
            obs = self.normalizer(obs)
        actions, _ = self.model.predict(obs, deterministic=deterministic)
        return actions


class Expert:
    """A (mixture of) SB3 expert(s) with SB3's ``predict`` signature.

    The recurrent ``state`` that ``predict`` returns is the mode of each env, so the mixture itself holds no
    state: pass the returned state back in, with ``episode_start`` marking new episodes (a new mode is drawn
    there), as SB3's ``evaluate_policy`` and ``imitation``'s rollouts do.

    :param components: one per mode.
    :param probabilities: mode probabilities (sum to one).
    :param seed: seeds the mode draws.
    """

    def __init__(self, components: Sequence[ExpertComponent], probabilities: Sequence[float], seed: int = 0):
        if len(components) != len(probabilities) or not components:
            raise ValueError("an expert needs one probability per component, and at least one component")
        probabilities = np.asarray(probabilities, dtype=np.float64)
        if np.any(probabilities < 0) or not np.isclose(probabilities.sum(), 1.0):
            raise ValueError(f"mode probabilities must be non-negative and sum to 1, got {probabilities}")
        self.components: List[ExpertComponent] = list(components)
        self.mode_probabilities = probabilities
        self.rng = np.random.default_rng(seed)

    @property
    def n_modes(self) -> int:
        return len(self.components)

    @property
    def model(self) -> BaseAlgorithm:
        """The SB3 model of a unimodal expert."""
        if self.n_modes != 1:
            raise AttributeError(f"a {self.n_modes}-mode expert has one model per mode: use .components")
        return self.components[0].model

    @property
    def observation_space(self):
        return self.components[0].model.observation_space

    @property
    def action_space(self):
        return self.components[0].model.action_space

    def seed(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)

    def predict(
        self,
        observation: np.ndarray,
        state: Optional[np.ndarray] = None,
        episode_start: Optional[np.ndarray] = None,
        deterministic: bool = False,
    ) -> Tuple[np.ndarray, np.ndarray]:
        obs = np.asarray(observation)
        single = obs.shape == self.observation_space.shape
        batch = obs[None] if single else obs
        n = len(batch)
        modes = np.asarray(state, dtype=np.int64).copy() if state is not None else np.full(n, -1)
        if modes.shape != (n,):
            modes = np.full(n, -1)
        new = modes < 0
        if episode_start is not None:
            new |= np.asarray(episode_start, dtype=bool).reshape(n)
        modes[new] = self.rng.choice(self.n_modes, size=int(new.sum()), p=self.mode_probabilities)
        actions = None
        for mode in np.unique(modes):
            rows = modes == mode
            acts = self.components[mode].predict(batch[rows], deterministic)
            if actions is None:
                actions = np.empty((n, *acts.shape[1:]), dtype=acts.dtype)
            actions[rows] = acts
        return (actions[0] if single else actions), modes

    def __call__(self, observations, states, episode_starts):
        """The callable form ``imitation``'s rollouts accept (stochastic actions)."""
        return self.predict(observations, states, episode_starts, deterministic=False)
