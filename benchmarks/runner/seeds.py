"""The one seed rule of the runner: training and evaluation env seeds live in disjoint blocks.

A cell with seed ``s`` (``0 <= s < MAX_SEED``) trains on env seeds in ``[s * BLOCK, (s + 1) * BLOCK)`` and is
evaluated on env seeds in ``[EVAL_OFFSET + s * BLOCK, EVAL_OFFSET + (s + 1) * BLOCK)``.  Every training seed is
below ``EVAL_OFFSET`` and every evaluation seed at or above it, whatever the cell, so no policy is ever scored on
an episode start that any training run of the sweep used.
"""

from __future__ import annotations

from typing import Iterable, List

#: env seeds per cell seed, for training and for evaluation alike
BLOCK = 1000
#: cell seeds are below this, so that training seeds stay below EVAL_OFFSET
MAX_SEED = 1000
#: first evaluation env seed
EVAL_OFFSET = BLOCK * MAX_SEED


def _check_seed(seed: int) -> None:
    if not 0 <= seed < MAX_SEED:
        raise ValueError(f"cell seeds must be in [0, {MAX_SEED}), got {seed}")


def training_env_seeds(seed: int, chunk: int, n_envs: int) -> List[int]:
    """Env seeds of the ``n_envs`` training envs when chunk ``chunk`` of a cell starts (each chunk reseeds, so a
    resumed run starts its chunk exactly as an uninterrupted one does); they wrap inside the cell's block."""
    _check_seed(seed)
    if not 1 <= n_envs <= BLOCK:
        raise ValueError(f"n_envs must be in [1, {BLOCK}], got {n_envs}")
    first = (chunk * n_envs) % (BLOCK - n_envs + 1)
    seeds = [seed * BLOCK + first + i for i in range(n_envs)]
    assert_disjoint(seeds, [])
    return seeds


def evaluation_env_seeds(seed: int, n_episodes: int) -> List[int]:
    """Env seeds of a cell's evaluation episodes (the same at every evaluation: curves compare like with like)."""
    _check_seed(seed)
    if not 1 <= n_episodes <= BLOCK:
        raise ValueError(f"n_episodes must be in [1, {BLOCK}], got {n_episodes}")
    seeds = [EVAL_OFFSET + seed * BLOCK + e for e in range(n_episodes)]
    assert_disjoint([], seeds)
    return seeds


def assert_disjoint(training: Iterable[int], evaluation: Iterable[int]) -> None:
    """Raise when a training seed is in the evaluation range or an evaluation seed in the training one."""
    training, evaluation = list(training), list(evaluation)
    if any(s >= EVAL_OFFSET or s < 0 for s in training) or any(s < EVAL_OFFSET for s in evaluation):
        raise AssertionError(f"training env seeds must be in [0, {EVAL_OFFSET}) and evaluation env seeds at or "
                             f"above it (training {training[:5]}..., evaluation {evaluation[:5]}...)")
    overlap = set(training) & set(evaluation)
    if overlap:
        raise AssertionError(f"env seeds used for training and evaluation: {sorted(overlap)[:10]}")
