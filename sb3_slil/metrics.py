"""The metrics of "SLIL: Stabilized Likelihood-based Imitation Learning" (ICLR 2022 submission on OpenReview,
§5): scaled return, earth mover's distances, test log-likelihood and mode frequencies.

Joint EMDs are exact (POT's ``ot.emd2``) between uniform empirical distributions with Euclidean ground cost.
Exact EMD is cubic in the number of points, so each side is subsampled (seeded) to at most ``n_points`` states;
the sample size used is part of every result.

The paper's Table 1 (EMD between a flow's latents and N(0, I)) is :func:`latent_marginal_w1_sum`: the sum over
latent dimensions of the 1-D Wasserstein-1 distance between each latent marginal and N(0, 1), at 2000 points.
The paper cites Ling & Okada's EMD-L1, a distance between histograms, which for one-dimensional histograms is
the L1 distance between their cumulative sums — the 1-D W1 — so a per-dimension sum is the reading that fits its
magnitudes.  A joint point-cloud EMD cannot: its finite-sample floor (:func:`gaussian_emd_floor`, 2.1 in 11-d
and 3.2 in 17-d at 2000 points) is above the paper's DCNF values, while the per-dimension sum's floor
(:func:`marginal_w1_sum_floor`, about 0.45 and 0.67) sits at their level (0.49 and 0.64).

:func:`evaluate_flow` measures a fitted flow with all of these at once (the flows CLI's ``evaluate`` and the
density benchmarks use it), under stable key names.
"""

from __future__ import annotations

import functools
from typing import Dict, Iterable, Optional, Sequence, Union

import numpy as np

#: default number of points per side of an EMD (the exact solver's cost grows ~n³)
EMD_POINTS = 2000
#: default number of points of :func:`marginal_latent_emd` (1-D distances are cheap, so more points, less noise)
MARGINAL_POINTS = 20_000
#: what :func:`evaluate_flow` measures: its result's keys besides the sample sizes, in the order computed
FLOW_METRICS = ("test_log_prob", "latent_w1_sum", "latent_w1_sum_floor", "latent_emd", "gaussian_emd_floor",
                "marginal_latent_emd")


def scaled_return(returns, expert_return: float, random_return: float):
    """Returns rescaled so that the expert scores 1 and a uniform random policy 0 (paper Fig. 8, 10)."""
    return (np.asarray(returns, dtype=np.float64) - random_return) / (expert_return - random_return)


def _subsample(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    points = np.asarray(points, dtype=np.float64).reshape(len(points), -1)
    return points if len(points) <= n else points[rng.choice(len(points), n, replace=False)]


def emd(a: np.ndarray, b: np.ndarray, n_points: int = EMD_POINTS, seed: int = 0) -> float:
    """Exact earth mover's distance between two point clouds (rows are points), each subsampled to ``n_points``."""
    import ot

    rng = np.random.default_rng(seed)
    a, b = _subsample(a, n_points, rng), _subsample(b, n_points, rng)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"point clouds have dimensions {a.shape[1]} and {b.shape[1]}")
    cost = ot.dist(a, b, metric="euclidean")
    return float(ot.emd2(np.full(len(a), 1 / len(a)), np.full(len(b), 1 / len(b)), cost, numItermax=10_000_000))


def latent_emd(flow, states: np.ndarray, n_points: int = EMD_POINTS, seed: int = 0) -> float:
    """EMD between the flow's latents of held-out states and as many N(0, I) samples (paper Table 1)."""
    rng = np.random.default_rng(seed)
    states = _subsample(states, n_points, rng).astype(np.float32)
    latents = flow.encode(states)
    gaussian = rng.standard_normal(latents.shape)
    return emd(latents, gaussian, n_points, seed)


def gaussian_emd_floor(dim: int, n_points: int = EMD_POINTS, seed: int = 0) -> float:
    """EMD between two independent samples of N(0, I) of ``n_points`` each: what a perfect flow would score.

    Finite samples keep the EMD away from zero, more so in high dimensions (about 3.2 for 2000 points in 17-d),
    so a latent EMD is only meaningful next to this floor.
    """
    rng = np.random.default_rng(seed + 1)
    return emd(rng.standard_normal((n_points, dim)), rng.standard_normal((n_points, dim)), n_points, seed)


