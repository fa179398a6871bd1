"""Argument checks shared by SLIL and every baseline: one line naming the argument and the value at fault."""

from __future__ import annotations

from typing import Any, Optional

import numpy as np

from sb3_slil.common.errors import SLILInputError


def positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise SLILInputError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def non_negative_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 0:
        raise SLILInputError(f"{name} must be an integer >= 0, got {value!r}")
    return int(value)


#: seeds reach ``np.random.seed`` (SB3's ``set_random_seed``), which takes integers in [0, 2**32)
MAX_SEED = 2 ** 32


def check_seed(value: Any, name: str = "seed") -> Optional[int]:
    """A seed as SB3 takes it: an integer in [0, 2**32), or None (unseeded)."""
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 0 <= value < MAX_SEED:
        raise SLILInputError(f"{name} must be an integer in [0, 2**32) or None, got {value!r}")
    return int(value)


def positive_float(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not 0 < value < float("inf"):
        raise SLILInputError(f"{name} must be a finite number > 0, got {value!r}")
    return float(value)


def non_negative_float(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not 0 <= value < float("inf"):
        raise SLILInputError(f"{name} must be a finite number >= 0, got {value!r}")
    return float(value)


__all__ = ["MAX_SEED", "check_seed", "non_negative_float", "non_negative_int", "positive_float", "positive_int"]
