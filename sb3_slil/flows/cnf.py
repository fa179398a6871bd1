"""The integrator: solves the ODE of an :class:`~sb3_slil.flows.odefunc.ODEFunction` with torchdiffeq.

Time runs from data (t = 0) to latent (t = 1).  With z(0) = x, the instantaneous change of variables gives
``log p(x) = log N(z(1); 0, I) + ∫₀¹ tr(∂f/∂z) dt`` (paper §4.2, Chen et al. 2018).

Solvers: a fixed-grid one (``rk4`` by default, ``n_steps`` steps — its cost is bounded by construction, which
is what the hot path uses) or an adaptive one (``dopri5`` with ``rtol``/``atol``), bounded by ``max_nfe``.
Both bounds are themselves bounded (:data:`MAX_N_STEPS`, :data:`MAX_NFE`): a flow zip names its solver, and a
file asking for 10⁷ steps would otherwise run for seconds and then fail to allocate the time grid.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass
from typing import Tuple

import torch
from torch import nn
from torchdiffeq import odeint

from sb3_slil.common.errors import SLILInputError
from sb3_slil.flows.odefunc import ODEFunction

FIXED_GRID = ("euler", "midpoint", "rk4")
ADAPTIVE = ("dopri5", "bosh3", "adaptive_heun", "dopri8")
#: most steps a fixed-grid solve may take (the shipped flows take 4; a reference solve a few hundred)
MAX_N_STEPS = 1000
#: most function evaluations any solve may be allowed (an adaptive reference solve needs a few thousand)
MAX_NFE = 1_000_000


@dataclass(frozen=True)
class SolverConfig:
    method: str = "rk4"
    n_steps: int = 4
    rtol: float = 1e-5
    atol: float = 1e-5
    max_nfe: int = 10_000

    def __post_init__(self):
        if not isinstance(self.method, str) or self.method not in FIXED_GRID + ADAPTIVE:
            raise SLILInputError(f"solver method must be one of {FIXED_GRID + ADAPTIVE}, got {self.method!r}")
        for name, limit in (("n_steps", MAX_N_STEPS), ("max_nfe", MAX_NFE)):
            value = getattr(self, name)
            if not isinstance(value, numbers.Integral) or isinstance(value, bool) or not 1 <= value <= limit:
                raise SLILInputError(f"solver {name} must be a whole number from 1 to {limit}, got {value!r}")
        for name in ("rtol", "atol"):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or isinstance(value, bool) or not 0 < value <= 1:
                raise SLILInputError(f"solver {name} must be a number in (0, 1], got {value!r}")

    def to_dict(self) -> dict:
        return asdict(self)


class CNF(nn.Module):
    def __init__(self, func: ODEFunction):
        super().__init__()
        self.func = func

    def integrate(self, z: torch.Tensor, solver: SolverConfig, reverse: bool = False,
                  with_trace: bool = True) -> Tuple[torch.Tensor, torch.Tensor]:
        """Solve from t=0 to t=1 (``reverse``: 1 to 0); returns the end state and ∫ tr(∂f/∂z) dt along the way."""
        times = torch.tensor([1.0, 0.0] if reverse else [0.0, 1.0], dtype=z.dtype, device=z.device)
        start = (z, torch.zeros(z.shape[0], dtype=z.dtype, device=z.device))
        self.func.with_trace = with_trace
        self.func.max_nfe = solver.max_nfe
        self.func.nfe = 0  # counts this solve only
        if solver.method in FIXED_GRID:
            options = {"step_size": 1.0 / solver.n_steps}
            z_t, trace_t = odeint(self.func, start, times, method=solver.method, options=options)
        else:
            z_t, trace_t = odeint(self.func, start, times, method=solver.method, rtol=solver.rtol,
                                  atol=solver.atol)
        return z_t[-1], trace_t[-1]


def standard_normal_log_prob(z: torch.Tensor) -> torch.Tensor:
    return -0.5 * (z * z).sum(-1) - 0.5 * z.shape[-1] * math.log(2 * math.pi)
