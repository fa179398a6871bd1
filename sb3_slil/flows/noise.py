"""The noise a flow is trained with, added to the (standardized) expert states.  Three kinds:

- ``dcnf`` — Alg. 1, lines 3–4: σ_i = σ_1 − (σ_1 / L)(i − 1) for iteration i = 1..L, the same σ for the batch;
- ``cnf`` — no noise (FFJORD);
- ``softflow`` — σ drawn per sample from U(0, σ_1) and given to the ODE function as a condition; the density is
  read at σ = 0 (Kim et al., "SoftFlow: Probabilistic Framework for Normalizing Flow on Manifolds", NeurIPS 2020).

A flow's *variant* (:mod:`sb3_slil.flows.presets`) names one of these kinds together with its network, solver
and training settings; the three kinds are also the names of the three original variants.
"""

from __future__ import annotations

from typing import Optional

import torch

#: the kinds of training noise
NOISES = ("dcnf", "cnf", "softflow")


def dcnf_sigma(iteration: int, sigma_start: float, n_iterations: int) -> float:
    """σ of iteration ``iteration`` (1-based) under Alg. 1's linear schedule; falls to σ_1 / L at i = L."""
    return sigma_start - sigma_start / n_iterations * (iteration - 1)


def sigma_condition(sigma: torch.Tensor, sigma_max: float, weight: Optional[float] = None) -> torch.Tensor:
    """The noise level as the SoftFlow network sees it.

    ``weight=None``: σ itself (the ``softflow`` variant).  Otherwise σ / σ_max · ``weight``, so the input spans
    [0, weight] whatever σ_max is — how SoftFlow's reference code feeds it (github.com/ANLGBOY/SoftFlow,
    ``toy_example/train.py``: the drawn σ over ``std_max``, times ``std_weight`` = 2; its point-cloud
    ``train.py`` scales the same way with ``std_scale``).  σ = 0, where the density is read, is 0 either way.
    """
    if weight is None:
        return sigma
    return sigma / sigma_max * weight


class NoiseSchedule:
    """The per-sample σ of each training iteration for one noise kind (:data:`NOISES`).

    :param sigma_input_weight: SoftFlow only: the network gets σ / σ_1 · weight (:func:`sigma_condition`);
        ``None`` gives it σ itself.
    """

    def __init__(self, variant: str, sigma_start: float, n_iterations: int,
                 sigma_input_weight: Optional[float] = None):
        if variant not in NOISES:
            raise ValueError(f"noise must be one of {NOISES}, got {variant!r}")
        if sigma_start < 0:
            raise ValueError(f"sigma_start must be >= 0, got {sigma_start}")
        if sigma_input_weight is not None and not sigma_start > 0:
            raise ValueError("a σ input rescaled by σ_max needs sigma_start > 0")
        self.variant, self.sigma_start, self.n_iterations = variant, sigma_start, n_iterations
        self.sigma_input_weight = sigma_input_weight

    def sigma(self, iteration: int, batch_size: int, generator: Optional[torch.Generator] = None,
              device: str | torch.device = "cpu") -> torch.Tensor:
        """Per-sample noise levels, shape (batch, 1), for 1-based ``iteration``."""
        if self.variant == "cnf":
            return torch.zeros(batch_size, 1, device=device)
        if self.variant == "dcnf":
            return torch.full((batch_size, 1), dcnf_sigma(iteration, self.sigma_start, self.n_iterations),
                              device=device)
        return (torch.rand(batch_size, 1, generator=generator) * self.sigma_start).to(device)

    def condition(self, sigma: torch.Tensor) -> torch.Tensor:
        """The network's σ input for the noise levels ``sigma`` (SoftFlow)."""
        return sigma_condition(sigma, self.sigma_start, self.sigma_input_weight)
