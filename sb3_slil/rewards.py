"""The density reward of SLIL's second stage: log P_E(s) from a flow, turned into a reward PPO can learn from.

Paper: "SLIL: Stabilized Likelihood-based Imitation Learning" (ICLR 2022 submission on OpenReview), Eq. 4 uses
log P_E(s) itself.  Two things go wrong with that literal reward, and the modes below differ in how they mend
them.  All but ``"raw"`` work in *calibrated units* of the expert's own log-densities::

    u(s) = (log P_E(s) − q_low) / (q_median − q_low)

with q_low and q_median the 5% quantile and the median of the expert states' log-density (stored with the flow
by ``DCNF.calibrate``): a typical expert state has u ≈ 1, the expert's rarest 5% u ≈ 0.

- ``"raw"`` — log P_E(s) (nats), the paper's literal reward; bounded to [reward_min, reward_max] (default
  [−10⁴, +∞)) only so that it is never −inf or NaN.  Dying pays: the sum of negative rewards is larger when
  the episode is short.
- ``"calibrated"`` — clip(u, −1, 3), the reward of the first releases.  A learner far from the expert sees only
  the floor −1: no gradient there, and ending the episode is the best it can do (measured on Walker2d-v4 with
  the BC term off: the policy learned to fall within 6 steps).
- ``"soft"`` (the default) — u above the expert's 5% quantile, log-compressed below it, and the floor made the
  value of termination, in units of the floor f = reward_min (−3 by default)::

      g(u) = min(u, reward_max)               for u ≥ 0
      g(u) = −log(1 − u)                      for u < 0       (same value and slope at 0: smooth)
      r(s) = (max(g(u), f) − f) / |f|                         (0 at the floor, 1 at the expert's 5% quantile)

  *Gradient off the manifold.*  log P_E(s) keeps falling smoothly away from the expert's states (Walker2d-v4:
  about −25 nats where a random policy starts, −40 to −340 as it falls, against q_low = −9 and q_median = 12),
  so the log-compression keeps a falling walker's states apart (u = −0.8 → g = −0.6, u = −16 → g = −2.8) where
  the hard clip put them all at −1; the floor f = −3 is reached at u = 1 − e³ ≈ −19.
  *Termination never pays.*  Treat a terminal transition as entering an absorbing state that pays the floor
  reward f forever (DAC, Kostrikov et al. 2019).  An episode ending at step T then returns
  Σ_{t<T} γ^t r_t + γ^T f / (1 − γ) = Σ_{t<T} γ^t (r_t − f) + f / (1 − γ): the same, up to the constant
  f / (1 − γ) for every policy, as paying r_t − f and stopping.  That shifted form is what this mode pays, so
  nothing changes at terminal steps (the step-by-step wrappers and the deferred rollout scoring agree by
  construction) and time-limit truncations are bootstrapped as usual.  An episode that ends early never earns
  more than one that survives at the floor, and strictly less if any state it would have visited lies above
  the floor.  ``absorbing=False`` drops the shift (for ablation): r = max(g(u), f) / |f|.
  *Scale.*  Dividing by |f| changes no preference but keeps rewards near 1 per step: SB3's PPO clips the norm of
  the joint policy-and-value gradient, so values in the thousands would shrink the policy's (and the BC
  term's) share of every step.
  *Floor.*  Staying alive anywhere above the floor pays, so |f| sets how much mere survival is worth against
  looking like the expert: with f = −3 a walker standing still at its start pose (u ≈ −0.8) earns 0.81 per
  step, the expert's typical state (u = 1) 1.33; with f = −10, 0.94 against 1.10.

What was tried and measured, and why ``"soft"`` won, is in ``benchmarks/results/RESULTS.md`` (density-reward
section; ``python benchmarks/sweep.py reward_search``).  With the BC term off on Walker2d-v4 (seed 0): the hard
floor (``"calibrated"``, and the same with ``reward_min=0``) gave policies that fall within 6-31 steps; the soft
floor at f = −10 without the 1/|f| scale kept episodes short (105 steps at 50k env steps, 432 at 150k); scaled,
it stood still for full 1000-step episodes from 50k steps on but walked little (scaled return 0.22 → 0.26 at
450k); f = −3 walks (0.32 at 100k, 0.37 at 150k).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Dict, Optional, Protocol, Tuple, Union, runtime_checkable

import gymnasium as gym
import numpy as np

from sb3_slil.common.errors import SLILInputError


@runtime_checkable
class StateDensity(Protocol):
    """What the reward reads from a density model: a DCNF, or another estimator of log P_E(s) (the KDE
    baseline).  ``calibration`` holds ``log_prob_low`` and ``log_prob_median`` of the expert's own states."""

    dim: int
    env_id: Optional[str]
    calibration: Optional[Dict[str, float]]

    def log_prob(self, states: np.ndarray) -> np.ndarray: ...


#: a density model, a flow zip, or an env id with a pretrained flow
FlowLike = Union[StateDensity, str, Path]

#: reward mode -> (default reward_min, default reward_max, absorbing shift by default)
REWARD_MODES: Dict[str, Tuple[float, Optional[float], bool]] = {
    "soft": (-3.0, 3.0, True),
    "calibrated": (-1.0, 3.0, False),
    "raw": (-1e4, None, False),
}
DEFAULT_REWARD = "soft"


