"""DCNF: the expert state density log P_E(s) of SLIL's first stage (§4.2 and Alg. 1 of "SLIL: Stabilized
Likelihood-based Imitation Learning", ICLR 2022 submission on OpenReview).

A continuous normalizing flow on standardized states, trained by maximum likelihood on perturbed states
s + ε, ε ~ N(0, σ_i² I), with σ_i falling linearly over the L iterations (``variant="dcnf"``).  The same class
trains the baselines of the paper's density experiments: ``"cnf"`` (no noise) and ``"softflow"`` on DCNF's own
network, and ``"cnf_ffjord"`` and ``"softflow_ref"`` configured as FFJORD's and SoftFlow's reference code does
(every variant's settings, and their sources, are in :mod:`sb3_slil.flows.presets`).
"""

from __future__ import annotations

import copy
import hashlib
import math
import numbers
import os
import time
import warnings
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np
import torch
from stable_baselines3.common.logger import Logger, configure
from stable_baselines3.common.utils import get_device
from tqdm.auto import tqdm

from sb3_slil.common.errors import SLILInputError
from sb3_slil.flows.cnf import CNF, SolverConfig, standard_normal_log_prob
from sb3_slil.flows.noise import NoiseSchedule
from sb3_slil.flows.odefunc import ODEFunction, ODENet
from sb3_slil.flows.presets import get_preset

ArrayLike = Union[np.ndarray, torch.Tensor]
PathLike = Union[str, os.PathLike]


def _check_count(name: str, value: Any) -> None:
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < 1:
        raise SLILInputError(f"{name} must be a whole number >= 1, got {value!r}")


def _digest(tensor: torch.Tensor) -> str:
    return hashlib.sha256(tensor.detach().cpu().contiguous().numpy().tobytes()).hexdigest()


class FitCheckpoint:
    """One fit's resumable state in one file, written atomically, read back with ``torch.load(weights_only=True)``
    (tensors, numbers and lists only: loading a tampered file runs no code).

    :param fingerprint: what makes the fit this fit (settings, data digests): a file written by another fit is
        refused, naming the field that differs.
    """

    def __init__(self, path: PathLike, fingerprint: Dict[str, Any]):
        self.path, self.fingerprint = Path(path), fingerprint

    def load(self) -> Optional[Dict[str, Any]]:
        """The saved state, or None when there is no file."""
        if not self.path.is_file():
            return None
        try:
            state = torch.load(self.path, map_location="cpu", weights_only=True)
            saved = state["fingerprint"]
        except Exception as exc:  # truncated, not a torch file, or not one of ours
            raise SLILInputError(f"{self.path}: not a DCNF fit checkpoint ({type(exc).__name__}: {exc})") from None
        for key, value in self.fingerprint.items():
            if saved.get(key) != value:
                raise SLILInputError(f"{self.path}: a checkpoint of another fit ({key} is {saved.get(key)!r} "
                                     f"there, {value!r} here); remove it to start over")
        return state

    def save(self, state: Dict[str, Any]) -> None:
        from sb3_slil.common.atomic import atomic_path

        with atomic_path(self.path) as tmp:
            torch.save({**state, "fingerprint": self.fingerprint}, tmp)

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