def marginal_latent_emd(flow, states: np.ndarray, n_points: int = MARGINAL_POINTS, seed: int = 0) -> float:
    """Mean over latent dimensions of the 1-D EMD between the latents and N(0, 1) samples (scipy's exact 1-D
    Wasserstein distance), a cheap view that does not grow with the dimension the way the joint EMD does."""
    from scipy.stats import wasserstein_distance

    rng = np.random.default_rng(seed)
    latents = flow.encode(_subsample(states, n_points, rng).astype(np.float32))
    gaussian = rng.standard_normal(latents.shape)
    return float(np.mean([wasserstein_distance(latents[:, j], gaussian[:, j]) for j in range(latents.shape[1])]))


def marginal_w1_sum(points: np.ndarray, n_points: int = EMD_POINTS, seed: int = 0) -> float:
    """Sum over dimensions of the 1-D W1 distance between each column of ``points`` and as many N(0, 1) draws.

    ``points`` are subsampled (seeded) to at most ``n_points`` rows; the reference is a seeded N(0, 1) sample of
    the same size, not N(0, 1) itself, because that is how the paper's estimator is read (two finite samples) and
    what reproduces its magnitudes; against the exact Gaussian quantiles the floor would be lower (about 0.33 in
    11-d).  1-D W1 of two samples is exact (scipy's ``wasserstein_distance``, sorted CDFs), so this costs
    O(n log n) per dimension.
    """
    rng = np.random.default_rng(seed)
    points = _subsample(points, n_points, rng)
    return _column_w1_sum(points, rng.standard_normal(points.shape))


def _column_w1_sum(a: np.ndarray, b: np.ndarray) -> float:
    from scipy.stats import wasserstein_distance

    return float(sum(wasserstein_distance(a[:, j], b[:, j]) for j in range(a.shape[1])))


def latent_marginal_w1_sum(flow, states: np.ndarray, n_points: int = EMD_POINTS, seed: int = 0) -> float:
    """The paper's Table 1 estimator: :func:`marginal_w1_sum` of the flow's latents of (up to ``n_points``)
    held-out states.  Read it next to :func:`marginal_w1_sum_floor` of the same dimension and ``n_points``."""
    rng = np.random.default_rng(seed)
    latents = flow.encode(_subsample(states, n_points, rng).astype(np.float32))
    return marginal_w1_sum(latents, n_points, seed)


def marginal_w1_sum_floor(dim: int, n_points: int = EMD_POINTS, seed: int = 0, n_repeats: int = 10) -> float:
    """What a perfect flow scores under :func:`marginal_w1_sum`: its mean over ``n_repeats`` independent N(0, I)
    samples of ``n_points`` (about 0.45 in 11-d and 0.67 in 17-d at 2000 points; it shrinks like 1/√n)."""
    rng = np.random.default_rng(seed + 1)
    shape = (n_points, dim)
    return float(np.mean([_column_w1_sum(rng.standard_normal(shape), rng.standard_normal(shape))
                          for _ in range(n_repeats)]))


def test_log_likelihood(flow, states: np.ndarray) -> float:
    """Mean log-density the flow gives held-out expert states (paper Fig. 9), in nats per state."""
    return float(np.mean(flow.log_prob(np.asarray(states, dtype=np.float32))))


test_log_likelihood.__test__ = False  # a metric, not a pytest test


@functools.lru_cache(maxsize=None)
def _floors(dim: int, n_points: int) -> Dict[str, float]:
    # a property of (dimension, sample size) alone, and an exact 2000-point EMD costs seconds: computed once
    return {"latent_w1_sum_floor": marginal_w1_sum_floor(dim, n_points),
            "gaussian_emd_floor": gaussian_emd_floor(dim, n_points)}


def _test_states(test, dim: int) -> np.ndarray:
    if not isinstance(test, np.ndarray):
        test = list(test)
        test = trajectory_states(test, include_last=True) if test and hasattr(test[0], "obs") else np.asarray(test)
    if test.ndim != 2 or test.shape[1] != dim or len(test) == 0:
        from sb3_slil.common.errors import SLILInputError

        raise SLILInputError(f"test states have shape {test.shape}; the flow is for {dim}-dimensional states")
    return test