def resolve_flow(flow: FlowLike, device="auto", n_trajectories: Optional[int] = None):
    """A density model from a density model (a DCNF or any :class:`StateDensity`), a path to a flow zip, or a task
    id (its pretrained flow, trained on the first ``n_trajectories`` bundled demonstrations when that is given)."""
    from sb3_slil.flows import DCNF, load_pretrained

    if isinstance(flow, (DCNF, StateDensity)):
        return flow
    if isinstance(flow, Path) or (isinstance(flow, str) and (flow.endswith(".zip") or Path(flow).exists())):
        return DCNF.load(flow, device)
    if isinstance(flow, str):
        from sb3_slil.common.errors import UnknownTaskError

        try:
            return load_pretrained(flow, device, n_trajectories=n_trajectories)
        except UnknownTaskError as exc:
            raise UnknownTaskError(f"{exc}; flow= takes a DCNF, a flow zip or a paper task's id (its bundled "
                                   f"flow), and SLIL without flow= fits a DCNF on its demonstrations") from None
    raise SLILInputError(f"flow must be a DCNF, a flow zip path or an env id, got {type(flow).__name__}")


def check_reward_mode(mode: object) -> str:
    if not isinstance(mode, str) or mode not in REWARD_MODES:
        raise SLILInputError(f"reward must be one of {', '.join(map(repr, REWARD_MODES))}, got {mode!r}")
    return mode


class DensityReward:
    """The density reward of a batch of raw states, in one of :data:`REWARD_MODES` (see the module docstring).

    :param flow: a ``DCNF``, a flow zip path, or an env id (its pretrained flow).
    :param mode: ``"soft"`` (default), ``"calibrated"`` or ``"raw"``.
    :param reward_min: the floor (``None``: the mode's default, −3 / −1 / −10⁴).
    :param reward_max: the cap (``None``: the mode's default, 3 / 3 / none).
    :param absorbing: pay ``r − reward_min`` so that termination is worth the floor forever (``None``: the
        mode's default, on for ``"soft"`` only).
    :param device: SB3's device argument for the flow.
    :param n_trajectories: for an env id: the pretrained flow of its first N bundled demonstrations.
    """

    def __init__(self, flow: FlowLike, mode: str = DEFAULT_REWARD, reward_min: Optional[float] = None,
                 reward_max: Optional[float] = None, absorbing: Optional[bool] = None, device="auto",
                 n_trajectories: Optional[int] = None):
        self.mode = check_reward_mode(mode)
        default_min, default_max, default_absorbing = REWARD_MODES[mode]
        self.reward_min = float(default_min if reward_min is None else reward_min)
        self.reward_max = default_max if reward_max is None else float(reward_max)
        self.absorbing = default_absorbing if absorbing is None else bool(absorbing)
        if not math.isfinite(self.reward_min):
            raise SLILInputError(f"reward_min must be a finite number, got {reward_min!r}")
        if self.mode == "soft" and not self.reward_min < 0:
            raise SLILInputError(f"reward='soft' needs reward_min < 0 (its floor, in calibrated units), got "
                                 f"{self.reward_min}")
        if self.reward_max is not None and not (self.reward_max > self.reward_min):  # also refuses NaN
            raise SLILInputError(f"reward_max ({self.reward_max}) must be larger than reward_min "
                                 f"({self.reward_min})")
        self.flow = resolve_flow(flow, device, n_trajectories)
        calibration = self.flow.calibration
        if mode != "raw" and not calibration:
            raise SLILInputError(f"reward={mode!r} needs a calibrated flow: call flow.calibrate(expert_states) "
                                 f"first, or use reward='raw'")
        if calibration:
            self.low, self.median = calibration["log_prob_low"], calibration["log_prob_median"]
            self.scale = max(self.median - self.low, 1e-6)

    @property
    def floor(self) -> float:
        """The least reward a state can earn (and, with the absorbing shift, what termination earns: 0)."""
        if self.absorbing:
            return 0.0
        return -1.0 if self.mode == "soft" else self.reward_min

    def check_observation_size(self, space: gym.Space, where: str) -> None:
        shape = getattr(space, "shape", None)
        if shape is None or len(shape) != 1 or shape[0] != self.flow.dim:
            raise SLILInputError(f"{where}: observations have shape {shape}, but the flow was trained on "
                                 f"{self.flow.dim}-dimensional states")

    def transform(self, log_prob: np.ndarray) -> np.ndarray:
        """The reward of states with these log-densities (−inf allowed; NaN counts as −inf)."""
        log_prob = np.nan_to_num(np.asarray(log_prob, dtype=np.float64), nan=-np.inf)
        if self.mode == "raw":
            reward = log_prob
        else:
            u = (log_prob - self.low) / self.scale
            if self.mode == "soft":
                with np.errstate(divide="ignore"):
                    u = np.where(u >= 0, u, -np.log1p(-np.minimum(u, 0.0)))
            reward = u
        top = np.inf if self.reward_max is None else self.reward_max
        # +inf cannot come from a flow (its log-densities are finite or -inf); bounded anyway, never inf or NaN
        reward = np.nan_to_num(reward, neginf=self.reward_min, posinf=min(top, abs(self.reward_min)))
        reward = np.clip(reward, self.reward_min, top)
        if self.absorbing:
            reward = reward - self.reward_min
        if self.mode == "soft":
            reward = reward / abs(self.reward_min)
        return reward.astype(np.float32)

    def __call__(self, states: np.ndarray) -> np.ndarray:
        states = np.asarray(states, dtype=np.float32).reshape(len(states), -1)
        bad = ~np.isfinite(states).all(axis=1)
        if bad.any():
            raise ValueError(f"non-finite observation from env {int(np.argmax(bad))}: {states[np.argmax(bad)]}")
        return self.transform(self.flow.log_prob(states))
