"""Where bundled data lives (inside the package) and where regenerated data is cached (outside it)."""

from __future__ import annotations

import os
from pathlib import Path

#: bundled experts, demonstrations and flows (package data)
DATA_DIR = Path(__file__).resolve().parent.parent / "data"


def cache_dir() -> Path:
    """``$SB3_SLIL_CACHE``, else ``$XDG_CACHE_HOME/sb3_slil``, else ``~/.cache/sb3_slil``."""
    if "SB3_SLIL_CACHE" in os.environ:
        return Path(os.environ["SB3_SLIL_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "sb3_slil"


def slug(env_id: str) -> str:
    """File-name form of an env id (``sb3_slil/Reacher4-v0`` -> ``sb3_slil-Reacher4-v0``)."""
    return env_id.replace("/", "-")