def evaluate_flow(flow, test: Union[np.ndarray, Sequence], n_points: int = EMD_POINTS, seed: int = 0,
                  marginal_points: int = MARGINAL_POINTS, metrics: Optional[Iterable[str]] = None
                  ) -> Dict[str, Union[int, float]]:
    """A fitted flow's density metrics on held-out expert data (paper Fig. 9 and Table 1), in one place.

    Returns ``test_states``, ``emd_points`` and ``marginal_points`` (the sample sizes) and, for each name of
    :data:`FLOW_METRICS` (or of ``metrics``): ``test_log_prob`` (:func:`test_log_likelihood`, nats per state, all
    test states), ``latent_w1_sum`` (:func:`latent_marginal_w1_sum`, the paper's Table 1 estimator) and its
    perfect-flow floor ``latent_w1_sum_floor`` (:func:`marginal_w1_sum_floor`), ``latent_emd``
    (:func:`latent_emd`, joint) and its floor ``gaussian_emd_floor`` (:func:`gaussian_emd_floor`), and
    ``marginal_latent_emd`` (:func:`marginal_latent_emd` at ``marginal_points``).  Values are unrounded floats.

    :param flow: a fitted flow (``encode`` and ``log_prob``, e.g. :class:`sb3_slil.flows.DCNF`).
    :param test: held-out ``imitation`` trajectories (their states, final observations included) or an
        (n, dim) array of states.
    :param n_points: points per side of the latent EMD and of the Table 1 estimator.
    :param seed: subsampling and reference-sample seed of the latent distances.  The floors do not depend on it
        (they belong to the dimension and ``n_points``), so rows of several seeds share them.
    :param marginal_points: points of the per-dimension latent EMD.
    :param metrics: the subset of :data:`FLOW_METRICS` to compute (None: all; the floors cost seconds once per
        dimension, the test log-likelihood one pass over every test state).
    :raises SLILInputError: test states that are not (n, ``flow.dim``).
    """
    wanted = FLOW_METRICS if metrics is None else tuple(metrics)
    unknown = sorted(set(wanted) - set(FLOW_METRICS))
    if unknown:
        raise ValueError(f"unknown flow metric(s) {', '.join(unknown)}; known: {', '.join(FLOW_METRICS)}")
    states = _test_states(test, flow.dim)
    result: Dict[str, Union[int, float]] = {"test_states": len(states), "emd_points": int(n_points),
                                            "marginal_points": int(marginal_points)}
    measures = {
        "test_log_prob": lambda: test_log_likelihood(flow, states),
        "latent_w1_sum": lambda: latent_marginal_w1_sum(flow, states, n_points, seed),
        "latent_w1_sum_floor": lambda: _floors(flow.dim, int(n_points))["latent_w1_sum_floor"],
        "latent_emd": lambda: latent_emd(flow, states, n_points, seed),
        "gaussian_emd_floor": lambda: _floors(flow.dim, int(n_points))["gaussian_emd_floor"],
        "marginal_latent_emd": lambda: marginal_latent_emd(flow, states, marginal_points, seed),
    }
    for name in FLOW_METRICS:
        if name in wanted:
            result[name] = measures[name]()
    return result


def trajectory_states(trajectories: Sequence, include_last: bool = False) -> np.ndarray:
    """All states of ``imitation`` trajectories stacked (the final observation left out unless asked)."""
    return np.concatenate([t.obs if include_last else t.obs[:-1] for t in trajectories])


def trajectory_groups(trajectories: Sequence, include_last: bool = False) -> np.ndarray:
    """The index of the trajectory each row of ``trajectory_states(trajectories, include_last)`` comes from:
    what ``DCNF.fit(states, groups=...)`` needs to hold out whole trajectories."""
    lengths = [len(t.obs) if include_last else len(t.obs) - 1 for t in trajectories]
    return np.repeat(np.arange(len(lengths)), lengths)


def mode_frequencies(modes: Sequence[int], n_modes: int) -> np.ndarray:
    """Share of episodes that ended in each of ``n_modes`` modes (paper Fig. 1, 7): the one place modes are
    counted.  A negative mode (``-1``: the episode reached none) counts for no mode; all zeros if none did.

    :raises SLILInputError: a mode that is not a whole number or is ``n_modes`` or more (a miscounted task).
    """
    from sb3_slil.common.errors import SLILInputError

    modes = np.asarray(modes).reshape(-1)
    if modes.size and not np.issubdtype(modes.dtype, np.integer):
        raise SLILInputError(f"modes must be whole numbers, got dtype {modes.dtype}")
    modes = modes[modes >= 0]
    if modes.size and modes.max() >= n_modes:
        raise SLILInputError(f"mode {int(modes.max())} is out of range for a task with {n_modes} modes")
    counts = np.bincount(modes, minlength=n_modes)
    return counts / max(counts.sum(), 1)
