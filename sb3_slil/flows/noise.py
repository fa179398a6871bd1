"""The three training variants differ only in the noise added to the (standardized) expert states.

- ``dcnf`` — Alg. 1, lines 3–4: σ_i = σ_1 − (σ_1 / L)(i − 1) for iteration i = 1..L, the same σ for the batch;
- ``cnf`` — no noise (FFJORD);
- ``softflow`` — σ drawn per sample from U(0, σ_1) and given to the ODE function as a condition; the density is
  read at σ = 0 (Kim et al. 2020).
"""

from __future__ import annotations

from typing import Optional

import torch

VARIANTS = ("dcnf", "cnf", "softflow")


def dcnf_sigma(iteration: int, sigma_start: float, n_iterations: int) -> float:
    """σ of iteration ``iteration`` (1-based) under Alg. 1's linear schedule; falls to σ_1 / L at i = L."""
    return sigma_start - sigma_start / n_iterations * (iteration - 1)


class NoiseSchedule:
    def __init__(self, variant: str, sigma_start: float, n_iterations: int):
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
        if sigma_start < 0:
            raise ValueError(f"sigma_start must be >= 0, got {sigma_start}")
        self.variant, self.sigma_start, self.n_iterations = variant, sigma_start, n_iterations

    @property
    def conditions_flow(self) -> bool:
        """Whether σ is an input of the ODE function (SoftFlow)."""
        return self.variant == "softflow"

    def sigma(self, iteration: int, batch_size: int, generator: Optional[torch.Generator] = None,
              device: str | torch.device = "cpu") -> torch.Tensor:
        """Per-sample noise levels, shape (batch, 1), for 1-based ``iteration``."""
        if self.variant == "cnf":
            return torch.zeros(batch_size, 1, device=device)
        if self.variant == "dcnf":
            return torch.full((batch_size, 1), dcnf_sigma(iteration, self.sigma_start, self.n_iterations),
                              device=device)
        return (torch.rand(batch_size, 1, generator=generator) * self.sigma_start).to(device)
