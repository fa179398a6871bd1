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


# --- mode coverage (paper Fig. 1, 7, 8) ----------------------------------------------------------------------
#
# What tells a multi-modal task's modes apart, read from its observation (so learners, experts and recorded
# demonstrations are measured alike): Reacher's fingertip (x, y), the last two of its 8 entries
# (``MultiTargetReacherEnv._get_obs``); HalfCheetah's x-velocity, entry 8 of its 17 (``qvel[0]``, since
# HalfCheetah-v4 leaves the x position out).  The env's own ``info["mode"]`` (nearest target at the end; sign of
# the episode's mean ``info["x_velocity"]``, i.e. of its net displacement) stays what decides an episode's mode.

#: env id (or prefix, ending in "/Reacher") -> (observation size, columns, names) of the mode coordinates
_MODE_COORDINATES = {
    "sb3_slil/Reacher": (8, slice(6, 8), ("fingertip x (m)", "fingertip y (m)")),
    "sb3_slil/HalfCheetah2-v0": (17, slice(8, 9), ("x-velocity (m/s)",)),
    "HalfCheetah-v4": (17, slice(8, 9), ("x-velocity (m/s)",)),
}


def _coordinate_spec(env_id: str):
    from sb3_slil.common.errors import SLILInputError

    for key, spec in _MODE_COORDINATES.items():
        if env_id == key or (key.endswith("/Reacher") and env_id.startswith(key)):
            return spec
    raise SLILInputError(f"no mode coordinates are known for {env_id!r}; known: Reacher1/2/4, HalfCheetah2, "
                         "HalfCheetah-v4")


def mode_coordinate_names(env_id: str) -> tuple:
    """Axis names of :func:`mode_coordinates` of ``env_id`` (for plots)."""
    return _coordinate_spec(env_id)[2]


def mode_coordinates(env_id: str, observations) -> np.ndarray:
    """The part of raw observations (rows, or one observation) that tells ``env_id``'s modes apart, as a float
    array of shape (n, k): Reacher's fingertip (x, y), HalfCheetah's x-velocity (k = 1).  The one place that
    knows where they sit in the observation.

    :raises SLILInputError: an env without mode coordinates, or observations of the wrong size.
    """
    from sb3_slil.common.errors import SLILInputError

    size, columns, _ = _coordinate_spec(env_id)
    observations = np.asarray(observations, dtype=np.float64)
    observations = observations.reshape(1, -1) if observations.ndim == 1 else observations
    if observations.ndim != 2 or observations.shape[1] != size:
        raise SLILInputError(f"{env_id} observations have {size} entries, got shape {observations.shape}")
    return observations[:, columns].copy()


def reacher_targets(env_id: str) -> np.ndarray:
    """The fixed (x, y) of a Reacher task's targets, in mode order."""
    from sb3_slil.tasks import get_task
    from sb3_slil.tasks.reacher import target_positions

    return target_positions(len(get_task(env_id).modes))


def nearest_target(env_id: str, fingertips) -> tuple:
    """(index, distance in m) of the target nearest each fingertip position ((n, 2) or (2,))."""
    fingertips = np.asarray(fingertips, dtype=np.float64).reshape(-1, 2)
    distances = np.linalg.norm(fingertips[:, None, :] - reacher_targets(env_id)[None], axis=2)
    return distances.argmin(axis=1), distances.min(axis=1)


def episode_mode_summary(env_id: str, final_modes: Sequence[int], final_observations=None,
                         near: Optional[float] = None) -> Dict[str, object]:
    """Mode coverage of a set of episodes: ``mode_frequencies`` (:func:`mode_frequencies` of each episode's
    ``info["mode"]`` at its last step: Reacher the target the fingertip ends nearest, HalfCheetah2 the sign of
    the episode's mean x-velocity) and, for Reacher (``final_observations`` given: each episode's last
    observation), ``near_mode_frequencies`` (share of *all* episodes that end within ``near`` of target k; they
    sum to ``near_target``, the share ending within ``near`` of any target), ``near_target`` and
    ``final_distance`` (mean distance to the nearest target at the end, m).

    :param near: distance (m) that counts as at a target; default ``sb3_slil.experts.evaluation.NEAR_TARGET``
        (5 cm, the evaluations' threshold).
    """
    from sb3_slil.tasks import get_task

    n_modes = len(get_task(env_id).modes)
    summary: Dict[str, object] = {"mode_frequencies": mode_frequencies(np.asarray(final_modes, dtype=np.int64),
                                                                       n_modes)}
    if final_observations is not None and env_id.startswith("sb3_slil/Reacher"):
        if near is None:
            from sb3_slil.experts.evaluation import NEAR_TARGET as near
        index, distance = nearest_target(env_id, mode_coordinates(env_id, final_observations))
        reached = distance < near
        summary["near_mode_frequencies"] = np.bincount(index[reached], minlength=n_modes) / max(len(index), 1)
        summary["near_target"] = float(reached.mean()) if len(index) else 0.0
        summary["final_distance"] = float(distance.mean()) if len(index) else float("nan")
    return summary


def total_variation(p, q) -> float:
    """Total variation distance ½ Σ|p_k − q_k| between two mode-frequency vectors.  A vector summing to less than
    one (episodes that reached no mode, or no target within 5 cm) has its remainder counted as one more outcome,
    "no mode", so the distance stays one between distributions: [0.5, 0] and [0, 0.5] are 0.5 apart, [1, 0] and
    [0, 0] are 1 apart.

    :raises ValueError: vectors of different lengths, negative entries or a sum above one.
    """
    p, q = np.asarray(p, dtype=np.float64).reshape(-1), np.asarray(q, dtype=np.float64).reshape(-1)
    if p.shape != q.shape:
        raise ValueError(f"frequency vectors have {p.size} and {q.size} entries")
    for v in (p, q):
        if np.any(v < 0) or v.sum() > 1 + 1e-6:
            raise ValueError(f"frequencies must be >= 0 and sum to at most 1, got {v.tolist()}")
    rest = abs((1 - min(p.sum(), 1.0)) - (1 - min(q.sum(), 1.0)))
    return float(0.5 * (np.abs(p - q).sum() + rest))


def mode_emd(a, b, n_points: int = EMD_POINTS, seed: int = 0) -> float:
    """Exact EMD (POT's ``ot.emd2``, Euclidean ground cost, uniform weights) between two point sets of mode
    coordinates (:func:`mode_coordinates`), both subsampled (seeded) to the same size, ``min(len(a), len(b),
    n_points)``, so that two samples of one distribution are compared like with like and the value is a
    distance in the coordinates' own units (m, m/s).  Read it beside :func:`emd_references`.
    """
    rng = np.random.default_rng(seed)
    a = np.asarray(a, dtype=np.float64).reshape(len(a), -1)
    b = np.asarray(b, dtype=np.float64).reshape(len(b), -1)
    if not len(a) or not len(b):
        raise ValueError("an EMD needs points on both sides")
    n = min(len(a), len(b), int(n_points))
    return emd(_subsample(a, n, rng), _subsample(b, n, rng), n, seed)


def emd_references(expert, expert_again, random, n_points: int = EMD_POINTS, seed: int = 0) -> Dict[str, float]:
    """What a :func:`mode_emd` to the expert means: ``emd_floor``, between two independent expert samples
    (``expert_again`` against the reference ``expert``: what a learner indistinguishable from the expert scores
    with samples this size), and ``emd_ceiling``, a uniform random policy's sample ``random`` against the same
    reference."""
    return {"emd_floor": mode_emd(expert_again, expert, n_points, seed),
            "emd_ceiling": mode_emd(random, expert, n_points, seed)}
