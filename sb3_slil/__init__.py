"""sb3_slil: Stabilized Likelihood-based Imitation Learning for Stable-Baselines3.

Names are imported lazily, because gymnasium imports ``sb3_slil.tasks`` (and so this file) on every
``import gymnasium``; loading torch there would slow down every gymnasium program.
"""

from importlib import import_module
from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "SLIL": "sb3_slil.slil",
    "DCNF": "sb3_slil.flows",
    "DCNFRewardWrapper": "sb3_slil.wrappers",
    "VecDCNFRewardWrapper": "sb3_slil.wrappers",
}

__all__ = ["__version__", *_LAZY]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'sb3_slil' has no attribute {name!r}")