class DCNF:
    """Denoising continuous normalizing flow over states of dimension ``dim``.

    :param dim: state dimension.
    :param variant: a name of :data:`sb3_slil.flows.presets.VARIANTS`: ``"dcnf"`` (linear noise schedule, the
        paper's), ``"cnf"`` (no noise), ``"softflow"``, ``"cnf_ffjord"`` or ``"softflow_ref"``.  It gives the
        defaults of the arguments below (``None``: the variant's).
    :param hidden_dims: hidden widths of the concat-squash ODE network (``dcnf``: one layer of 256).
    :param sigma_start: σ_1, the first noise level, in standardized units (SoftFlow: the largest σ drawn).
    :param solver: how ``log_prob`` and training solve the ODE (``dcnf``: fixed-grid ``rk4`` with 4 steps).
    :param train_divergence: ``"exact"`` or ``"hutchinson"`` (its noise fixed for each solve) during training;
        inference always uses the exact trace.
    :param activation: the ODE network's nonlinearity, ``"tanh"`` or ``"softplus"``.
    :param device: SB3's device argument (``"auto"`` picks CUDA when present).
    :param seed: seeds weights, batches and noise: seeded training is deterministic on CPU.
    :param env_id: the task whose expert states the flow models; saved in the zip, so that a flow made for one
        task is not used for another one with the same observation space (``check_same_env``).
    """

    def __init__(self, dim: int, variant: str = "dcnf", hidden_dims: Optional[Sequence[int]] = None,
                 sigma_start: Optional[float] = None, solver: Optional[SolverConfig] = None,
                 train_divergence: Optional[str] = None, device: Union[str, torch.device] = "auto", seed: int = 0,
                 env_id: Optional[str] = None, activation: Optional[str] = None):
        if not isinstance(dim, numbers.Integral) or isinstance(dim, bool) or dim < 1:
            raise SLILInputError(f"dim must be a whole number >= 1, got {dim!r}")
        if env_id is not None and not isinstance(env_id, str):
            raise SLILInputError(f"env_id must be a task id string or None, got {env_id!r}")
        self.preset = get_preset(variant)
        self.env_id = env_id
        hidden_dims = self.preset.hidden_dims_for(int(dim)) if hidden_dims is None else hidden_dims
        self.dim, self.variant, self.hidden_dims = int(dim), variant, tuple(int(h) for h in hidden_dims)
        self.sigma_start = float(self.preset.sigma_start if sigma_start is None else sigma_start)
        self.activation = self.preset.activation if activation is None else activation
        self._noise(1)  # validates sigma
        self.solver = solver or self.preset.solver
        self.train_divergence = self.preset.train_divergence if train_divergence is None else train_divergence
        self.device = get_device(device)
        self.seed = seed
        self._conditioned = self.preset.noise == "softflow"  # σ is an input of the ODE network
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            try:
                net = ODENet(self.dim, self.hidden_dims, context_dim=2 if self._conditioned else 1,
                             activation=self.activation)
            except ValueError as exc:
                raise SLILInputError(str(exc)) from None
        self.func = ODEFunction(net, divergence="exact").to(self.device)
        self.cnf = CNF(self.func)
        self.mean = torch.zeros(self.dim, device=self.device)
        self.std = torch.ones(self.dim, device=self.device)
        self.history: List[Dict[str, float]] = []
        self.training_summary: Dict[str, Any] = {}
        self.calibration: Optional[Dict[str, float]] = None
        #: what else the caller wants kept (number of trajectories, ...): saved under "extra" in the zip
        self.extra_metadata: Dict[str, Any] = {}
        self.last_nfe = 0

    def _noise(self, n_iterations: int) -> NoiseSchedule:
        try:
            return NoiseSchedule(self.preset.noise, self.sigma_start, n_iterations, self.preset.sigma_input_weight)
        except ValueError as exc:
            raise SLILInputError(f"variant {self.variant!r}: {exc}") from None

    # ----------------------------------------------------------------------------------------------- inputs
    def _as_tensor(self, states: ArrayLike, what: str = "states") -> torch.Tensor:
        """Any array-like (numpy, torch, nested lists) as a float32 (n, dim) tensor on the flow's device."""
        if not isinstance(states, torch.Tensor):
            try:
                states = np.asarray(states, dtype=np.float32)
            except (TypeError, ValueError) as exc:  # ragged lists, strings, objects
                raise SLILInputError(f"{what} are not an array of numbers ({exc})") from None
        tensor = torch.as_tensor(states, dtype=torch.float32, device=self.device)
        if tensor.ndim == 1:
            tensor = tensor.unsqueeze(0)
        if tensor.ndim != 2 or tensor.shape[1] != self.dim:
            raise SLILInputError(f"{what} have shape {tuple(states.shape)}, this flow expects (n, {self.dim})")
        return tensor

    def _standardize(self, states: torch.Tensor) -> torch.Tensor:
        return (states - self.mean) / self.std

    # ----------------------------------------------------------------------------------------------- density
    def _log_prob_standardized(self, x: torch.Tensor, solver: SolverConfig) -> torch.Tensor:
        if self._conditioned:
            self.func.sigma = None  # read the density at σ = 0
        z, trace = self.cnf.integrate(x, solver)
        self.last_nfe = self.func.nfe
        return standard_normal_log_prob(z) + trace

    def log_prob(self, states: ArrayLike, batch_size: int = 8192, solver: Optional[SolverConfig] = None):
        """log P_E(s) for a batch of states (numpy in → numpy out, torch in → torch out).

        Never NaN: a state whose solve is not finite gets ``-inf``.
        """
        tensor = self._as_tensor(states)
        solver = solver or self.solver
        self.func.divergence = "exact"
        self.func.eval()
        out = []
        with torch.no_grad():
            for chunk in torch.split(tensor, batch_size):
                value = self._log_prob_standardized(self._standardize(chunk), solver) - self._log_std_sum
                out.append(torch.where(torch.isfinite(value), value, torch.full_like(value, -math.inf)))
        result = torch.cat(out) if out else torch.zeros(0, device=self.device)
        return result if isinstance(states, torch.Tensor) else result.cpu().numpy()

    @property
    def _log_std_sum(self) -> torch.Tensor:
        return torch.log(self.std).sum()

    def encode(self, states: ArrayLike, batch_size: int = 8192):
        """The latents z(1) of the states (what the latent EMD compares with N(0, I))."""
        tensor = self._as_tensor(states)
        self.func.eval()
        out = []
        with torch.no_grad():
            for chunk in torch.split(tensor, batch_size):
                if self._conditioned:
                    self.func.sigma = None
                z, _ = self.cnf.integrate(self._standardize(chunk), self.solver, with_trace=False)
                out.append(z)
        result = torch.cat(out)
        return result if isinstance(states, torch.Tensor) else result.cpu().numpy()

    def sample(self, n: int, seed: Optional[int] = None) -> np.ndarray:
        """``n`` states drawn from the flow (latent N(0, I) solved back to t = 0)."""
        generator = torch.Generator().manual_seed(self.seed if seed is None else seed)
        z = torch.randn(n, self.dim, generator=generator).to(self.device)
        self.func.eval()
        with torch.no_grad():
            if self._conditioned:
                self.func.sigma = None
            x, _ = self.cnf.integrate(z, self.solver, reverse=True, with_trace=False)
        return (x * self.std + self.mean).cpu().numpy()

    # ----------------------------------------------------------------------------------------------- training
    def fit(self, states: ArrayLike, n_iterations: int = 2000, batch_size: int = 512, learning_rate: float = 1e-3,
            validation_states: Optional[ArrayLike] = None, validation_fraction: float = 0.1,
            eval_every: int = 100, patience: Optional[int] = 10, progress_bar: bool = True,
            logger: Optional[Logger] = None, groups: Optional[ArrayLike] = None,
            weight_decay: Optional[float] = None, checkpoint_path: Optional[PathLike] = None) -> "DCNF":
        """Train on expert states (paper Alg. 1); keeps the weights with the best held-out log-likelihood.

        :param states: (n, dim) expert states.
        :param n_iterations: L, the number of training iterations (at least 1).
        :param validation_states: held-out states; default: a ``validation_fraction`` split of ``states``.
        :param validation_fraction: share of ``states`` held out when no ``validation_states`` are given.
        :param eval_every: iterations between held-out evaluations (and early-stopping checks).
        :param patience: stop after this many evaluations without improvement (``None``: never stop early).
        :param logger: an SB3 ``Logger``; logs ``flow/loss``, ``flow/sigma``, ``flow/nfe`` (the training solve's
            function evaluations; with an adjoint solver also ``flow/nfe_backward``), ``flow/val_log_prob``.
        :param groups: (n,) the trajectory each state comes from (e.g.
            :func:`sb3_slil.metrics.trajectory_groups`).  With it, the held-out split takes whole trajectories —
            neighbouring states of one trajectory are nearly the same state, so a split by state would score the
            flow on states it was trained on.  Without it (bare arrays), states are held out one by one at
            random, and ``training_summary["validation_split"]`` says ``"state"``.
        :param weight_decay: Adam's L2 weight decay; ``None``: the variant's (0 but for ``softflow_ref``).
        :param checkpoint_path: a file the fit's whole state is written to every ``eval_every`` iterations
            (weights, Adam's moments, the batch and noise generator, the best weights so far, the history).  A fit
            given a path that holds a checkpoint resumes from it and ends as the uninterrupted fit would have,
            bit for bit on CPU; the file is removed when the fit ends.  A checkpoint of another fit (other data,
            seed or settings) is refused.  The reference configurations' fits take hours: without it a killed
            fit starts over.
        """
        _check_count("n_iterations", n_iterations)
        _check_count("batch_size", batch_size)
        _check_count("eval_every", eval_every)
        if patience is not None:
            _check_count("patience", patience)
        if not isinstance(learning_rate, numbers.Real) or not math.isfinite(learning_rate) or learning_rate <= 0:
            raise SLILInputError(f"learning_rate must be a finite number above 0, got {learning_rate!r}")
        weight_decay = self.preset.weight_decay if weight_decay is None else weight_decay
        if not isinstance(weight_decay, numbers.Real) or isinstance(weight_decay, bool) \
                or not math.isfinite(weight_decay) or weight_decay < 0:
            raise SLILInputError(f"weight_decay must be a finite number >= 0, got {weight_decay!r}")
        if not isinstance(validation_fraction, numbers.Real) or not 0 <= validation_fraction < 1:
            raise SLILInputError(f"validation_fraction must be in [0, 1), got {validation_fraction!r}")
        data = self._as_tensor(states, "training states").cpu()
        if not torch.isfinite(data).all():
            raise SLILInputError("training states hold NaN or inf")
        generator = torch.Generator().manual_seed(self.seed)
        if validation_states is not None:
            if groups is not None:
                raise SLILInputError("pass either validation_states or groups, not both")
            validation = self._as_tensor(validation_states, "validation states").cpu()
            split = "given"
        else:
            held_out, kept, split = self._validation_split(len(data), validation_fraction, groups, generator)
            validation, data = data[held_out], data[kept]
        mean = data.double().mean(0)
        std = data.double().std(0) if len(data) > 1 else torch.ones(self.dim, dtype=torch.float64)
        std = torch.where(std > 1e-6, std, torch.ones_like(std))  # constant features: leave unscaled
        self.mean, self.std = mean.float().to(self.device), std.float().to(self.device)
        train_x = self._standardize(data.to(self.device))
        schedule = self._noise(n_iterations)
        logger = logger or configure(None, [])
        optimizer = torch.optim.Adam(self.func.parameters(), lr=learning_rate, weight_decay=weight_decay)
        best_state, best_val, bad_evals = copy.deepcopy(self.func.state_dict()), -math.inf, 0
        started = time.perf_counter()
        checkpoint = None if checkpoint_path is None else FitCheckpoint(checkpoint_path, {
            "variant": self.variant, "dim": self.dim, "hidden_dims": list(self.hidden_dims), "seed": self.seed,
            "sigma_start": self.sigma_start, "solver": self.solver.describe(), "activation": self.activation,
            "train_divergence": self.train_divergence, "n_iterations": n_iterations, "batch_size": batch_size,
            "learning_rate": learning_rate, "weight_decay": weight_decay, "eval_every": eval_every,
            "patience": patience, "validation_split": split, "training_states": _digest(train_x),
            "validation_states": _digest(validation)})
        first, earlier_s = 1, 0.0
        if checkpoint is not None and (state := checkpoint.load()) is not None:
            self.func.load_state_dict(state["weights"])
            optimizer.load_state_dict(state["optimizer"])
            generator.set_state(state["generator"])
            best_state, best_val, bad_evals = state["best_weights"], state["best_val"], state["bad_evals"]
            self.history = list(state["history"])
            first, earlier_s = state["iteration"] + 1, state["elapsed_s"]
        bar = tqdm(range(first, n_iterations + 1), desc=f"fit {self.variant}", disable=not progress_bar,
                   initial=first - 1, total=n_iterations)
        iteration = first - 1
        for iteration in bar:
            self.func.train()
            self.func.divergence = self.train_divergence
            index = torch.randint(len(train_x), (min(batch_size, len(train_x)),), generator=generator)
            x = train_x[index.to(self.device)]
            sigma = schedule.sigma(iteration, len(x), generator, self.device)
            noise = torch.randn(x.shape, generator=generator).to(self.device)
            x_noisy = x + sigma * noise  # Alg. 1, line 4
            if self._conditioned:
                self.func.sigma = schedule.condition(sigma)
            if self.train_divergence == "hutchinson":
                self.func.probe = torch.randn(x.shape, generator=generator).to(self.device)
            z, trace = self.cnf.integrate(x_noisy, self.solver)
            loss = -(standard_normal_log_prob(z) + trace).mean()  # Alg. 1, line 5 (ascent on log P)
            if not torch.isfinite(loss):
                raise FloatingPointError(f"flow training diverged at iteration {iteration} (loss {loss.item()})")
            nfe = self.func.nfe
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
            record = {"iteration": iteration, "loss": loss.item(), "sigma": float(sigma.mean()), "nfe": nfe}
            if self.solver.adjoint:
                record["nfe_backward"] = self.func.nfe - nfe
            if len(validation) and (iteration % eval_every == 0 or iteration == n_iterations):
                val = float(self.log_prob(validation).mean())
                record["val_log_prob"] = val
                if val > best_val:
                    best_val, bad_evals = val, 0
                    best_state = copy.deepcopy(self.func.state_dict())
                else:
                    bad_evals += 1
                bar.set_postfix(loss=f"{record['loss']:.3f}", val=f"{val:.3f}", sigma=f"{record['sigma']:.3f}")
            for key, value in record.items():
                if key != "iteration":
                    logger.record(f"flow/{key}", value)
            if "val_log_prob" in record:
                logger.dump(iteration)
            self.history.append(record)
            if patience is not None and bad_evals >= patience:
                break
            if checkpoint is not None and iteration % eval_every == 0 and iteration < n_iterations:
                checkpoint.save({"iteration": iteration, "weights": self.func.state_dict(),
                                 "optimizer": optimizer.state_dict(), "generator": generator.get_state(),
                                 "best_weights": best_state, "best_val": best_val, "bad_evals": bad_evals,
                                 "history": self.history, "elapsed_s": earlier_s + time.perf_counter() - started})
        bar.close()
        if len(validation):
            self.func.load_state_dict(best_state)
        self.calibrate(data)
        self.training_summary = {
            "n_states": int(len(data)), "n_validation": int(len(validation)), "validation_split": split,
            "iterations": iteration,
            "n_iterations": n_iterations, "batch_size": batch_size, "learning_rate": learning_rate,
            "weight_decay": weight_decay,
            "best_val_log_prob": best_val if len(validation) else None, "seed": self.seed,
            "wall_time_s": round(earlier_s + time.perf_counter() - started, 2),
            "torch_threads": torch.get_num_threads(), "resumed_at_iteration": first - 1 if first > 1 else None,
            "earlier_attempts_s": round(earlier_s, 2),
        }
        if checkpoint is not None:
            checkpoint.remove()
        return self

    @staticmethod
    def _validation_split(n: int, fraction: float, groups: Optional[ArrayLike],
                          generator: torch.Generator) -> Tuple[torch.Tensor, torch.Tensor, str]:
        """Which of ``n`` states to hold out: whole groups (trajectories) when ``groups`` has two or more, else
        single states; returns (held-out indices, training indices, ``"trajectory"`` or ``"state"``)."""
        target = max(1, int(round(fraction * n))) if n > 1 else 0
        if groups is not None:
            labels = np.asarray(groups)
            if labels.shape != (n,):
                raise SLILInputError(f"groups has shape {labels.shape}, the training states need ({n},)")
            unique, inverse = np.unique(labels, return_inverse=True)
            if len(unique) >= 2:
                sizes = np.bincount(inverse)
                chosen, count = [], 0
                # whole groups in seeded random order until the held-out share is reached; one group stays
                for g in torch.randperm(len(unique), generator=generator).tolist():
                    if count >= target or len(chosen) == len(unique) - 1:
                        break
                    chosen.append(g)
                    count += int(sizes[g])
                held = np.isin(inverse, chosen)
                return (torch.as_tensor(np.flatnonzero(held)), torch.as_tensor(np.flatnonzero(~held)),
                        "trajectory")
            warnings.warn("groups name a single trajectory: holding out single states instead", stacklevel=3)
        order = torch.randperm(n, generator=generator)  # the bare-array split (and its order) as it always was
        return order[:target], order[target:], "state"

    def calibrate(self, expert_states: ArrayLike, low_quantile: float = 0.05, max_states: int = 20_000) -> dict:
        """Record where expert states fall under the flow: the ``low_quantile`` and median of their log-density.

        The reward wrapper turns log P_E(s) into a reward relative to these two numbers, so that states typical of
        the expert earn a positive reward and a learner far from the expert still sees a bounded one (a raw
        log-density, mostly negative, would pay it to end episodes early).  ``fit`` calls this on the training
        states.
        """
        states = self._as_tensor(expert_states, "calibration states")
        if len(states) > max_states:
            index = torch.randperm(len(states), generator=torch.Generator().manual_seed(self.seed))[:max_states]
            states = states[index.to(states.device)]
        scores = self.log_prob(states).cpu().double()
        scores = scores[torch.isfinite(scores)]
        if len(scores) == 0:
            raise SLILInputError("calibration states all have non-finite log-density")
        self.calibration = {"low_quantile": low_quantile,
                            "log_prob_low": float(torch.quantile(scores, low_quantile)),
                            "log_prob_median": float(torch.quantile(scores, 0.5)), "n_states": int(len(scores))}
        return self.calibration

    # ----------------------------------------------------------------------------------------------- files
    def save(self, path) -> None:
        """Write the flow as a zip of JSON metadata and safetensors weights (atomically)."""
        from sb3_slil.flows.serialization import save_flow

        save_flow(self, path)

    @classmethod
    def load(cls, path, device: Union[str, torch.device] = "auto") -> "DCNF":
        """Read a flow zip; refuses pickles, unknown members, bad checksums and shapes before using any of it."""
        from sb3_slil.flows.serialization import load_flow

        return load_flow(path, device)

    def __repr__(self) -> str:
        return (f"DCNF(dim={self.dim}, variant={self.variant!r}, hidden_dims={self.hidden_dims}, "
                f"solver={self.solver.describe()}, device={self.device})")
